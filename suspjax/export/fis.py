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

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from suspjax.controllers.fuzzy import FAR_INPUT_WIDTHS, FuzzyParams, linguistic_labels
from suspjax.io import write_atomic

__all__ = [
    "ExportedInput",
    "ExportedSystem",
    "exported_system",
    "format_number",
    "to_fis",
    "write_fis",
]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

#: Words a variable or system name may not be (case-insensitive): FCL keywords and the words
#: of fuzzylite's rule grammar (connectives and hedges).
RESERVED_NAMES = frozenset(
    """
    if is and or then not with any very somewhat seldom extremely
    function_block end_function_block var_input var_output end_var fuzzify end_fuzzify
    defuzzify end_defuzzify ruleblock end_ruleblock term range method accu act default
    real rule lock
    """.split()
)


@dataclass(frozen=True)
class ExportedInput:
    """One input of the exported system, in raw units, sets sorted by centre.

    Attributes:
        name: the variable name.
        range: ``(lo, hi)``, ``lo < hi``.
        labels: one label per set, in file order.
        means: the raw-unit centres ``c/s``, ascending (file order).
        sigmas: the raw-unit widths ``|σ/s|`` (file order).
        order: ``order[p]`` is the suspjax set index written at file position ``p``.
    """

    name: str
    range: tuple[float, float]
    labels: tuple[str, ...]
    means: tuple[float, ...]
    sigmas: tuple[float, ...]
    order: tuple[int, ...]


@dataclass(frozen=True)
class ExportedSystem:
    """A :class:`FuzzyParams` controller with its scaling and gain folded in (raw units).

    Attributes:
        name: the system name.
        inputs: one :class:`ExportedInput` per input.
        output_name: the output variable name.
        output_range: ``(lo, hi)`` of the output, covering every singleton.
        output_labels: one label per distinct singleton value, ascending.
        output_values: the distinct singleton values ``G · y_r``, ascending.
        rules: one ``(antecedent, consequent)`` per rule, in ``np.ndindex`` order of
            ``rule_outputs``; ``antecedent[i]`` is the 0-based file position of the set on
            input ``i``, ``consequent`` the 0-based index into ``output_values``.
    """

    name: str
    inputs: tuple[ExportedInput, ...]
    output_name: str
    output_range: tuple[float, float]
    output_labels: tuple[str, ...]
    output_values: tuple[float, ...]
    rules: tuple[tuple[tuple[int, ...], int], ...]


def format_number(value: float) -> str:
    """Shortest text that reads back as the same float64 (``repr``), ``1.0`` written ``1``."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot export a non-finite number ({value})")
    if value == 0.0:
        return "0"
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise ValueError(
            f"{what} {name!r} must be an identifier (letters, digits, underscores, not starting "
            "with a digit) so every fuzzy toolbox reads it"
        )
    if name.lower() in RESERVED_NAMES:
        raise ValueError(f"{what} {name!r} is a reserved word of the FIS/FCL rule syntax")
    return name


def _widen(lo: float, hi: float, pad: float) -> tuple[float, float]:
    if lo < hi:
        return lo, hi
    pad = max(pad, abs(lo) * 1e-6, 1e-12)
    return lo - pad, hi + pad


def exported_system(
    params: FuzzyParams,
    *,
    name: str = "suspjax_flc",
    input_names: Sequence[str] | None = None,
    input_ranges: Sequence[tuple[float, float] | None] | None = None,
    output_name: str = "force",
    saturate_inputs: bool = True,
) -> ExportedSystem:
    """Fold ``input_scaling`` and ``output_gain`` into a raw-unit description (both writers).

    See the module docstring for the folding, the ranges and ``saturate_inputs``.
    ``input_names`` defaults to ``input1``, ``input2``, …; ``input_ranges`` gives raw-unit
    ``(lo, hi)`` per input (``None`` entries keep the default).
    """
    centres = [np.asarray(c, dtype=np.float64) for c in params.centres]
    widths = [np.asarray(w, dtype=np.float64) for w in params.widths]
    k = len(centres)
    if k < 1 or len(widths) != k:
        raise ValueError("params must have at least one input and one widths array per input")
    n_sets = tuple(int(c.shape[0]) for c in centres)
    rule_outputs = np.asarray(params.rule_outputs, dtype=np.float64)
    if rule_outputs.shape != n_sets:
        raise ValueError(f"rule_outputs must have shape {n_sets}, got {rule_outputs.shape}")
    scaling = np.asarray(params.input_scaling, dtype=np.float64)
    if scaling.shape != (k,):
        raise ValueError(f"input_scaling must have shape ({k},), got {scaling.shape}")
    gain = float(np.asarray(params.output_gain, dtype=np.float64))
    for label, arrays in (
        ("centres", centres),
        ("widths", widths),
        ("rule_outputs", [rule_outputs]),
        ("input_scaling", [scaling]),
        ("output_gain", [np.asarray(gain)]),
    ):
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError(f"cannot export non-finite {label}")

    _check_name(name, "system name")
    if input_names is None:
        input_names = [f"input{i + 1}" for i in range(k)]
    input_names = list(input_names)
    if len(input_names) != k:
        raise ValueError(f"input_names: need {k} names, got {len(input_names)}")
    for n in input_names:
        _check_name(n, "input name")
    _check_name(output_name, "output name")
    all_names = [n.lower() for n in [*input_names, output_name]]
    if len(set(all_names)) != len(all_names):
        raise ValueError(f"input and output names must be distinct: {[*input_names, output_name]}")
    if input_ranges is None:
        input_ranges = [None] * k
    input_ranges = list(input_ranges)
    if len(input_ranges) != k:
        raise ValueError(f"input_ranges: need {k} entries, got {len(input_ranges)}")

    inputs = []
    for i in range(k):
        s = float(scaling[i])
        if s == 0.0:
            raise ValueError(
                f"input {i} has input_scaling 0 (the input is ignored); a zero scaling cannot "
                "be folded into the membership functions"
            )
        sigma_scaled = np.abs(widths[i])
        if np.any(sigma_scaled == 0.0):
            raise ValueError(f"input {i} has a zero width; Gaussian sets need σ > 0")
        means = centres[i] / s
        sigmas = sigma_scaled / abs(s)
        if not (np.all(np.isfinite(means)) and np.all(np.isfinite(sigmas))):
            raise ValueError(f"input {i}: folding input_scaling {s} overflows")
        order = tuple(int(j) for j in np.argsort(means, kind="stable"))
        lo_s, hi_s = float(np.min(centres[i])), float(np.max(centres[i]))
        if not saturate_inputs:
            reach = FAR_INPUT_WIDTHS * float(np.max(sigma_scaled))
            lo_s, hi_s = lo_s - reach, hi_s + reach
        lo, hi = sorted((lo_s / s, hi_s / s))
        lo, hi = _widen(lo, hi, float(np.max(sigmas)))
        if input_ranges[i] is not None:
            lo, hi = (float(v) for v in input_ranges[i])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"input_ranges[{i}] must be finite with lo < hi, got {(lo, hi)}")
        inputs.append(
            ExportedInput(
                name=input_names[i],
                range=(lo, hi),
                labels=linguistic_labels(n_sets[i]),
                means=tuple(float(means[j]) for j in order),
                sigmas=tuple(float(sigmas[j]) for j in order),
                order=order,
            )
        )

    values = gain * rule_outputs
    if not np.all(np.isfinite(values)):
        raise ValueError("output_gain × rule_outputs overflows")
    distinct = sorted({float(v) + 0.0 for v in values.flat})  # + 0.0 merges -0.0 with 0.0
    index = {v: j for j, v in enumerate(distinct)}
    position = [{j: p for p, j in enumerate(inp.order)} for inp in inputs]
    rules = tuple(
        (
            tuple(position[i][j] for i, j in enumerate(combo)),
            index[float(values[combo]) + 0.0],
        )
        for combo in np.ndindex(*n_sets)
    )
    out_lo, out_hi = _widen(distinct[0], distinct[-1], 1.0)
    return ExportedSystem(
        name=name,
        inputs=tuple(inputs),
        output_name=output_name,
        output_range=(out_lo, out_hi),
        output_labels=linguistic_labels(len(distinct)),
        output_values=tuple(distinct),
        rules=rules,
    )


def to_fis(
    params: FuzzyParams,
    *,
    name: str = "suspjax_flc",
    input_names: Sequence[str] | None = None,
    input_ranges: Sequence[tuple[float, float] | None] | None = None,
    output_name: str = "force",
    saturate_inputs: bool = True,
) -> str:
    """MATLAB Fuzzy Logic Toolbox ``.fis`` text of the controller ``G · y`` (raw inputs).

    Args:
        params: the controller (any number of inputs, full-grid rule base).
        name: the system name (``[System] Name``), an identifier.
        input_names: one identifier per input (default ``input1``, ``input2``, …).
        input_ranges: raw-unit ``(lo, hi)`` per input, or ``None`` entries / ``None`` for the
            default (the universe, see ``saturate_inputs``).
        output_name: the output variable's name.
        saturate_inputs: ``True`` (default): each ``Range`` is the universe in raw units, so
            MATLAB's clipping to ``Range`` reproduces suspjax's input saturation. ``False``:
            ranges widened as far as suspjax evaluates unsaturated inputs.

    Returns:
        The file text. The output is ``G · y``: the thesis-convention force for a
        ``sign="thesis"`` controller (SPEC force ``u = −G · y``). Numbers are written with
        ``repr`` (round-trip exact). See the module docstring for how readers differ.
    """
    system = exported_system(
        params,
        name=name,
        input_names=input_names,
        input_ranges=input_ranges,
        output_name=output_name,
        saturate_inputs=saturate_inputs,
    )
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
