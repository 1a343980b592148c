"""What the ``.fis`` and FCL writers share: the folded raw-unit system and the number format.

:func:`exported_system` folds a controller's ``input_scaling`` and ``output_gain`` into its
sets (the function ``G · y`` of the raw inputs); :func:`format_number` writes each number
round-trip exact. The folding, the ranges and how readers differ are documented in
:mod:`suspjax.export.fis`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from suspjax.controllers.fuzzy import FAR_INPUT_WIDTHS, FuzzyParams, linguistic_labels

__all__ = [
    "RESERVED_NAMES",
    "ExportedInput",
    "ExportedSystem",
    "exported_system",
    "format_number",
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

    See :mod:`suspjax.export.fis` for the folding, the ranges and ``saturate_inputs``. The
    keyword arguments are also those of :func:`~suspjax.export.fis.to_fis` and
    :func:`~suspjax.export.fcl.to_fcl`.

    Args:
        params: the controller (any number of inputs, full-grid rule base).
        name: the system name (``.fis`` ``[System] Name``, FCL ``FUNCTION_BLOCK``), an
            identifier.
        input_names: one identifier per input (default ``input1``, ``input2``, …).
        input_ranges: raw-unit ``(lo, hi)`` per input, or ``None`` entries / ``None`` for the
            default (the universe, see ``saturate_inputs``).
        output_name: the output variable's name.
        saturate_inputs: ``True`` (default): each range is the universe in raw units, so
            MATLAB's clipping to ``Range`` reproduces suspjax's input saturation. ``False``:
            ranges widened as far as suspjax evaluates unsaturated inputs.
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
