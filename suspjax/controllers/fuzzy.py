"""Gaussian zero-order Sugeno fuzzy controller (the thesis FLC, SPEC §5.2).

The inference
=============

A system with ``k`` inputs, ``n_i`` Gaussian sets on input ``i`` and a *full grid* rule
base: one rule per combination of sets, ``n_1 × … × n_k`` rules, each with a singleton
("single spike") output ``y_r``. For a crisp input ``x`` (after the input scaling and the
saturation described below):

    μ_ij(x_i) = exp(−(x_i − c_ij)² / (2 σ_ij²))          Gaussian membership
    w_r       = Π_i μ_{i, r_i}(x_i)                       product AND
    y         = Σ_r w_r y_r / Σ_r w_r                      centre-average defuzzification

:func:`fuzzy_inference` returns this crisp ``y`` **before the output gain**; the
controller multiplies by ``output_gain`` (the thesis's ``G = 100``) and converts the sign.

Numerical safety. The normalised firing strengths ``w_r / Σ w`` are computed in log
space (``log w_r = Σ_i log μ_i``, then a max-shifted softmax over the rules), so there is
no ``0/0`` when every membership underflows: far from every set the nearest (widest) set
wins, which is the mathematical limit. Every finite input and parameter gives a finite
output and gradient:

* widths enter through ``σ²`` (so their sign is irrelevant, as in the formula) and are
  floored at ``finfo(dtype).max ** -0.2`` (about ``2e-62`` in float64, ``2e-8`` in float32);
* the normalised distance ``(x − c)/σ`` is clipped at ``± finfo(dtype).max ** 0.2``,
  far beyond the point where the membership is already exactly zero;
* with ``saturate_inputs=False``, an input farther than ``1e4`` (largest) widths beyond the
  outermost centre is held there (the output has reached its limit to machine precision
  long before; this keeps the nearest-set information that rounding ``x − c`` would lose).

Saturation (the default, thesis §3.2.2.1). Each scaled input is clipped to
``[min_j c_ij, max_j c_ij]``: beyond the universe the controller acts as at its outermost
membership centre. The clip's gradient with respect to the input is zero outside the
universe (it flows to the outermost centre instead); pass ``saturate_inputs=False`` to
evaluate the raw Gaussians everywhere.

The controller and its observations
===================================

:func:`fuzzy_controller` runs one copy of the inference per corner (vectorised; the
parameters are shared by every corner, as in the thesis, "same rules for both left and
right"). Per corner it reads the observation keys it is given, each of shape
``(n_corners,)``; the harness offers (:data:`~suspjax.controllers.base.OBSERVATION_KEYS`):

* ``susp_deflection`` ``z_s − z_u`` (m) and ``susp_velocity`` ``ż_s − ż_u`` (m/s) — the
  thesis's inputs, relative motion a suspension-travel sensor measures;
* ``body_displacement`` ``z_s`` (m), ``body_velocity`` ``ż_s`` (m/s, an integrated
  accelerometer), ``body_acc`` ``z̈_s`` (m/s², with the previous step's force held);
* ``wheel_velocity`` ``ż_u`` (m/s), ``tire_deflection`` ``z_u − z_r`` (m, needs the road:
  full-state feedback only);
* ``roll`` ``φ`` (rad) and ``roll_rate`` ``φ̇`` (rad/s), the same on every corner (0 on the
  quarter car).

Inputs are a choice, not a given (SPEC §5.2). A force that depends only on the relative
motion (deflection, velocity) is a nonlinear spring-damper: near zero the thesis preset
adds about 5.9 kN/m of stiffness and 1.5 kN·s/m of damping per corner
(:func:`local_stiffness_damping`), so on small random roads it can at best equal a
well-tuned passive suspension. Absolute body velocity (``body_velocity``, skyhook-like)
is the information that lets a controller approach LQR. The thesis also feeds the raw SI
values (m, m/s) into universes of ±2.5 and ±5, so on ordinary roads only the central part
of the surface is used; ``input_scaling`` rescales the inputs.

Sign convention. The thesis's control force acts *downward* on the sprung mass; suspjax's
force ``u`` is positive when it pushes the sprung mass up (SPEC §2). With
``sign="thesis"`` (the default, for the thesis rule table) the crisp output is a
thesis-convention force and ``u = −G·y``; with ``sign="spec"``, ``u = +G·y``.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from suspjax._pytree import pytree_dataclass
from suspjax.controllers.base import OBSERVATION_KEYS, Controller

SIGNS = ("thesis", "spec")
VARIANTS = ("thesis", "thesis_antisymmetric")

#: Inputs farther than this many (largest) widths beyond the outermost centre are held
#: there when ``saturate_inputs=False`` (see the module docstring).
FAR_INPUT_WIDTHS = 1.0e4

#: Thesis Table 5.1 *as printed*: rows = suspension velocity (NL … PL), columns =
#: suspension deflection (NL … PL). Note the axis order: the preset's ``rule_outputs``
#: array is indexed ``[deflection, velocity]`` (the input order), i.e. this table transposed.
TABLE_5_1: tuple[tuple[str, ...], ...] = (
    ("NL", "NL", "NL", "NS", "PL"),  # vel NL
    ("NL", "NL", "NS", "Z", "PS"),  # vel NS
    ("NL", "NS", "Z", "PS", "PL"),  # vel Z
    ("NS", "Z", "PS", "PL", "PL"),  # vel PS
    ("Z", "PS", "PL", "PL", "PL"),  # vel PL
)


@pytree_dataclass
class FuzzyParams:
    """Parameters of a ``k``-input Gaussian zero-order Sugeno system (all leaves tunable).

    Attributes:
        centres: tuple of ``k`` arrays, the ``i``-th of shape ``(n_i,)``: membership centres
            on input ``i``, in scaled-input units (order not required, but tuning keeps them
            ordered; saturation uses their min and max).
        widths: tuple of ``k`` arrays of shape ``(n_i,)``: the Gaussian ``σ`` of each set.
        rule_outputs: shape ``(n_1, …, n_k)``: the singleton output of the rule
            "input 1 is set j_1 AND … AND input k is set j_k" at index ``[j_1, …, j_k]``.
        output_gain: scalar gain ``G`` applied by the controller (the thesis's 100).
        input_scaling: shape ``(k,)``; each raw input is multiplied by it before fuzzification.
    """

    centres: tuple
    widths: tuple
    rule_outputs: jnp.ndarray
    output_gain: jnp.ndarray
    input_scaling: jnp.ndarray

    @property
    def n_inputs(self) -> int:
        return len(self.centres)

    @property
    def n_sets(self) -> tuple[int, ...]:
        return tuple(int(np.shape(c)[0]) for c in self.centres)


def _check_params(params: FuzzyParams) -> None:
    k = len(params.centres)
    if k < 1:
        raise ValueError("a fuzzy system needs at least one input (centres is empty)")
    if len(params.widths) != k:
        raise ValueError(f"{k} inputs have centres but widths has {len(params.widths)} entries")
    n_sets = []
    for i, (c, w) in enumerate(zip(params.centres, params.widths, strict=True)):
        if np.ndim(c) != 1 or np.shape(w) != np.shape(c):
            raise ValueError(
                f"input {i}: centres and widths must be 1-D arrays of the same length, got "
                f"shapes {np.shape(c)} and {np.shape(w)}"
            )
        n_sets.append(np.shape(c)[0])
    if tuple(np.shape(params.rule_outputs)) != tuple(n_sets):
        raise ValueError(
            f"rule_outputs must have shape {tuple(n_sets)} (one singleton per combination of "
            f"sets), got {np.shape(params.rule_outputs)}"
        )
    if np.shape(params.input_scaling) != (k,):
        raise ValueError(
            f"input_scaling must have shape ({k},), got {np.shape(params.input_scaling)}"
        )
    if np.ndim(params.output_gain) != 0:
        raise ValueError(f"output_gain must be a scalar, got shape {np.shape(params.output_gain)}")


def _log_memberships(x, centres, widths, saturate, dtype):
    """``log μ_j(x)`` for one input: ``x`` of shape ``batch``, returns ``batch + (n,)``."""
    big = jnp.asarray(np.finfo(dtype).max ** 0.2, dtype)
    sigma = jnp.maximum(jnp.abs(widths), 1.0 / big)
    lo, hi = jnp.min(centres), jnp.max(centres)
    if saturate:
        x = jnp.clip(x, lo, hi)
    else:
        reach = FAR_INPUT_WIDTHS * jnp.max(sigma)
        x = jnp.clip(x, lo - reach, hi + reach)
    expand = (1,) * x.ndim
    diff = x[..., None] - jnp.reshape(centres, expand + centres.shape)
    d = jnp.clip(diff / jnp.reshape(sigma, expand + sigma.shape), -big, big)
    return -0.5 * d * d


def firing_strengths(
    params: FuzzyParams, inputs: jnp.ndarray, *, saturate_inputs: bool = True
) -> jnp.ndarray:
    """Normalised firing strengths ``w_r / Σ w``, shape ``(..., n_1, …, n_k)``, summing to 1.

    Computed in log space (softmax over the rules), so finite for any finite input.
    ``inputs`` has shape ``(..., k)`` (raw, before ``input_scaling``).
    """
    _check_params(params)
    k = params.n_inputs
    inputs = jnp.asarray(inputs)
    if inputs.ndim < 1 or inputs.shape[-1] != k:
        raise ValueError(f"inputs must have shape (..., {k}), got {inputs.shape}")
    dtype = jnp.result_type(inputs, params.rule_outputs, *params.centres, *params.widths, float)
    inputs = inputs.astype(dtype)
    batch = inputs.shape[:-1]
    scaling = jnp.reshape(jnp.asarray(params.input_scaling, dtype), (1,) * len(batch) + (k,))
    scaled = inputs * scaling
    n_sets = params.n_sets
    logits = jnp.zeros(batch + (1,) * k, dtype)
    for i in range(k):
        log_mu = _log_memberships(
            scaled[..., i],
            jnp.asarray(params.centres[i], dtype),
            jnp.asarray(params.widths[i], dtype),
            saturate_inputs,
            dtype,
        )
        shape = batch + (1,) * i + (n_sets[i],) + (1,) * (k - 1 - i)
        logits = logits + jnp.reshape(log_mu, shape)
    flat = jnp.reshape(logits, batch + (int(np.prod(n_sets)),))
    return jnp.reshape(jax.nn.softmax(flat, axis=-1), batch + tuple(n_sets))


def fuzzy_inference(
    params: FuzzyParams, inputs: jnp.ndarray, *, saturate_inputs: bool = True
) -> jnp.ndarray:
    """The crisp centre-average output ``y`` (before ``output_gain``), shape ``inputs.shape[:-1]``.

    Args:
        params: a :class:`FuzzyParams` with ``k`` inputs.
        inputs: raw inputs, shape ``(..., k)``; each is multiplied by ``input_scaling``,
            then (by default) clipped to its outermost centres, then fuzzified.
        saturate_inputs: clip scaled inputs to ``[min centre, max centre]`` (default; the
            clip's gradient w.r.t. the input is zero outside). ``False`` evaluates the raw
            Gaussians (see the module docstring for how far inputs are handled).

    No vehicle, no sign convention, no gain: this is the function cross-checks call.
    """
    strengths = firing_strengths(params, inputs, saturate_inputs=saturate_inputs)
    k = params.n_inputs
    batch = strengths.shape[: strengths.ndim - k]
    n_rules = int(np.prod(params.n_sets))
    flat = jnp.reshape(strengths, batch + (n_rules,))
    outputs = jnp.reshape(jnp.asarray(params.rule_outputs, flat.dtype), (n_rules,))
    return jnp.einsum("...r,r->...", flat, outputs)


def _force_sign(sign: str) -> float:
    if sign not in SIGNS:
        raise ValueError(f"sign={sign!r} is not one of {SIGNS}")
    return -1.0 if sign == "thesis" else 1.0


def fuzzy_controller(
    inputs: Sequence[str] = ("susp_deflection", "susp_velocity"),
    *,
    sign: str = "thesis",
    saturate_inputs: bool = True,
) -> Controller:
    """One fuzzy controller per corner, params :class:`FuzzyParams` shared by the corners.

    Args:
        inputs: the observation keys fed to the inference, in order (input ``i`` of the
            params reads ``observation[inputs[i]]``); see
            :data:`~suspjax.controllers.base.OBSERVATION_KEYS`.
        sign: ``"thesis"``: the crisp output is a thesis-convention force (downward on the
            body), ``u = −G·y``; ``"spec"``: ``u = +G·y`` (SPEC §2 convention).
        saturate_inputs: see :func:`fuzzy_inference`.

    Returns:
        A memoryless :class:`~suspjax.controllers.base.Controller` (state ``()``); the force
        has shape ``(n_corners,)``, N, positive pushing the body up.
    """
    inputs = tuple(inputs)
    if not inputs:
        raise ValueError("fuzzy_controller needs at least one input")
    unknown = [name for name in inputs if name not in OBSERVATION_KEYS]
    if unknown:
        raise ValueError(
            f"unknown observation key(s) {unknown}; allowed: {sorted(OBSERVATION_KEYS)}"
        )
    factor = _force_sign(sign)

    def init(params):
        del params
        return ()

    def apply(params, observation, state):
        if params.n_inputs != len(inputs):
            raise ValueError(
                f"the fuzzy params have {params.n_inputs} inputs but the controller reads "
                f"{len(inputs)} observations {inputs}"
            )
        x = jnp.stack([jnp.asarray(observation[name]) for name in inputs], axis=-1)
        y = fuzzy_inference(params, x, saturate_inputs=saturate_inputs)
        gain = jnp.asarray(params.output_gain, y.dtype)
        return factor * gain * y, state

    return Controller(init, apply)


def linguistic_labels(n: int) -> tuple[str, ...]:
    """Labels for ``n`` ordered sets, negative to positive: 3 → N Z P, 5 → NL NS Z PS PL,
    7 → NL NM NS Z PS PM PL; even ``n`` has no Z (4 → NL NS PS PL); 1 → Z. Beyond 9 the
    magnitudes are numbered (N5 … N1 Z P1 … P5)."""
    if n < 1:
        raise ValueError(f"need at least one set, got n={n}")
    m = n // 2
    magnitudes = {
        0: [],
        1: [""],
        2: ["S", "L"],
        3: ["S", "M", "L"],
        4: ["S", "M", "L", "VL"],
    }.get(m, [str(j) for j in range(1, m + 1)])
    negative = ["N" + s for s in reversed(magnitudes)]
    positive = ["P" + s for s in magnitudes]
    return tuple(negative + (["Z"] if n % 2 else []) + positive)


def params_from_levels(
    universes: Sequence[tuple[float, float]],
    rule_table,
    *,
    output_levels=None,
    output_universe: tuple[float, float] | None = None,
    n_levels: int | None = None,
    widths=None,
    output_gain: float = 1.0,
    input_scaling=None,
    dtype=None,
) -> FuzzyParams:
    """Build :class:`FuzzyParams` with equally spaced centres over given universes.

    Args:
        universes: ``k`` pairs ``(lo, hi)``; input ``i`` gets ``n_i`` centres equally spaced
            from ``lo`` to ``hi`` (``n_i`` = size of ``rule_table``'s axis ``i``).
        rule_table: nested sequence / array of shape ``(n_1, …, n_k)`` (axis ``i`` = input
            ``i``) of output-level indices (``0 … n_out − 1``) or of labels from
            :func:`linguistic_labels` ``(n_out)``.
        output_levels: the ``n_out`` singleton values, negative to positive. Or give
            ``output_universe=(lo, hi)`` for ``n_levels`` levels equally spaced over it.
        n_levels: with ``output_universe``: default ``max index + 1`` for an index table, or
            the smallest ``n`` whose :func:`linguistic_labels` hold every label used.
        widths: Gaussian ``σ``: a scalar for every set, one per input, or ``None`` for the
            spacing at which neighbouring sets cross at ``μ = 0.5``
            (``σ = Δc / (2 √(2 ln 2))``).
        output_gain: the controller's gain ``G``.
        input_scaling: shape ``(k,)``; default ones.
        dtype: array dtype (default: JAX's default float).
    """
    dtype = dtype or jnp.result_type(float)
    universes = [tuple(map(float, u)) for u in universes]
    k = len(universes)
    table = np.asarray(rule_table, dtype=object)
    if table.ndim != k:
        raise ValueError(f"rule_table must have {k} axes (one per universe), got {table.ndim}")
    n_sets = table.shape
    is_label = [isinstance(v, str) for v in table.flat]
    if any(is_label) and not all(is_label):
        raise ValueError("rule_table must hold either all labels or all integer indices")
    if output_levels is None:
        if output_universe is None:
            raise ValueError("give output_levels or output_universe")
        if n_levels is None:
            if all(is_label):
                used = set(table.flat)
                n_levels = next(n for n in range(1, 64) if used <= set(linguistic_labels(n)))
            else:
                n_levels = int(max(int(v) for v in table.flat)) + 1
        n_out = int(n_levels)
        output_levels = np.linspace(*map(float, output_universe), n_out)
    output_levels = np.asarray(output_levels, dtype=float)
    n_out = output_levels.shape[0]
    if all(is_label):
        labels = linguistic_labels(n_out)
        bad = sorted({v for v in table.flat if v not in labels})
        if bad:
            raise ValueError(f"labels {bad} are not among the {n_out} output labels {labels}")
        index = np.vectorize(labels.index, otypes=[int])(table)
    else:
        index = table.astype(int)
        if index.min() < 0 or index.max() >= n_out:
            raise ValueError(f"rule indices must lie in 0 … {n_out - 1}")
    centres, sigmas = [], []
    if widths is None or np.ndim(widths) == 0:
        widths = [widths] * k
    if len(widths) != k:
        raise ValueError(f"widths: one per input ({k}) or a scalar, got {len(widths)}")
    for (lo, hi), n, w in zip(universes, n_sets, widths, strict=True):
        c = np.linspace(lo, hi, n)
        if w is None:
            spacing = (hi - lo) / (n - 1) if n > 1 else max(hi - lo, 1.0)
            w = spacing / (2.0 * np.sqrt(2.0 * np.log(2.0)))
        centres.append(jnp.asarray(c, dtype))
        sigmas.append(jnp.full((n,), w, dtype))
    scaling = np.ones((k,)) if input_scaling is None else np.asarray(input_scaling, float)
    params = FuzzyParams(
        centres=tuple(centres),
        widths=tuple(sigmas),
        rule_outputs=jnp.asarray(output_levels[index], dtype),
        output_gain=jnp.asarray(output_gain, dtype),
        input_scaling=jnp.asarray(scaling, dtype),
    )
    _check_params(params)
    return params


def thesis_params(variant: str = "thesis", *, dtype=None) -> FuzzyParams:
    """The thesis FLC (SPEC §5.2): inputs (deflection m, velocity m/s), 5 × 5 Gaussian sets.

    Centres: deflection −2.5, −1.25, 0, 1.25, 2.5; velocity −5, −2.5, 0, 2.5, 5; ``σ = 1``;
    singletons NL −150, NS −75, Z 0, PS 75, PL 150; gain 100; input scaling 1.

    Variants: ``"thesis"`` is Table 5.1 as printed (:data:`TABLE_5_1`), whose entry
    (vel NL, defl PL) = PL breaks the table's antisymmetry (likely a typo);
    ``"thesis_antisymmetric"`` sets that entry to Z, which makes ``y(−x) = −y(x)``.
    ``rule_outputs[i_defl, i_vel]`` (input order), i.e. Table 5.1 transposed.
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant={variant!r} is not one of {VARIANTS}")
    table = [list(row) for row in TABLE_5_1]
    if variant == "thesis_antisymmetric":
        table[0][4] = "Z"
    by_input = np.asarray(table, dtype=object).T  # [deflection, velocity]
    params = params_from_levels(
        [(-2.5, 2.5), (-5.0, 5.0)],
        by_input,
        output_levels=[-150.0, -75.0, 0.0, 75.0, 150.0],
        widths=1.0,
        output_gain=100.0,
        dtype=dtype,
    )
    return params


def local_stiffness_damping(
    params: FuzzyParams,
    *,
    sign: str = "thesis",
    deflection_index: int = 0,
    velocity_index: int = 1,
    operating_point=None,
    saturate_inputs: bool = True,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Slope of the control surface, as the stiffness and damping the controller adds.

    For a controller whose inputs ``deflection_index`` and ``velocity_index`` are the
    suspension deflection (m) and velocity (m/s), returns
    ``(k_add, c_add) = (−∂u/∂(z_s − z_u), −∂u/∂(ż_s − ż_u))`` at ``operating_point`` (raw
    inputs, shape ``(k,)``, default zeros), in N/m and N·s/m, SPEC force convention (``u``
    positive pushing the body up; ``u = ∓G·y`` by ``sign``), including ``input_scaling``
    and ``output_gain``. Positive values add to the passive spring and damper.
    """
    factor = _force_sign(sign)
    k = params.n_inputs
    dtype = jnp.result_type(params.rule_outputs, float)
    point = jnp.zeros((k,), dtype) if operating_point is None else jnp.asarray(operating_point)

    def force(x):
        y = fuzzy_inference(params, x, saturate_inputs=saturate_inputs)
        return factor * params.output_gain * y

    slope = jax.grad(force)(point)
    return -slope[deflection_index], -slope[velocity_index]
