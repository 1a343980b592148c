"""Controllers for the batched core, written elementwise over ``(B,)`` arrays.

Same pure-pair shape as :class:`suspjax.controllers.base.Controller`, and the *same
parameter pytrees* (:class:`~suspjax.controllers.fuzzy.FuzzyParams`,
:class:`~suspjax.controllers.skyhook.SkyhookParams`,
:class:`~suspjax.controllers.lqr.LQRParams`, ``()`` for passive), so a parameter set tuned
with one simulator runs unchanged in the other. The difference is the data layout:

* an observation maps each key of :data:`~suspjax.controllers.base.OBSERVATION_KEYS` to a
  tuple over the corners of ``(B,)`` arrays (one entry per road);
* ``apply`` returns the force as a tuple over the corners of ``(B,)`` arrays (N, SPEC sign);
* parameters are shared by every road, or carry one set per road with the batch axis
  *last* (the core moves it there), so indexing a parameter from the left (``centres[j]``,
  ``gain[i, j]``) gives a scalar or a ``(B,)`` array and broadcasts against the state.

The fuzzy inference is the thesis's centre-average in a separable, max-shifted form: with
``e_ij = exp(log μ_ij − max_j log μ_ij)`` (the largest is 1, so nothing underflows to 0/0)

    y = Σ_{j1, j2} R[j1, j2] e_1j1 e_2j2 / ((Σ_j e_1j) (Σ_j e_2j))

which equals :func:`suspjax.controllers.fuzzy.fuzzy_inference` (the product of
memberships factorises over the inputs, so the softmax over the 25 rules needs 10
exponentials, not 25). The shift is a constant of each input and cancels exactly, so it
carries no gradient (``stop_gradient``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax.controllers.base import OBSERVATION_KEYS
from suspjax.controllers.fuzzy import FAR_INPUT_WIDTHS, SIGNS
from suspjax.controllers.lqr import LQR_STATE_KEYS


class FastController(NamedTuple):
    """``init(params) -> state`` and ``apply(prepared, observation, state) -> (force, state)``.

    ``observation`` and ``force`` are per-corner tuples of ``(B,)`` arrays (module docstring).
    ``prepare(params) -> prepared`` runs once, outside the time loop (``None``: the params
    themselves): splitting a parameter array into its entries there, not in every step,
    keeps the reverse pass from scattering each step's cotangents back into the arrays.
    ``prepare_roads(params, batch) -> prepared``: the same for shared ``params`` read as
    per-road copies (what the wide batches' backward re-runs, :func:`suspjax.fast.core.
    simulate`; ``None``: :func:`broadcast_roads` then ``prepare``).
    """

    init: Callable[[Any], Any]
    apply: Callable[[Any, dict, Any], tuple[tuple, Any]]
    prepare: Callable[[Any], Any] | None = None
    prepare_roads: Callable[[Any, int], Any] | None = None

    def prepared(self, params):
        """What ``apply`` takes for ``params``."""
        return params if self.prepare is None else self.prepare(params)

    def prepared_roads(self, params, batch: int):
        """What ``apply`` takes for shared ``params`` as per-road copies of ``batch`` roads,
        so that reverse mode accumulates their cotangents per road (in the backward's
        carry) and reduces them once, not once per parameter and step."""
        if self.prepare_roads is not None:
            return self.prepare_roads(params, batch)
        return self.prepared(broadcast_roads(params, batch))


def broadcast_roads(params, batch: int):
    """Every leaf of ``params`` copied over a last axis of ``batch`` roads."""
    return jax.tree_util.tree_map(
        lambda x: jnp.broadcast_to(jnp.asarray(x)[..., None], jnp.shape(x) + (batch,)), params
    )


def _memoryless_init(params):
    del params
    return ()


def passive() -> FastController:
    """``u = 0`` on every corner; params ``()``."""

    def apply(params, observation, state):
        del params
        return tuple(jnp.zeros_like(x) for x in observation["susp_deflection"]), state

    return FastController(_memoryless_init, apply)


def skyhook() -> FastController:
    """``u = −c_sky ż_s`` per corner; params :class:`~suspjax.controllers.skyhook.SkyhookParams`.

    ``sky_damping`` is a scalar (every corner), shape ``(n_corners,)`` (one per corner), or
    with one set per road ``(n_corners, B)`` / ``(B,)`` (batch axis last).
    """

    def apply(params, observation, state):
        velocity = observation["body_velocity"]
        c = jnp.asarray(params.sky_damping)
        n = len(velocity)
        per_corner = c.ndim >= 1 and c.shape[0] == n and (c.ndim == 2 or n > 1)
        forces = tuple(-(c[i] if per_corner else c) * v for i, v in enumerate(velocity))
        return forces, state

    return FastController(_memoryless_init, apply)


def state_feedback() -> FastController:
    """Full-state LQR ``u = −K x``; params :class:`~suspjax.controllers.lqr.LQRParams`.

    ``x`` per corner is ``[susp_deflection, body_velocity, tire_deflection, wheel_velocity]``
    (corner 0 first), as :func:`suspjax.controllers.lqr.lqr_state`.
    """

    def apply(params, observation, state):
        per_corner = [observation[key] for key in LQR_STATE_KEYS]
        n = len(per_corner[0])
        x = [per_corner[q][c] for c in range(n) for q in range(len(LQR_STATE_KEYS))]
        gain = params  # prepared: gain[i][j], scalars or (B,)
        forces = []
        for i in range(n):
            total = gain[i][0] * x[0]
            for j in range(1, len(x)):
                total = total + gain[i][j] * x[j]
            forces.append(-total)
        return tuple(forces), state

    def prepare(params):
        g = jnp.asarray(params.gain)
        return tuple(tuple(g[i, j] for j in range(g.shape[1])) for i in range(g.shape[0]))

    return FastController(_memoryless_init, apply, prepare)


def _reduce(fn, values):
    out = values[0]
    for v in values[1:]:
        out = fn(out, v)
    return out


def _shifted_memberships(x, centres, widths, n, saturate, dtype):
    """``[exp(log μ_j(x) − max_j log μ_j(x))]`` for ``j < n`` and their sum."""
    big = float(np.finfo(dtype).max ** 0.2)
    c = [centres[j] for j in range(n)]
    inv = [1.0 / jnp.maximum(jnp.abs(widths[j]), 1.0 / big) for j in range(n)]
    lo, hi = _reduce(jnp.minimum, c), _reduce(jnp.maximum, c)
    if saturate:
        x = jnp.clip(x, lo, hi)
    else:
        reach = FAR_INPUT_WIDTHS / _reduce(jnp.minimum, inv)
        x = jnp.clip(x, lo - reach, hi + reach)
    logs = []
    for j in range(n):
        d = jnp.clip((x - c[j]) * inv[j], -big, big)
        logs.append(-0.5 * d * d)
    shift = jax.lax.stop_gradient(_reduce(jnp.maximum, logs))
    e = [jnp.exp(v - shift) for v in logs]
    return e, _reduce(jnp.add, e)


def runtime_one(x):
    """A runtime 1 from ``x``'s first element (a scalar XLA cannot fold): dividing a value
    by it is an identity that XLA treats as expensive, so it materialises the value once
    instead of recomputing it in every consumer (a "fence", :func:`suspjax.fast.simulate`).
    One scalar, not one per road: a per-road one was recomputed inside every fenced kernel
    (1 024 roads: 3.5 % of the gradient's operations, docs/PERFORMANCE.md, attempt 67)."""
    first = jnp.ravel(x)[0]
    return 1.0 + 0.0 * jnp.where(jnp.isfinite(first), first, 0.0)


def _fit(ct, primal):
    """Sum a per-road cotangent down to a shared (scalar) primal's shape."""
    return jnp.sum(ct) if jnp.ndim(primal) < jnp.ndim(ct) else ct


def _two_input_forward(cs, ws, rules, scales, xs, dtype, fence_inputs=False):
    """Forward of the 2-input centre-average, with what the hand-written backward needs.

    ``fence_inputs``: compute the clipped input and the log-shift of each input once (a
    division by :func:`runtime_one`, as in :func:`_ca2_bwd_fit`). With shared parameters
    (:func:`_centre_average_sunk`) XLA otherwise recomputes all five distances inside every
    membership's kernel (docs/PERFORMANCE.md, attempt 82)."""
    big = float(np.finfo(dtype).max ** 0.2)
    one = runtime_one(xs[0]) if fence_inputs else 1.0
    per_input = []
    for i in range(2):
        c, w = cs[i], ws[i]
        n = len(c)
        inv = [1.0 / jnp.maximum(jnp.abs(w[j]), 1.0 / big) for j in range(n)]
        lo, hi = _reduce(jnp.minimum, list(c)), _reduce(jnp.maximum, list(c))
        raw = xs[i] * scales[i]
        xt = jnp.clip(raw, lo, hi)
        xt = xt / one if fence_inputs else xt
        d = [(xt - c[j]) * inv[j] for j in range(n)]
        logs = [-0.5 * v * v for v in d]
        shift = _reduce(jnp.maximum, logs)
        shift = shift / one if fence_inputs else shift
        e = [jnp.exp(v - shift) for v in logs]
        norm = 1.0 / _reduce(jnp.add, e)
        per_input.append(
            {"p": [v * norm for v in e], "d": d, "inv": inv, "raw": raw, "lo": lo, "hi": hi}
        )
    p1, p2 = per_input[0]["p"], per_input[1]["p"]
    t1 = [_reduce(jnp.add, [rules[j][k] * p2[k] for k in range(len(p2))]) for j in range(len(p1))]
    y = _reduce(jnp.add, [p1[j] * t1[j] for j in range(len(p1))])
    return y, (per_input, t1)


@jax.custom_vjp
def _centre_average_2(cs, ws, rules, scales, xs):
    # Without differentiation: the plain form (one division, the force is one fused loop).
    dtype = jnp.result_type(*xs)
    mems, sums = [], []
    for i in range(2):
        e, total = _shifted_memberships(xs[i] * scales[i], cs[i], ws[i], len(cs[i]), True, dtype)
        mems.append(e)
        sums.append(total)
    numerator = _reduce(
        jnp.add,
        [
            mems[0][j] * _reduce(jnp.add, [rules[j][k] * mems[1][k] for k in range(len(cs[1]))])
            for j in range(len(cs[0]))
        ],
    )
    return numerator / (sums[0] * sums[1])


def _ca2_fwd(cs, ws, rules, scales, xs, fence_inputs=False):
    dtype = jnp.result_type(*xs)
    y, (per_input, t1) = _two_input_forward(cs, ws, rules, scales, xs, dtype, fence_inputs)
    return y, (cs, ws, rules, scales, xs, per_input, t1, y)


def _ca2_bwd(res, ct):
    return _ca2_bwd_fit(res, ct, _fit)


def _ca2_bwd_fit(res, ct, fit):
    cs, ws, rules, scales, xs, per_input, t1, y = res
    dtype = jnp.result_type(*xs)
    big = float(np.finfo(dtype).max ** 0.2)
    p1, p2 = per_input[0]["p"], per_input[1]["p"]
    n1, n2 = len(p1), len(p2)
    one = runtime_one(ct)

    def fence(values):
        return [v / one for v in values]

    p1, p2 = fence(p1), fence(p2)
    t2 = [_reduce(jnp.add, [rules[j][k] * p1[j] for j in range(n1)]) for k in range(n2)]
    if isinstance(rules, tuple):
        ct_rules = tuple(
            tuple(fit(ct * p1[j] * p2[k], rules[j][k]) for k in range(n2)) for j in range(n1)
        )
    else:  # a shared (n_1, n_2) table: Σ_roads ct p_1j p_2k as one product (attempt 77)
        ct_rules = jnp.stack([ct * p1[j] for j in range(n1)]) @ jnp.stack(p2).T
    # y = Σ_j p_j t_j with p = softmax(log μ): ∂y/∂log μ_j = p_j (t_j − y)
    g = (
        fence([ct * p1[j] * (t1[j] - y) for j in range(n1)]),
        fence([ct * p2[k] * (t2[k] - y) for k in range(n2)]),
    )
    ct_cs, ct_ws, ct_scales, ct_xs = [], [], [], []
    for i in range(2):
        info, gi = per_input[i], g[i]
        c, w, d, inv = cs[i], ws[i], info["d"], info["inv"]
        n = len(c)
        gd = [gi[j] * d[j] for j in range(n)]  # ∂y/∂(x̃ − c_j) = −gd_j inv_j
        ct_xt = fence([-_reduce(jnp.add, [gd[j] * inv[j] for j in range(n)])])[0]
        ct_c = [gd[j] * inv[j] for j in range(n)]
        ct_w = []
        for j in range(n):
            active = jnp.abs(w[j]) > 1.0 / big
            # inv = 1/|σ|: ∂y/∂σ = g d² inv sign(σ)
            ct_w.append(fit(jnp.where(active, gd[j] * d[j] * inv[j] * jnp.sign(w[j]), 0.0), w[j]))
        raw, lo, hi = info["raw"], info["lo"], info["hi"]
        inside = (raw > lo) & (raw < hi)
        ct_raw = jnp.where(inside, ct_xt, 0.0)
        ct_lo = jnp.where(raw <= lo, ct_xt, 0.0)
        ct_hi = jnp.where(raw >= hi, ct_xt, 0.0)
        ct_c = [
            ct_c[j] + jnp.where(c[j] == lo, ct_lo, 0.0) + jnp.where(c[j] == hi, ct_hi, 0.0)
            for j in range(n)
        ]
        ct_cs.append(tuple(fit(ct_c[j], c[j]) for j in range(n)))
        ct_ws.append(tuple(ct_w))
        ct_scales.append(fit(ct_raw * xs[i], scales[i]))
        ct_xs.append(ct_raw * scales[i])
    return tuple(ct_cs), tuple(ct_ws), ct_rules, tuple(ct_scales), tuple(ct_xs)


_centre_average_2.defvjp(_ca2_fwd, _ca2_bwd)


def _keep(ct, primal):
    """A per-road cotangent kept per road (for :func:`_centre_average_sunk`'s sinks)."""
    del primal
    return ct


@jax.custom_vjp
def _centre_average_sunk(cs, ws, rules, scales, xs, sinks):
    """:func:`_centre_average_2` reading shared (scalar) ``cs``, ``ws``, ``scales``, whose
    cotangents go per road to ``sinks`` (``(centres, widths, scales)`` as per-road arrays,
    their values unread; the shared entries get zero cotangents): the wide backward's
    recompute reads the parameters as the forward does (a scalar broadcast inside each
    kernel, not a ``(B,)`` array per parameter and kernel) and still accumulates their
    cotangents per road (docs/PERFORMANCE.md, attempt 82). The sinks' cotangents are the
    per-road terms whose sum over the roads :func:`_centre_average_2` returns."""
    del sinks
    return _centre_average_2(cs, ws, rules, scales, xs)


def _cas_fwd(cs, ws, rules, scales, xs, sinks):
    y, res = _ca2_fwd(cs, ws, rules, scales, xs, fence_inputs=True)
    return y, (res, sinks)


def _cas_bwd(res, ct):
    res, sinks = res
    ct_cs, ct_ws, ct_rules, ct_scales, ct_xs = _ca2_bwd_fit(res, ct, _keep)
    cs, ws, _, scales = res[:4]
    zeros = lambda tree: jax.tree_util.tree_map(jnp.zeros_like, tree)  # noqa: E731

    def to_sink(ct_value, sink):
        # a per-road cotangent, shaped as its sink (a broadcast would multiply a shared one)
        if jnp.shape(ct_value) != jnp.shape(sink):
            raise ValueError(
                f"a fuzzy parameter's cotangent has shape {jnp.shape(ct_value)}, its per-road "
                f"sink {jnp.shape(sink)}: the sinks must be shaped as the inputs"
            )
        return ct_value.astype(jnp.result_type(sink))

    ct_sinks = jax.tree_util.tree_map(to_sink, (ct_cs, ct_ws, ct_scales), sinks)
    return zeros(cs), zeros(ws), ct_rules, zeros(scales), ct_xs, ct_sinks


_centre_average_sunk.defvjp(_cas_fwd, _cas_bwd)


def _unpack(cs, ws, rules):
    return (
        tuple(tuple(c[j] for j in range(c.shape[0])) for c in cs),
        tuple(tuple(w[j] for j in range(w.shape[0])) for w in ws),
        tuple(tuple(rules[j, k] for k in range(rules.shape[1])) for j in range(rules.shape[0])),
    )


@jax.custom_vjp
def _centre_average_packed(cs, ws, rules, scales, xs):
    """:func:`_centre_average_2` with the shared parameters as arrays (``cs``, ``ws``: one
    ``(n_i,)`` per input, ``rules``: ``(n_1, n_2)``). Same forward; the backward works on
    ``(n_i, roads)`` rows (memberships, distances, rule sums), so the per-step cotangents of
    the 47 shared parameters are a few 2-D reductions instead of one kernel each
    (docs/PERFORMANCE.md, attempt 37)."""
    return _centre_average_2(*_unpack(cs, ws, rules), scales, xs)


def _cap_fwd(cs, ws, rules, scales, xs):
    # The residuals as (n_i, roads) rows: the backward is a few 2-D kernels, not one per set.
    dtype = jnp.result_type(*xs)
    big = float(np.finfo(dtype).max ** 0.2)
    per_input = []
    for i in range(2):
        c, w = cs[i], ws[i]
        inv = 1.0 / jnp.maximum(jnp.abs(w), 1.0 / big)
        lo, hi = jnp.min(c), jnp.max(c)
        raw = xs[i] * scales[i]
        xt = jnp.clip(raw, lo, hi)
        d = (xt[None, :] - c[:, None]) * inv[:, None]
        logs = -0.5 * d * d
        e = jnp.exp(logs - jnp.max(logs, axis=0, keepdims=True))
        p = e / jnp.sum(e, axis=0, keepdims=True)
        per_input.append((p, d, inv, raw, lo, hi))
    p1, p2 = per_input[0][0], per_input[1][0]
    t1 = jnp.sum(rules[:, :, None] * p2[None, :, :], axis=1)
    y = jnp.sum(p1 * t1, axis=0)
    return y, (cs, ws, rules, scales, xs, per_input, t1, y)


def _cap_bwd(res, ct):
    cs, ws, rules, scales, xs, per_input, t1, y = res
    dtype = jnp.result_type(*xs)
    big = float(np.finfo(dtype).max ** 0.2)
    p1, p2 = per_input[0][0], per_input[1][0]
    t2 = jnp.sum(rules[:, :, None] * p1[:, None, :], axis=0)
    ct_rules = jnp.sum((ct[None, :] * p1)[:, None, :] * p2[None, :, :], axis=2)
    # y = Σ_j p_j t_j with p = softmax(log μ): ∂y/∂log μ_j = p_j (t_j − y)
    g = (ct[None, :] * p1 * (t1 - y[None, :]), ct[None, :] * p2 * (t2 - y[None, :]))
    ct_cs, ct_ws, ct_scales, ct_xs = [], [], [], []
    for i in range(2):
        p, d, inv, raw, lo, hi = per_input[i]
        c, w = cs[i], ws[i]
        gd = g[i] * d  # ∂y/∂(x̃ − c_j) = −gd_j inv_j
        ct_xt = -jnp.sum(gd * inv[:, None], axis=0)
        inside = (raw > lo) & (raw < hi)
        ct_raw = jnp.where(inside, ct_xt, 0.0)
        ct_lo = jnp.sum(jnp.where(raw <= lo, ct_xt, 0.0))
        ct_hi = jnp.sum(jnp.where(raw >= hi, ct_xt, 0.0))
        ct_c = jnp.sum(gd, axis=1) * inv
        ct_c = ct_c + jnp.where(c == lo, ct_lo, 0.0) + jnp.where(c == hi, ct_hi, 0.0)
        active = jnp.abs(w) > 1.0 / big
        # inv = 1/|σ|: ∂y/∂σ = g d² inv sign(σ)
        ct_w = jnp.where(active, jnp.sum(gd * d, axis=1) * inv * jnp.sign(w), 0.0)
        ct_cs.append(ct_c)
        ct_ws.append(ct_w)
        ct_scales.append(jnp.sum(ct_raw * xs[i]))
        ct_xs.append(ct_raw * scales[i])
    return tuple(ct_cs), tuple(ct_ws), ct_rules, tuple(ct_scales), tuple(ct_xs)


_centre_average_packed.defvjp(_cap_fwd, _cap_bwd)


class SplitFuzzy(NamedTuple):
    """Two-input :class:`~suspjax.controllers.fuzzy.FuzzyParams` split into their entries
    (tuples of scalars, or of ``(B,)`` arrays with one set per road): what the
    hand-written centre-average takes, prepared once outside the time loop. ``rules`` may
    also be the shared ``(n_1, n_2)`` array (:func:`split_fuzzy_roads`): its backward then
    sums the rule cotangents over the roads in one matrix product. ``sinks`` (or ``None``):
    per-road ``(centres, widths, scaling)`` shaped as the shared entries' ``(B,)`` copies,
    whose values are not read — the centre-average reads the shared entries and sends their
    cotangents, per road, to the sinks (:func:`split_fuzzy_roads`)."""

    centres: tuple
    widths: tuple
    rules: tuple
    scaling: tuple
    output_gain: Any
    sinks: Any = None


def split_fuzzy(params) -> SplitFuzzy:
    """:class:`SplitFuzzy` of two-input fuzzy params."""
    n_sets = tuple(int(np.shape(c)[0]) for c in params.centres)
    return SplitFuzzy(
        tuple(tuple(params.centres[i][j] for j in range(n_sets[i])) for i in range(2)),
        tuple(tuple(params.widths[i][j] for j in range(n_sets[i])) for i in range(2)),
        tuple(
            tuple(params.rule_outputs[j, kk] for kk in range(n_sets[1])) for j in range(n_sets[0])
        ),
        (params.input_scaling[0], params.input_scaling[1]),
        params.output_gain,
    )


def split_fuzzy_roads(params, batch: int) -> SplitFuzzy:
    """:class:`SplitFuzzy` of two-input params as the wide backward's recompute reads them
    (:meth:`FastController.prepared_roads`, ``batch`` roads).

    With a shared ``(n_1, n_2)`` rule table: the table, the centres, widths and scalings
    are read shared, as the forward reads them; the centres', widths' and scalings'
    cotangents go per road to ``sinks`` (per-road copies whose values are not read), and
    the gain is a per-road copy (one product per corner). The per-road cotangents add up in
    the backward's carry and are reduced once, not per step (attempt 61); the table's is one
    ``(5, B) @ (B, 5)`` product per step instead of 25 per-road accumulators (attempt 77:
    18 fewer kernels, 10 % fewer bytes per backward step at 1 024 roads); reading the
    others shared took the backward step from 7 966 to 6 655 KiB and 2.86 to 2.76 M
    operations, the gradient 12–13 % faster (attempt 82; docs/PERFORMANCE.md). Otherwise
    (a table per road): every entry as per-road copies."""
    split = split_fuzzy(broadcast_roads(params, batch))
    if jnp.ndim(params.rule_outputs) == 2:
        shared = split_fuzzy(params)
        split = shared._replace(
            rules=jnp.asarray(params.rule_outputs),
            output_gain=split.output_gain,
            sinks=(split.centres, split.widths, split.scaling),
        )
    return split


class PackedFuzzy(NamedTuple):
    """Two-input fuzzy params with the shared entries kept as arrays (``centres``,
    ``widths``: one ``(n_i,)`` per input; ``rules``: ``(n_1, n_2)``; see
    :func:`_centre_average_packed`)."""

    centres: tuple
    widths: tuple
    rules: Any
    scaling: tuple
    output_gain: Any


def pack_fuzzy(params):
    """:class:`PackedFuzzy` of shared two-input params; :func:`split_fuzzy` of per-road ones."""
    if jnp.ndim(params.rule_outputs) != 2:
        return split_fuzzy(params)
    return PackedFuzzy(
        tuple(params.centres[:2]),
        tuple(params.widths[:2]),
        params.rule_outputs,
        (params.input_scaling[0], params.input_scaling[1]),
        params.output_gain,
    )


def _split_packed(params: PackedFuzzy) -> SplitFuzzy:
    cs, ws, rules = _unpack(params.centres, params.widths, params.rules)
    return SplitFuzzy(cs, ws, rules, params.scaling, params.output_gain)


def centre_average(
    params, inputs: Sequence, *, saturate_inputs: bool = True, custom_gradient: bool = True
):
    """The crisp centre-average ``y`` (before the gain) for raw inputs ``(x_1, ..., x_k)``.

    Elementwise: each ``x_i`` is an array (``(B,)``); returns the same shape. Equals
    :func:`suspjax.controllers.fuzzy.fuzzy_inference` (module docstring).

    With ``custom_gradient`` (the default) a two-input system with saturated inputs (the
    thesis's) is differentiated by a hand-written backward pass (the softmax's
    ``∂y/∂log μ_j = p_j (t_j − y)`` form, shared terms computed once); otherwise by JAX.
    Both give the same gradient (tested); docs/PERFORMANCE.md measures the difference.
    The hand-written one is a custom-VJP rule, so it supports reverse mode only: for
    forward mode (``jax.jvp``) pass ``custom_gradient=False``.
    """
    if isinstance(params, PackedFuzzy):
        xs = tuple(jnp.asarray(x, jnp.result_type(*inputs)) for x in inputs)
        return _centre_average_packed(
            params.centres, params.widths, params.rules, params.scaling, xs
        )
    if isinstance(params, SplitFuzzy):
        n_sets = tuple(len(c) for c in params.centres)
    else:
        n_sets = tuple(int(np.shape(c)[0]) for c in params.centres)
    k = len(n_sets)
    if len(inputs) != k:
        raise ValueError(f"the fuzzy params have {k} inputs, got {len(inputs)}")
    dtype = jnp.result_type(*inputs)
    if k == 2 and saturate_inputs and custom_gradient:
        # A hand-written backward (docs/PERFORMANCE.md: XLA's fusion of the automatic one
        # recomputed shared terms into every consumer, 20x the forward's arithmetic).
        split = params if isinstance(params, SplitFuzzy) else split_fuzzy(params)
        xs = tuple(jnp.asarray(x, dtype) for x in inputs)
        if split.sinks is not None:
            return _centre_average_sunk(
                split.centres, split.widths, split.rules, split.scaling, xs, split.sinks
            )
        return _centre_average_2(split.centres, split.widths, split.rules, split.scaling, xs)
    scaling = params.input_scaling
    mems, sums = [], []
    for i in range(k):
        e, s = _shifted_memberships(
            inputs[i] * scaling[i],
            params.centres[i],
            params.widths[i],
            n_sets[i],
            saturate_inputs,
            dtype,
        )
        mems.append(e)
        sums.append(s)
    rules = params.rule_outputs

    def contract(prefix, axis):
        # Σ over the remaining inputs of R[prefix, j, ...] Π e: unrolled (static sizes).
        if axis == k:
            return rules[prefix]
        terms = [mems[axis][j] * contract(prefix + (j,), axis + 1) for j in range(n_sets[axis])]
        return _reduce(jnp.add, terms)

    return contract((), 0) / _reduce(jnp.multiply, sums)


#: ``stack_corners="auto"`` stacks the corners (and ``pack_params="auto"`` packs the
#: parameters, :mod:`suspjax.fast.core` shapes the step for launches) for batches of at
#: most this many roads. Above ≈ 80 roads the packed backward falls off a cliff (its
#: ``(5, 5, B)`` temporaries leaving the first-level cache, presumably): the tuning
#: gradient at 96 roads took 192 ms packed against 126 ms in the wide layout, at 256 roads
#: 469 against 264 ms, while at 64 the small layout is still 25 % faster (78 against
#: 103 ms; docs/PERFORMANCE.md, attempt 64).
STACK_BELOW = 64


def check_stack(stack_corners) -> None:
    """Refuse a ``stack_corners`` other than ``True``, ``False`` or ``"auto"``."""
    if not (isinstance(stack_corners, bool) or stack_corners == "auto"):
        raise ValueError(f"stack_corners={stack_corners!r} is not one of (True, False, 'auto')")


def fuzzy_controller(
    inputs: Sequence[str] = ("susp_deflection", "susp_velocity"),
    *,
    sign: str = "thesis",
    saturate_inputs: bool = True,
    custom_gradient: bool = True,
    stack_corners: bool | str = "auto",
    pack_params: bool | str = "auto",
) -> FastController:
    """The batched twin of :func:`suspjax.controllers.fuzzy.fuzzy_controller` (same arguments;
    ``custom_gradient`` as in :func:`centre_average`).

    ``stack_corners``: run one inference over the corners concatenated, ``(n_corners B,)``,
    instead of one per corner — half the operations per step, which matters where the step
    is bound by the number of kernels, not their width (small batches, and their gradient;
    docs/PERFORMANCE.md). ``"auto"``: for batches of at most :data:`STACK_BELOW` roads.

    ``pack_params``: keep the shared rule table, centres and widths as arrays inside the
    loop (:class:`PackedFuzzy`), so reverse mode reduces their per-step cotangents in a few
    2-D kernels instead of one per entry (docs/PERFORMANCE.md, attempt 37: the gradient at
    16 roads 15–30 % faster, the tuning step's compile ≈ 25 % shorter, but the gradient at
    1024 roads 2.3× slower); ``"auto"`` (default): packed where the corners are stacked
    (small batches), split into scalars (:class:`SplitFuzzy`) otherwise; ``False``: always
    split (the previous behaviour).

    One inference per corner with the shared :class:`~suspjax.controllers.fuzzy.FuzzyParams`;
    ``u = −G y`` with ``sign="thesis"`` (the default), ``+G y`` with ``"spec"``.
    """
    inputs = tuple(inputs)
    unknown = [name for name in inputs if name not in OBSERVATION_KEYS]
    if not inputs or unknown:
        raise ValueError(
            f"fuzzy_controller needs observation keys from {sorted(OBSERVATION_KEYS)}, "
            f"got {list(inputs)}"
        )
    if sign not in SIGNS:
        raise ValueError(f"sign={sign!r} is not one of {SIGNS}")
    check_stack(stack_corners)
    if pack_params not in (True, False, "auto"):
        raise ValueError(f"pack_params={pack_params!r} is not one of True, False, 'auto'")
    factor = -1.0 if sign == "thesis" else 1.0

    def apply(params, observation, state):
        n = len(observation[inputs[0]])
        batch = jnp.shape(observation[inputs[0]][0])
        stack = stack_corners is True or (
            stack_corners == "auto" and len(batch) == 1 and batch[0] <= STACK_BELOW
        )
        if isinstance(params, PackedFuzzy) and not (
            pack_params is True or (stack and n > 1)
        ):  # "auto" on a large batch: the scalar split (slicing is hoisted out of the loop)
            params = _split_packed(params)
        if stack and n > 1 and jnp.ndim(params.output_gain) == 0:
            # One inference over (n_corners B,): half the ops (and the compile) of one per corner.
            x = [jnp.concatenate(observation[name]) for name in inputs]
            y = centre_average(
                params, x, saturate_inputs=saturate_inputs, custom_gradient=custom_gradient
            )
            u = factor * params.output_gain * y
            size = u.shape[0] // n
            return tuple(u[i * size : (i + 1) * size] for i in range(n)), state
        forces = []
        for corner in range(n):
            x = [observation[name][corner] for name in inputs]
            y = centre_average(
                params, x, saturate_inputs=saturate_inputs, custom_gradient=custom_gradient
            )
            forces.append(factor * params.output_gain * y)
        return tuple(forces), state

    split = len(inputs) == 2 and saturate_inputs and custom_gradient
    prepare = (pack_fuzzy if pack_params else split_fuzzy) if split else None
    return FastController(_memoryless_init, apply, prepare, split_fuzzy_roads if split else None)


def dead_corner(controller: FastController, corner: int) -> FastController:
    """As :func:`suspjax.controllers.faults.dead_corner`: the force at ``corner`` is 0."""
    corner = int(corner)

    def apply(params, observation, state):
        force, state = controller.apply(params, observation, state)
        if not 0 <= corner < len(force):
            raise ValueError(f"corner={corner} is not a corner index in 0 … {len(force) - 1}")
        return tuple(jnp.zeros_like(f) if i == corner else f for i, f in enumerate(force)), state

    return controller._replace(apply=apply)


def single_controller(controller: FastController, source_corner: int) -> FastController:
    """As :func:`suspjax.controllers.faults.single_controller`: one controller fed with
    ``source_corner``'s observations drives every actuator with its force."""
    source = int(source_corner)

    def apply(params, observation, state):
        replicated = {k: tuple(v[source] for _ in v) for k, v in observation.items()}
        force, state = controller.apply(params, replicated, state)
        return tuple(force[source] for _ in force), state

    return controller._replace(apply=apply)
