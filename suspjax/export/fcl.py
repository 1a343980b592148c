"""Export a :class:`~suspjax.controllers.fuzzy.FuzzyParams` controller to FCL text.

FCL (Fuzzy Control Language) is the text format of IEC 61131-7: ``FUNCTION_BLOCK`` with
``VAR_INPUT`` / ``VAR_OUTPUT`` declarations (``REAL``), one ``FUZZIFY`` block per input,
a ``DEFUZZIFY`` block for the output and a ``RULEBLOCK``. The controller is written as a
zero-order Sugeno system: singleton output terms (``TERM PL := 15000;``), ``METHOD : COGS;``
(centre of gravity for singletons = the centre-average), ``AND : PROD;``, ``ACT : PROD;``.

The fuzzylite dialect. IEC 61131-7 defines only piecewise-linear input terms (points);
it has no Gaussian. The file uses fuzzylite's notation ``TERM NL := Gaussian mean sd;``
and follows what fuzzylite 6's FCL importer accepts: rules in lowercase
(``if x is NL and y is Z then force is PS;`` — the importer silently drops rules with
uppercase keywords), ``RANGE := (lo .. hi);`` in each block, ``ACCU : UnboundedSum;`` inside
``DEFUZZIFY`` (the importer refuses ``ACCU`` in ``RULEBLOCK``, where the standard puts it;
for an IEC reader that groups singletons by term the equivalent standard choice is
``NSUM``), ``DEFAULT := 0;`` (no rule fired: no force, the passive suspension), and
``//`` comment lines (it refuses IEC ``(* … *)`` comments).

The function exported, the folding of ``input_scaling`` and ``output_gain``, the ranges and
how readers treat inputs outside them are as for the ``.fis`` export
(:mod:`suspjax.export.fis`): the output is ``G · y`` as a function of the raw inputs — the
thesis-convention force for a ``sign="thesis"`` controller, whose SPEC-convention force is
the negative (a comment line in the file says so). fuzzylite does not clip inputs to
``RANGE`` (an FCL input has ``lock-range: false``) and ignores rules firing below ``1e-6``.
"""

from __future__ import annotations

from pathlib import Path

from suspjax.controllers.fuzzy import FuzzyParams
from suspjax.export._common import exported_system, format_number
from suspjax.io import write_atomic

__all__ = ["to_fcl", "write_fcl"]


def to_fcl(params: FuzzyParams, **options) -> str:
    """IEC 61131-7 FCL text (fuzzylite dialect: Gaussian terms) of the controller ``G · y``.

    Arguments as :func:`suspjax.export.fis.to_fis`: ``**options`` are the keyword arguments
    of :func:`~suspjax.export.exported_system` (``name`` is the ``FUNCTION_BLOCK`` name).
    Numbers are written with ``repr`` (round-trip exact).
    """
    system = exported_system(params, **options)
    f = format_number
    out = system.output_name
    lines = [
        "// Exported by suspjax: zero-order Sugeno fuzzy controller (Gaussian sets, product",
        "// AND, centre-average defuzzification), input scaling and output gain folded in.",
        "// FCL of IEC 61131-7 in the fuzzylite dialect: IEC 61131-7 has no Gaussian term.",
        f"// '{out}' = G*y: thesis-convention force (positive pushes the body down) for a",
        f"// sign='thesis' controller; the SPEC-convention force (suspjax u) is -{out}.",
        "// Inputs are raw (unscaled). suspjax saturates them at the universe (the default",
        "// RANGE); fuzzylite does not clip inputs to RANGE: clip them before evaluating.",
        f"FUNCTION_BLOCK {system.name}",
        "",
        "VAR_INPUT",
    ]
    lines += [f"  {inp.name} : REAL;" for inp in system.inputs]
    lines += ["END_VAR", "", "VAR_OUTPUT", f"  {out} : REAL;", "END_VAR", ""]
    for inp in system.inputs:
        lines += [
            f"FUZZIFY {inp.name}",
            f"  RANGE := ({f(inp.range[0])} .. {f(inp.range[1])});",
        ]
        lines += [
            f"  TERM {label} := Gaussian {f(mean)} {f(sigma)};"
            for label, mean, sigma in zip(inp.labels, inp.means, inp.sigmas, strict=True)
        ]
        lines += ["END_FUZZIFY", ""]
    lines += [
        f"DEFUZZIFY {out}",
        f"  RANGE := ({f(system.output_range[0])} .. {f(system.output_range[1])});",
    ]
    lines += [
        f"  TERM {label} := {f(value)};"
        for label, value in zip(system.output_labels, system.output_values, strict=True)
    ]
    lines += [
        "  METHOD : COGS;",
        "  ACCU : UnboundedSum;",
        "  DEFAULT := 0;",
        "END_DEFUZZIFY",
        "",
        "RULEBLOCK rules",
        "  AND : PROD;",
        "  OR : ASUM;",
        "  ACT : PROD;",
    ]
    for r, (antecedent, consequent) in enumerate(system.rules):
        condition = " and ".join(
            f"{inp.name} is {inp.labels[p]}"
            for inp, p in zip(system.inputs, antecedent, strict=True)
        )
        lines.append(
            f"  RULE {r + 1} : if {condition} then {out} is {system.output_labels[consequent]};"
        )
    lines += ["END_RULEBLOCK", "", "END_FUNCTION_BLOCK"]
    return "\n".join(lines) + "\n"


def write_fcl(path: str | Path, params: FuzzyParams, **kwargs) -> Path:
    """Write :func:`to_fcl` ``(params, **kwargs)`` to ``path`` atomically; returns the path."""
    return write_atomic(path, to_fcl(params, **kwargs))
