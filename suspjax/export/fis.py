"""Export a :class:`~suspjax.controllers.fuzzy.FuzzyParams` controller to MATLAB ``.fis`` text.

The file is the classic INI-style Fuzzy Logic Toolbox format (``[System]``, ``[Input<i>]``,
``[Output1]``, ``[Rules]``) that ``readfis`` reads, for a zero-order Sugeno system:
``Type='sugeno'``, ``AndMethod='prod'``, ``OrMethod='probor'``, ``ImpMethod='prod'``,
``AggMethod='sum'``, ``DefuzzMethod='wtaver'``; inputs ``'gaussmf'`` sets with parameters
``[sigma mean]``; outputs ``'constant'`` singletons; one rule per combination of sets, written
with integer indices as MATLAB writes them (``1 1, 3 (1) : 1``).

The same function, in raw units
===============================

The exported system computes the suspjax controller's ``G · y`` (``y`` from
:func:`~suspjax.controllers.fuzzy.fuzzy_inference`) as a function of the *raw* inputs:

* ``input_scaling`` is folded into the sets: the scaled input ``x·s`` against a set with
  centre ``c`` and width ``σ`` is the raw input ``x`` against centre ``c/s`` and width
  ``σ/|s|`` (a negative ``s`` reverses the order of the sets; they are written sorted by
  their raw-unit centre, negative to positive, and labelled with
  :func:`~suspjax.controllers.fuzzy.linguistic_labels`). A zero scaling is refused.
* ``output_gain`` is folded into the singletons: the output values are ``G · y_r``, one
  output set per distinct value (sorted, labelled like the inputs).

Sign convention. The exported output (``"force"`` by default) is ``G · y``. For the thesis
rule table with the default ``sign="thesis"`` controller this is the *thesis-convention*
force (positive pushes the body *down*); suspjax's SPEC-convention force is its negative,
``u = −G · y``. (With a ``sign="spec"`` controller ``G · y`` is the SPEC force itself.) The
``.fis`` format has no comment syntax every reader accepts, so this is written only here.

Ranges and saturation
=====================

suspjax saturates each scaled input at its outermost centres by default. The exported
``Range`` of each input is that universe in raw units, ``[min c/s, max c/s]``, so a reader
that clips inputs to ``Range`` computes exactly the saturated suspjax function everywhere.
MATLAB's ``evalfis`` does: an input outside ``Range`` is clipped to it (with the warning
"Input i expects a value in range …", ``EvalfisOptions.OutOfRangeInputValueMessage``). Other
readers need not: fuzzylite 6 imports ``.fis`` (and FCL) inputs with ``lock-range: false``
and evaluates the raw Gaussians outside ``Range`` (checked with its command-line tool), and
fuzzylab's ``evalfis`` does not clip either; with those, clip the inputs yourself to get
the saturated controller, or compare with ``fuzzy_inference(..., saturate_inputs=False)``.

With ``saturate_inputs=False`` the ``Range`` is widened by
:data:`~suspjax.controllers.fuzzy.FAR_INPUT_WIDTHS` (largest) widths on each side, where
suspjax itself holds unsaturated inputs, so a clipping reader again computes the suspjax
function. ``input_ranges`` overrides the ranges (raw units) for display; a clipping reader
then clips there instead.

Readers differ in one more way: fuzzylite ignores every rule whose firing strength is below
its ``macheps`` (``1e-6``), so its output differs from suspjax by up to about
``1e-6 · n_rules · (max − min singleton) / Σ_r w_r`` (on the thesis preset inside the
universes, a few 1e-6 of full scale); it returns its default value (NaN from a ``.fis``) when no
rule reaches ``1e-6``. MATLAB and fuzzylab evaluate every rule.
"""

from __future__ import annotations

from pathlib import Path

from suspjax.controllers.fuzzy import FuzzyParams
from suspjax.export._common import (
    RESERVED_NAMES,
    ExportedInput,
    ExportedSystem,
    exported_system,
    format_number,
)
from suspjax.io import write_atomic

__all__ = [
    "RESERVED_NAMES",
    "ExportedInput",
    "ExportedSystem",
    "exported_system",
    "format_number",
    "to_fis",
    "write_fis",
]


def to_fis(params: FuzzyParams, **options) -> str:
    """MATLAB Fuzzy Logic Toolbox ``.fis`` text of the controller ``G · y`` (raw inputs).

    Args:
        params: the controller (any number of inputs, full-grid rule base).
        **options: the keyword arguments of :func:`~suspjax.export.exported_system`:
            ``name`` (the ``[System] Name``), ``input_names``, ``input_ranges``,
            ``output_name``, ``saturate_inputs`` (``True``, the default: each ``Range`` is the
            universe in raw units, so MATLAB's clipping to ``Range`` reproduces suspjax's
            input saturation).

    Returns:
        The file text. The output is ``G · y``: the thesis-convention force for a
        ``sign="thesis"`` controller (SPEC force ``u = −G · y``). Numbers are written with
        ``repr`` (round-trip exact). See the module docstring for how readers differ.
    """
    system = exported_system(params, **options)
    f = format_number
    lines = [
        "[System]",
        f"Name='{system.name}'",
        "Type='sugeno'",
        "Version=2.0",
        f"NumInputs={len(system.inputs)}",
        "NumOutputs=1",
        f"NumRules={len(system.rules)}",
        "AndMethod='prod'",
        "OrMethod='probor'",
        "ImpMethod='prod'",
        "AggMethod='sum'",
        "DefuzzMethod='wtaver'",
        "",
    ]
    for i, inp in enumerate(system.inputs):
        lines += [
            f"[Input{i + 1}]",
            f"Name='{inp.name}'",
            f"Range=[{f(inp.range[0])} {f(inp.range[1])}]",
            f"NumMFs={len(inp.labels)}",
        ]
        lines += [
            f"MF{p + 1}='{label}':'gaussmf',[{f(sigma)} {f(mean)}]"
            for p, (label, mean, sigma) in enumerate(
                zip(inp.labels, inp.means, inp.sigmas, strict=True)
            )
        ]
        lines.append("")
    lines += [
        "[Output1]",
        f"Name='{system.output_name}'",
        f"Range=[{f(system.output_range[0])} {f(system.output_range[1])}]",
        f"NumMFs={len(system.output_values)}",
    ]
    lines += [
        f"MF{j + 1}='{label}':'constant',[{f(value)}]"
        for j, (label, value) in enumerate(
            zip(system.output_labels, system.output_values, strict=True)
        )
    ]
    lines += ["", "[Rules]"]
    lines += [
        " ".join(str(p + 1) for p in antecedent) + f", {consequent + 1} (1) : 1"
        for antecedent, consequent in system.rules
    ]
    return "\n".join(lines) + "\n"


def write_fis(path: str | Path, params: FuzzyParams, **kwargs) -> Path:
    """Write :func:`to_fis` ``(params, **kwargs)`` to ``path`` atomically; returns the path."""
    return write_atomic(path, to_fis(params, **kwargs))
