"""The batched closed loop: RK4, zero-order hold, metrics and cost accumulated in the scan.

Same closed loop as :func:`suspjax.rollout.simulate` + :func:`suspjax.metrics.compute_metrics`
(+ :func:`suspjax.cost.cost_terms`), restructured for throughput and memory:

* the state is a tuple of ``(B,)`` arrays (:mod:`suspjax.fast.models`), the controller is
  elementwise (:mod:`suspjax.fast.controllers`): every operation in the time step is a
  wide elementwise loop over the roads;
* the metrics are accumulated inside the scan — running sums of squares, maxima, counts,
  the ISO 2631-1 Wk filter's state, the step-response bookkeeping — so no trajectory is
  stored unless asked for (``outputs=``); an 8192-road × 5 s batch needs its roads and a
  few hundred bytes per road;
* time runs as an outer scan over chunks of ``chunk`` steps and an inner scan inside each
  chunk: the roads are read chunk by chunk (sliced and transposed to time-major inside the
  loop, so the caller's ``(B, 2 n_steps + 1, n_corners)`` layout is never copied whole),
  partial sums are added per chunk (two-level summation: better float32 accuracy), and in
  reverse mode ``jax.checkpoint`` keeps only each step's carry (``checkpoint="step"``) or
  only the chunk boundaries (``"chunk"``, ``"both"``: ``O(B × chunk)`` memory instead of
  ``O(B × n_steps)``); ``"adjoint"`` keeps each step's carry too (the Wk filters' outputs
  in place of their state), in a time loop with a hand-built reverse pass
  (:mod:`suspjax.fast.adjoint`).

Accumulation order differs from the per-road code, so results agree to rounding (tested in
float64 against the per-road simulator, metrics and cost).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax.cost import TERMS, CostSpec
from suspjax.fast.adjoint import WK, LoopPlan, segments, time_loop
from suspjax.fast.controllers import STACK_BELOW, FastController, check_stack, runtime_one
from suspjax.fast.models import FastModel, StageValues, replace_value, rk4
from suspjax.iso2631 import _normal_form
from suspjax.metrics import METRICS, ONSET_TOLERANCE, SETTLING_BAND, _names
from suspjax.rollout import DIVERGENCE_THRESHOLD

#: Per-corner signals an observation offers (and ``roll``/``roll_rate``, 0 without roll).
OBSERVED = (
    "susp_deflection",
    "susp_velocity",
    "body_displacement",
    "body_velocity",
    "body_acc",
    "wheel_velocity",
    "tire_deflection",
    "roll",
    "roll_rate",
)


class FastResult(NamedTuple):
    """What :func:`simulate` returns; every entry has a leading road axis ``B``.

    Attributes:
        metrics: ``{name: (B,)}`` with the names of :func:`suspjax.metrics.metric_names`,
            or ``None`` with ``metrics=False``.
        cost: ``{term: (B,)}`` with :data:`suspjax.cost.TERMS` and ``"total"`` (the
            per-road values of :func:`suspjax.cost.cost_terms`), or ``None`` without ``cost``.
        final_state: ``(B, n_state)``, the state at ``t = n_steps dt``.
        diverged: ``(B,)`` bool, as :attr:`suspjax.rollout.SimResult.diverged`.
        divergence_step: ``(B,)`` int, first bad sample (``n_steps`` if none).
        outputs: the requested signals, ``{name: (B, n_steps, n_corners)}`` for per-corner
            ones and ``(B, n_steps)`` for whole-body ones (``roll`` ...), or ``None``.
    """

    metrics: dict | None
    cost: dict | None
    final_state: jnp.ndarray
    diverged: jnp.ndarray
    divergence_step: jnp.ndarray
    outputs: dict | None


def _observation(sig: dict, n_corners: int) -> dict:
    obs = {k: sig[k] for k in OBSERVED[:-2]}
    for key in OBSERVED[-2:]:
        value = sig.get(key)
        if value is None:
            value = jnp.zeros_like(sig["susp_deflection"][0])
        obs[key] = (value,) * n_corners
    return obs


def _batch_last(tree):
    return jax.tree_util.tree_map(lambda x: jnp.moveaxis(jnp.asarray(x), 0, -1), tree)


def pick_chunk(n_steps: int, chunk: int) -> int:
    """The chunk length used for ``n_steps``: the divisor of ``n_steps`` nearest to ``chunk``
    within ``[chunk / 2, 2 chunk]``, else ``chunk`` (the remainder runs as a second scan)."""
    chunk = max(1, min(int(chunk), n_steps))
    best = None
    for k in range(max(1, chunk // 2), min(n_steps, 2 * chunk) + 1):
        if n_steps % k == 0 and (best is None or abs(k - chunk) < abs(best - chunk)):
            best = k
    return best or chunk


class _Accumulator:
    """Running statistics of one run (static description + per-step update)."""

    def __init__(self, *, metrics, cost, step_like, k_metrics, k_cost, n_corners, has_roll):
        self.metrics, self.cost, self.step_like = metrics, cost, step_like
        self.k_metrics, self.k_cost = k_metrics, k_cost
        self.n, self.has_roll = n_corners, has_roll
        self.share = False
        kinds = {}
        corners = range(n_corners)
        if metrics:
            for name in ("ss_acc", "ss_wk", "ss_defl", "ss_tire", "ss_force"):
                kinds.update({(name, c): "sum" for c in corners})
            for name in ("n_over", "n_lift", "s_power"):
                kinds.update({(name, c): "sum" for c in corners})
            for name in ("max_acc", "max_defl", "max_force"):
                kinds.update({(name, c): "max" for c in corners})
            if has_roll:
                kinds[("ss_roll", 0)] = "sum"
                kinds[("ss_roll_rate", 0)] = "sum"
            if step_like:
                kinds.update({("last_out", c): "max" for c in corners})
                kinds.update({("excursion", c): "max" for c in corners})
        if cost is not None:
            self.share = metrics and k_cost == k_metrics
            names = ("pen_travel", "pen_force")
            if not self.share:
                names += ("c_wk", "c_tire", "c_defl", "c_force")
            for name in names:
                kinds.update({(name, c): "sum" for c in corners})
        self.kinds = kinds

    def identity(self, like):
        out = {}
        for key in self.kinds:
            if key[0] == "last_out":
                out[key] = jnp.full(like.shape, -1, jnp.int32)
            elif key[0] == "excursion":
                out[key] = jnp.full_like(like, -np.finfo(like.dtype).max)
            else:
                out[key] = jnp.zeros_like(like)
        return out

    def combine(self, acc, new):
        return {
            key: (acc[key] + new[key]) if kind == "sum" else jnp.maximum(acc[key], new[key])
            for key, kind in self.kinds.items()
        }

    def update(self, acc, sig, wk, k, ctx):
        """Add step ``k``'s contributions (``wk``: the Wk-weighted acceleration per corner)."""
        out = dict(acc)

        def window(k0):
            return None if k0 == 0 else (k >= k0)

        def masked(x, mask, fill=0.0):
            return x if mask is None else jnp.where(mask, x, fill)

        acc_sig, defl, force = sig["body_acc"], sig["susp_deflection"], sig["force"]
        tire, sv = sig["tire_load"], sig["susp_velocity"]

        def add_squares(names, c, m):
            # ride (Wk), handling (tire load ratio), travel, effort: shared by metrics and cost
            ratio = tire[c] * ctx["inv_static"][c]
            for name, x in zip(names, (wk[c], ratio, defl[c], force[c]), strict=True):
                out[name, c] = acc[name, c] + masked(x * x, m)

        if self.metrics:
            m = window(self.k_metrics)
            for c in range(self.n):
                a, d, u = acc_sig[c], defl[c], force[c]
                out["ss_acc", c] = acc["ss_acc", c] + masked(a * a, m)
                add_squares(("ss_wk", "ss_tire", "ss_defl", "ss_force"), c, m)
                over = (jnp.abs(d) > ctx["travel_limit"][c]).astype(a.dtype)
                lift = (ctx["static"][c] + tire[c] <= ctx["lift_threshold"]).astype(a.dtype)
                out["n_over", c] = acc["n_over", c] + masked(over, m)
                out["n_lift", c] = acc["n_lift", c] + masked(lift, m)
                out["s_power", c] = acc["s_power", c] + masked(jnp.maximum(u * sv[c], 0.0), m)
                out["max_acc", c] = jnp.maximum(acc["max_acc", c], masked(jnp.abs(a), m))
                out["max_defl", c] = jnp.maximum(acc["max_defl", c], masked(jnp.abs(d), m))
                out["max_force", c] = jnp.maximum(acc["max_force", c], masked(jnp.abs(u), m))
                if self.step_like:
                    err = sig["body_displacement"][c] - ctx["reference"][c]
                    outside = jnp.abs(err) > ctx["band"]
                    out["last_out", c] = jnp.where(outside, k, acc["last_out", c])
                    out["excursion", c] = jnp.maximum(
                        acc["excursion", c], ctx["direction"][c] * err
                    )
            if self.has_roll:
                r, rr = sig["roll"], sig["roll_rate"]
                out["ss_roll", 0] = acc["ss_roll", 0] + masked(r * r, m)
                out["ss_roll_rate", 0] = acc["ss_roll_rate", 0] + masked(rr * rr, m)
        if self.cost is not None:
            m = window(self.k_cost)
            spec = self.cost
            for c in range(self.n):
                d, u = defl[c], force[c]
                ot = jax.nn.relu(jnp.abs(d) - spec.travel_limit)
                of = jax.nn.relu(jnp.abs(u) - spec.force_limit)
                out["pen_travel", c] = acc["pen_travel", c] + masked(ot * ot, m)
                out["pen_force", c] = acc["pen_force", c] + masked(of * of, m)
                if not self.share:
                    add_squares(("c_wk", "c_tire", "c_defl", "c_force"), c, m)
        return out


def _safe_sqrt(mean_square):
    positive = mean_square > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, mean_square, 1.0)), 0.0)


def _finish_metrics(acc, corner_names, n_steps, k0, dt, ctx, has_roll, step_like):
    n = len(corner_names)
    count = float(n_steps - k0)
    per = {}
    for c in range(n):
        per[c] = {
            "rms_body_acc": _safe_sqrt(acc["ss_acc", c] / count),
            "rms_body_acc_wk": _safe_sqrt(acc["ss_wk", c] / count),
            "peak_body_acc": acc["max_acc", c],
            "rms_susp_travel": _safe_sqrt(acc["ss_defl", c] / count),
            "max_susp_travel": acc["max_defl", c],
            "time_over_travel_limit": dt * acc["n_over", c],
            "rms_tire_load_ratio": _safe_sqrt(acc["ss_tire", c] / count),
            "liftoff_time": dt * acc["n_lift", c],
            "rms_force": _safe_sqrt(acc["ss_force", c] / count),
            "peak_force": acc["max_force", c],
            "mean_power": acc["s_power", c] / count,
        }
        if step_like:
            last = acc["last_out", c]
            span = jnp.maximum(last - ctx["onset"], 0).astype(ctx["band"].dtype) * dt
            per[c]["settling_time"] = jnp.where(last >= 0, span, 0.0)
            ref = ctx["reference"][c]
            applicable = jnp.abs(ref) > ctx["band"]
            magnitude = jnp.where(applicable, jnp.abs(ref), 1.0)
            excursion = jnp.maximum(acc["excursion", c], 0.0)
            per[c]["overshoot"] = jnp.where(applicable, 100.0 * excursion / magnitude, 0.0)
    whole = {}
    if has_roll:
        whole["rms_roll"] = _safe_sqrt(acc["ss_roll", 0] / count)
        whole["rms_roll_rate"] = _safe_sqrt(acc["ss_roll_rate", 0] / count)
    out = {}
    for name, info in METRICS.items():
        if info.per_corner and name in per[0]:
            for c, corner in enumerate(corner_names):
                out[f"{name}_{corner}" if corner else name] = per[c][name]
        elif name in whole:
            out[name] = whole[name]
    return out


def _finish_cost(acc, n, n_steps, k0, spec: CostSpec, share: bool):
    count = float(n_steps - k0)
    keys = (
        ("ss_wk", "ss_tire", "ss_defl", "ss_force")
        if share
        else ("c_wk", "c_tire", "c_defl", "c_force")
    )

    def corner_mean(name, fn):
        return sum(fn(acc[name, c]) for c in range(n)) / n

    def rms(name):
        return corner_mean(name, lambda s: _safe_sqrt(s / count))

    ref, w = spec.references, spec.weights
    terms = {
        "ride": w.ride * rms(keys[0]) / ref.ride,
        "handling": w.handling * rms(keys[1]) / ref.handling,
        "travel": w.travel * rms(keys[2]) / ref.travel,
        "effort": w.effort * rms(keys[3]) / ref.force_scale,
        "travel_penalty": w.travel_penalty
        * corner_mean("pen_travel", lambda s: s / count)
        / spec.travel_limit**2,
        "force_penalty": w.force_penalty
        * corner_mean("pen_force", lambda s: s / count)
        / spec.force_limit**2,
    }
    terms["total"] = sum(terms[t] for t in TERMS)
    return terms


@jax.custom_vjp
def _ct_fence(one, values):
    """Identity on ``values``; in reverse mode their cotangents are divided by the runtime 1
    ``one``, so XLA computes each once instead of inside every consumer (see ``fence``)."""
    return values


def _ct_fence_fwd(one, values):
    return values, one


def _ct_fence_bwd(one, ct):
    return jnp.zeros_like(one), tuple(c / one for c in ct)


_ct_fence.defvjp(_ct_fence_fwd, _ct_fence_bwd)


@jax.custom_jvp
def _forward_fence(one, value):
    """``value / one``: a fence in the forward pass only. Its tangent is the input's, so the
    cotangent is not divided by ``one`` and XLA may fuse it into its consumers (attempt 56:
    for the RK4 stage derivatives and the step's signals the gradient at 16 roads is 6 %
    faster; for the plant's own fences, sin/cos and forces, it is slower, so those keep the
    division; used for batches of at most STACK_BELOW roads)."""
    return value / one


@_forward_fence.defjvp
def _forward_fence_jvp(primals, tangents):
    one, value = primals
    return value / one, tangents[1]  # d(v / 1) = dv: `one` is a constant 1


#: The values of :func:`simulate`'s ``checkpoint``.
CHECKPOINT_MODES = ("step", "chunk", "both", None, "adjoint")


def _check_count(name: str, value) -> None:
    """``chunk`` / ``unroll``: a whole number of steps >= 1. Before, ``chunk=0`` or ``-3``
    ran silently as chunks of one step and ``unroll=0`` did not finish compiling."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}={value!r}: must be a whole number of steps >= 1")


def _skip_steps(skip, dt, n_steps, what):
    k0 = int(round(float(skip) / float(dt)))
    if k0 < 0 or k0 >= n_steps:
        raise ValueError(
            f"{what}={skip} s is {k0} samples; it must be >= 0 and leave at least one of the "
            f"{n_steps} samples"
        )
    return k0


def _wk_matrices(sections):
    """The cascade of normal-form sections as one linear map (float64):
    ``x' = A x + b u``, ``y = g . x + h u``."""
    n = 2 * len(sections)
    a = np.zeros((n, n))
    b = np.zeros(n)
    g = np.zeros(n)  # u_i = g . x + h u, the input of section i
    h = 1.0
    for i, (sigma, omega, c1, c2, d) in enumerate(sections):
        j = 2 * i
        a[j] += g
        b[j] += h
        a[j, j] += sigma
        a[j, j + 1] -= omega
        a[j + 1, j] += omega
        a[j + 1, j + 1] += sigma
        g = d * g
        g[j] += c1
        g[j + 1] += c2
        h = d * h
    return a, b, g, h


class _Options(NamedTuple):
    """The static options of :func:`simulate` (documented there) that a block run uses."""

    metrics: bool = True
    travel_limit: Any = 0.1
    step_like: bool = False
    skip: float = 0.0
    cost: CostSpec | None = None
    outputs: tuple[str, ...] = ()
    batch_params: bool = False
    chunk: int = 100
    checkpoint: str | None = "step"
    unroll: int = 1
    fence: bool = True
    grad_fence: bool = False
    stack_corners: bool | str = "auto"


def _simulate_block(
    model: FastModel,
    vehicle: Any,
    controller: FastController,
    controller_params: Any,
    roads: jnp.ndarray,
    dt: float,
    opts: _Options,
) -> FastResult:
    """:func:`simulate` on one block of roads (every road at once)."""
    metrics, travel_limit, step_like, skip, cost = opts[:5]
    outputs, batch_params, chunk, checkpoint, unroll, fence, grad_fence, stack_corners = opts[5:]
    roads = jnp.asarray(roads)
    n_c = model.n_corners
    if roads.ndim != 3 or roads.shape[2] != n_c or roads.shape[1] % 2 != 1:
        raise ValueError(f"roads must have shape (B, 2 * n_steps + 1, {n_c}), got {roads.shape}")
    batch, n_steps = roads.shape[0], (roads.shape[1] - 1) // 2
    dtype = roads.dtype
    k_metrics = _skip_steps(skip, dt, n_steps, "skip")
    k_cost = _skip_steps(cost.skip, dt, n_steps, "cost.skip") if cost is not None else 0
    params = _batch_last(controller_params) if batch_params else controller_params
    params = controller.prepared(params)  # once, outside the time loop

    zero = jnp.zeros((batch,), dtype)
    probe = model.signals(vehicle, model.initial_state(batch, dtype), (zero,) * n_c, (zero,) * n_c)
    has_roll = "roll" in probe
    for name in outputs:
        if name not in probe:
            raise ValueError(f"unknown output {name!r}; allowed: {sorted(probe)}")

    static = tuple(jnp.asarray(s, dtype) for s in model.static_tire_load(vehicle))
    limit = jnp.broadcast_to(jnp.asarray(travel_limit, dtype), (n_c,))
    smoothing = jnp.asarray(getattr(vehicle, "liftoff_smoothing", 0.0), dtype)
    ctx = {
        "static": static,
        "inv_static": tuple(1.0 / s for s in static),
        "travel_limit": tuple(limit[c] for c in range(n_c)),
        "lift_threshold": math.log(2.0) * smoothing,
    }
    if step_like and metrics:
        samples = roads[:, 0:-1:2, :]  # the road at t_k, as the per-road outputs see it
        scale = jnp.max(jnp.abs(samples), axis=(1, 2))
        moved = jnp.any(
            jnp.abs(samples - samples[:, :1, :]) > ONSET_TOLERANCE * scale[:, None, None], axis=2
        )
        reference = roads[:, 2 * n_steps - 2, :]
        ctx.update(
            onset=jnp.argmax(moved, axis=1).astype(jnp.int32),
            band=SETTLING_BAND * scale,
            reference=tuple(reference[:, c] for c in range(n_c)),
            direction=tuple(jnp.sign(reference[:, c]) for c in range(n_c)),
        )
    accumulator = _Accumulator(
        metrics=metrics,
        cost=cost,
        step_like=step_like and metrics,
        k_metrics=k_metrics,
        k_cost=k_cost,
        n_corners=n_c,
        has_roll=has_roll,
    )
    sections = _normal_form(float(dt))
    # Small batches are bound by the number of kernels per step, not their width (as the
    # fuzzy controller's stack_corners): filter the corners' accelerations as one array, and
    # shape the gradient for launches (forward-only fences, the recompute of attempt 57).
    small = batch <= STACK_BELOW
    stack_wk = n_c > 1 and (stack_corners is True or (stack_corners == "auto" and small))
    use_fence = fence
    use_ct_fence = fence and grad_fence
    one = runtime_one(roads)  # dividing by it: a fence (compute a value once)

    def fence_fn(values):
        return tuple(v / one for v in values)

    def forward_fence_fn(values):
        if not small:  # wide kernels: recomputed cotangents cost (1 024 roads: +29 %)
            return fence_fn(values)
        return tuple(_forward_fence(one, v) for v in values)

    # the Wk sections as one linear map, for the small batches' recompute (attempt 54)
    wk_map = tuple(jnp.asarray(m, dtype) for m in _wk_matrices(sections)) if small else None

    def ct_fence_fn(values):
        return _ct_fence(one, tuple(values))

    # Wide batches: the recompute reads the controller's parameters as per-road copies
    # (the layout of batch_params) made once outside the loop, so reverse mode accumulates
    # their cotangents per road in the backward's carry and reduces them once, instead of
    # reducing one per shared parameter and step (XLA:CPU splits each into a reduce-window
    # and a reduce: two launches; attempt 61). The forward reads the shared values. What
    # a controller keeps shared there is its choice (FastController.prepared_roads: the
    # fuzzy rule table, whose cotangent is one matrix product per step; attempt 77; and
    # its centres, widths and scalings, read shared with their cotangents sent per road to
    # per-road sinks, attempt 82).
    per_road = not small and checkpoint == "adjoint" and not batch_params
    params_roads = None
    if per_road:
        params_roads = controller.prepared_roads(controller_params, batch)

    # The model's stage values (fast.front_axle's store_stages) stored by the adjoint's
    # forward and read back by its re-run instead of recomputing the RK4 stages: wide
    # batches where the model asks (attempt 86), small ones always (attempt 101: ≤ 4 KiB
    # per step, the recompute's kernels gone from the launch-bound backward).
    store_stages = (
        model.stage_values is not None
        and model.step is None
        and ((per_road and model.store_wide_stages) or (small and checkpoint == "adjoint"))
    )

    def step(carry, xs, recompute=False, saved_wk_out=None, emit_wk_out=False):
        # recompute: the step as the backward pass of checkpoint="adjoint" re-runs it (the
        # same function). Small batches: no fences on the RK4 stage derivatives (attempt 57:
        # gradient -3 %) and the Wk filter as one linear map (attempt 54); wide ones: the
        # per-road parameter copies. emit_wk_out: also return the Wk filters' outputs (what
        # the adjoint stores instead of their state); saved_wk_out: those outputs, as the
        # backward's re-run takes them (see below); with store_stages, the extra outputs and
        # saved_wk_out are (Wk outputs, one (4, B) array of StageValues per RK4 stage).
        saved_stages = None
        if store_stages and saved_wk_out is not None:
            saved_wk_out, saved_stages = saved_wk_out
        lean = recompute and small
        wide_recompute = recompute and per_road  # recompute=True is only passed to these two
        state, ctrl_state, held, wk_state, acc, first_bad = carry
        r0, r_half, r1, k = xs
        r0, r_half, r1 = (tuple(r[c] for c in range(n_c)) for r in (r0, r_half, r1))
        fz = fence_fn if use_fence else None
        cz = ct_fence_fn if use_ct_fence else None
        if cz is not None:
            state, held = cz(state), cz(held)
        aux = model.prepare(vehicle, state, fz)
        aux_obs = aux_sig = aux
        stages = None
        if saved_stages is not None:
            # each stage's stored values read once (a fence), in RK4's order; the first
            # stage is at the step's state, so the signals read its sin/cos too (the
            # observation's held command makes another moment: that one is computed)
            stages = [StageValues(*fence_fn((v,))[0]) for v in saved_stages]
            aux_obs, aux_sig = stages[0]._replace(moment=None), stages[0]
        obs = _observation(model.signals(vehicle, state, held, r0, fz, aux_obs), n_c)
        ctrl_params = params_roads if wide_recompute else params
        command, ctrl_state = controller.apply(ctrl_params, obs, ctrl_state)
        command = tuple(jnp.asarray(u, dtype) for u in command)
        if cz is not None:
            command = cz(command)
        sig = model.signals(vehicle, state, command, r0, fz, aux_sig)
        if use_fence:
            # forward-only fences here and on the stage derivatives (attempt 56)
            ff = forward_fence_fn
            sig = {k: ff(v) if isinstance(v, tuple) else ff((v,))[0] for k, v in sig.items()}
        wk_in = sig["body_acc"]
        if stack_wk:  # one filter over the corners side by side: half the operations
            wk_in = (jnp.concatenate(wk_in),)
        # Each filter's state is one (2 n_sections, width) array, not 2 n_sections arrays:
        # one kernel writes it per step (forward -11 %, gradient -8 % at 16 roads, run 6);
        # separate rows in the reverse-mode layouts of wide batches (wk0 below).
        wk_out, new_wk = [], []
        for c in range(len(wk_in)):
            u, x = wk_in[c], wk_state[c]
            if lean:
                # The sections as one linear map over the whole state array: its backward
                # is two reductions, where the row form's is a sum of one padded array
                # per row, each evaluated at every element (attempt 54: gradient -3 %).
                # Not in the forward: 8 x 8 products per road cost 17 % at 64 roads.
                a_m, b_v, g_v, h_s = wk_map
                y = jnp.sum(g_v[:, None] * x, axis=0) + h_s * u
                wk_out.append(y if saved_wk_out is None else replace_value(y, saved_wk_out[c]))
                new_wk.append(
                    jnp.sum(a_m[:, :, None] * x[None, :, :], axis=1) + b_v[:, None] * u[None, :]
                )
                continue
            rows = []
            for i, (sigma, omega, c1, c2, d) in enumerate(sections):
                x1, x2 = x[2 * i], x[2 * i + 1]
                y = c1 * x1 + c2 * x2 + d * u
                rows += [sigma * x1 - omega * x2 + u, omega * x1 + sigma * x2]
                u = y
                if wide_recompute:
                    # each section's input cotangent computed once, not inside every later
                    # section's kernels (attempt 68: 8 % fewer operations)
                    u = ct_fence_fn((u,))[0]
            if saved_wk_out is not None:
                u = replace_value(u, saved_wk_out[c])
            wk_out.append(u)
            new_wk.append(tuple(rows) if isinstance(x, tuple) else jnp.stack(rows))
        new_wk = tuple(new_wk)
        emitted = tuple(wk_out)
        if stack_wk:
            wk_out = [wk_out[0][c * batch : (c + 1) * batch] for c in range(n_c)]
        acc = accumulator.update(acc, sig, wk_out, k, ctx)
        magnitude = jnp.abs(state[0])
        for s in state[1:]:
            magnitude = jnp.maximum(magnitude, jnp.abs(s))
        healthy = magnitude < DIVERGENCE_THRESHOLD  # False for NaN too
        first_bad = jnp.minimum(first_bad, jnp.where(healthy, n_steps, k))

        recorded = []  # the forward's stage values (store_stages), in RK4's order
        stage_aux = iter(stages or ())

        def derivative(s, r):
            if stages is not None:
                return model.derivative(vehicle, s, command, r, fz, next(stage_aux))
            if store_stages and emit_wk_out:
                d, values = model.stage_values(vehicle, s, command, r, fz, aux)
                recorded.append(jnp.stack(values))
                return d
            return model.derivative(vehicle, s, command, r, fz, aux)

        if model.step is not None:  # the plant's hand-derived adjoint (attempt 34)
            new_state = model.step(
                one if use_fence else None, vehicle, state, command, (r0, r_half, r1), dt
            )
        else:
            stage_fence = forward_fence_fn if use_fence and not lean else None
            new_state = rk4(derivative, state, dt, r0, r_half, r1, fence=stage_fence, ct_fence=cz)
        ys = {name: sig[name] for name in outputs}
        new_carry = (new_state, ctrl_state, command, new_wk, acc, first_bad)
        if emit_wk_out:
            return new_carry, ys, ((emitted, tuple(recorded)) if store_stages else emitted)
        return new_carry, ys

    step_fn = step
    if checkpoint in ("step", "both"):
        step_fn = jax.checkpoint(step, prevent_cse=False)

    def run_steps(carry, start, length):
        state, ctrl_state, held, wk_state, totals, first_bad = carry
        inner0 = (state, ctrl_state, held, wk_state, accumulator.identity(zero), first_bad)
        (state, ctrl_state, held, wk_state, part, first_bad), ys = jax.lax.scan(
            step_fn, inner0, segments(roads, start, length), unroll=unroll
        )
        totals = accumulator.combine(totals, part)
        return (state, ctrl_state, held, wk_state, totals, first_bad), ys

    k_len = pick_chunk(n_steps, chunk)
    n_chunks, rest = divmod(n_steps, k_len)

    def chunk_body(carry, index):
        return run_steps(carry, index * k_len, k_len)

    remat_chunks = checkpoint in ("chunk", "both")
    if remat_chunks:
        chunk_body = jax.checkpoint(chunk_body)
    wk_width = n_c * batch if stack_wk else batch
    wk0 = tuple(
        jnp.zeros((2 * len(sections), wk_width), dtype) for _ in range(1 if stack_wk else n_c)
    )
    if not small and checkpoint in ("adjoint", "both", "chunk"):
        # Wide batches in a reverse-mode layout: each filter's state as separate rows. The
        # cotangent of a stacked state's row reads is a stacked array the backward has to
        # assemble per step (1 024 roads: gradient -14 %, attempt 60); the forward is
        # ≈ 3 % faster stacked, so simulate's default ("step") keeps it stacked.
        wk0 = tuple(tuple(w) for w in wk0)
    carry = (
        model.initial_state(batch, dtype),
        controller.init(params),
        (zero,) * n_c,
        wk0,
        accumulator.identity(zero),
        jnp.full((batch,), n_steps, jnp.int32),
    )
    if checkpoint == "adjoint":
        # The whole time loop as one custom VJP (attempt 74), whose backward re-runs each
        # step: a recompute variant for small batches (lean) and wide ones (per-road
        # copies). The Wk filters are linear and feed only the accumulators, so the
        # backward needs their outputs, not their state: the forward stores the outputs (one
        # array per filter per step, not 2 n_sections) and the re-run takes them in place of
        # the ones it would compute from a zero state (attempt 75).
        recompute = small or per_road
        step_fwd = partial(step, emit_wk_out=True)

        def step_bwd(carry_k, xs_k, wk_out_k):
            return step(carry_k, xs_k, recompute=recompute, saved_wk_out=wk_out_k)

        xs0 = jax.tree_util.tree_map(lambda x: x[0], segments(roads, 0, 1))
        fn, consts = jax.closure_convert(step_fwd, carry, xs0)
        wk_out0 = jax.tree_util.tree_map(
            lambda v: jnp.zeros(v.shape, v.dtype), jax.eval_shape(fn, carry, xs0, *consts)[2]
        )
        fn_bwd, consts_bwd = jax.closure_convert(step_bwd, carry, xs0, wk_out0)
        plan = LoopPlan(
            k_len,
            n_chunks,
            rest,
            unroll,
            batch,
            dtype,
            accumulator.identity,
            accumulator.combine,
            unsaved=(WK,),
        )
        carry, (ys, ys_rest) = time_loop(
            fn, fn_bwd, plan, tuple(consts), tuple(consts_bwd), carry, roads
        )
    else:
        carry, ys = jax.lax.scan(chunk_body, carry, jnp.arange(n_chunks, dtype=jnp.int32))
        ys_rest = None
        if rest:
            tail = jax.checkpoint(run_steps, static_argnums=(2,)) if remat_chunks else run_steps
            carry, ys_rest = tail(carry, n_chunks * k_len, rest)
    ys = jax.tree_util.tree_map(lambda y: y.reshape((n_chunks * k_len,) + y.shape[2:]), ys)
    if rest:
        ys = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), ys, ys_rest)
    final_state, _, _, _, acc, first_bad = carry

    magnitude = jnp.abs(final_state[0])
    for s in final_state[1:]:
        magnitude = jnp.maximum(magnitude, jnp.abs(s))
    diverged = (first_bad < n_steps) | ~(magnitude < DIVERGENCE_THRESHOLD)

    metric_values = None
    if metrics:
        metric_values = _finish_metrics(
            acc, model.corner_names, n_steps, k_metrics, dt, ctx, has_roll, step_like
        )
    cost_values = None
    if cost is not None:
        cost_values = _finish_cost(acc, n_c, n_steps, k_cost, cost, accumulator.share)
    out = None
    if outputs:
        out = {}
        for name in outputs:
            y = ys[name]
            if isinstance(y, tuple):
                out[name] = jnp.stack([jnp.moveaxis(v, 0, 1) for v in y], axis=-1)
            else:
                out[name] = jnp.moveaxis(y, 0, 1)
    return FastResult(
        metric_values,
        cost_values,
        jnp.stack(final_state, axis=-1),
        diverged,
        first_bad,
        out,
    )


def _metric_names(model, dtype, step_like):
    zero = jnp.zeros((1,), dtype)
    n_c = model.n_corners
    probe = model.signals(
        model.default_params(), model.initial_state(1, dtype), (zero,) * n_c, (zero,) * n_c
    )
    return _names(model.corner_names, "roll" in probe, step_like)


#: Roads per block on CPU (``block_size="auto"``): each block's working set (a few hundred
#: ``(block,)`` arrays) stays in the core's caches; measured in docs/PERFORMANCE.md.
CPU_BLOCK = 1024

#: ``block_size="auto"`` pads a wide ``checkpoint="adjoint"`` block on CPU whose
#: ``(block,)`` arrays, as XLA lays them out (64-byte aligned), each span a multiple of
#: this many bytes: XLA then places them a multiple of it apart, so the same element of
#: every array falls into the same set of a first-level cache indexed by the address
#: modulo 4 KiB, and the backward's largest kernels, which read 35-44 arrays at once,
#: presumably evict their own inputs (not measured with cache counters). 1 024 float32
#: roads padded to 1 040: the tuning gradient 10-12 % faster with the RK4 stages stored,
#: 17-19 % recomputed, its forward no slower; 512 roads (2 KiB arrays) padded to 528: 2 %
#: less per road and step for 3 % more roads (run 21), so not padded; the closed loop's forward
#: (``checkpoint="step"``) is not faster padded (docs/PERFORMANCE.md, attempt 93).
ALIASED_BYTES = 4096
#: XLA:CPU's buffer alignment, bytes: the padding adds one such line per array.
CACHE_LINE = 64


def cache_width(width: int, itemsize: int) -> int:
    """The width to run ``width`` roads at: ``width``, unless its ``(width,)`` arrays of
    ``itemsize``-byte elements, aligned to :data:`CACHE_LINE` bytes, each span a multiple of
    :data:`ALIASED_BYTES`; then rounded up to whole cache lines plus one (1 024 float32
    roads run as 1 040; whole lines leave the kernels' vector loops no remainder)."""
    stride = -(-width * itemsize // CACHE_LINE) * CACHE_LINE
    if width < 1 or stride % ALIASED_BYTES:
        return width
    return (stride + CACHE_LINE) // itemsize


def _resolve_block(block_size, batch: int, itemsize: int, checkpoint) -> tuple[int, int] | None:
    """``(n_blocks, width)``: the batch run as ``n_blocks`` blocks of ``width`` roads, padded
    to ``n_blocks * width`` (the last road repeated, the extra results dropped); ``None``:
    the batch as it is. ``"auto"`` on CPU: as few blocks of at most :data:`CPU_BLOCK` roads
    as cover the batch, of equal width, that width padded by :func:`cache_width` for a
    wide ``checkpoint="adjoint"`` batch; elsewhere the whole batch. An int: blocks of
    exactly that many roads (a batch of at most that many runs as it is). An empty or
    misshapen batch (``batch`` 0) runs as it is, for :func:`_simulate_block` to refuse."""
    auto = isinstance(block_size, str) and block_size == "auto"
    valid = block_size is None or (
        isinstance(block_size, (int, np.integer))
        and not isinstance(block_size, bool)
        and block_size >= 1
    )
    if not (auto or valid):
        raise ValueError(
            f"block_size={block_size!r} is not allowed: give 'auto', None or a whole number "
            "of roads >= 1"
        )
    if auto:
        block_size = CPU_BLOCK if jax.default_backend() == "cpu" else None
    if block_size is None or batch < 1:
        return None
    block_size = int(block_size)
    n_blocks = -(-batch // block_size)
    if not auto:
        return None if n_blocks == 1 else (n_blocks, block_size)
    width = -(-batch // n_blocks)
    if batch > STACK_BELOW and checkpoint == "adjoint":
        width = cache_width(width, itemsize)
    if n_blocks == 1 and width == batch:
        return None
    return n_blocks, width


def simulate(
    model: FastModel,
    vehicle: Any,
    controller: FastController,
    controller_params: Any,
    roads: jnp.ndarray,
    dt: float,
    *,
    metrics: bool = True,
    travel_limit: float | Any = 0.1,
    step_like: bool = False,
    skip: float = 0.0,
    cost: CostSpec | None = None,
    outputs: tuple[str, ...] = (),
    batch_params: bool = False,
    chunk: int = 100,
    checkpoint: str | None = "step",
    unroll: int = 1,
    fence: bool = True,
    grad_fence: bool = False,
    stack_corners: bool | str = "auto",
    block_size: int | None | str = "auto",
) -> FastResult:
    """Simulate a batch of roads in closed loop and score it without storing trajectories.

    Pure: ``jit``, ``grad`` and shard it as you need (the options are static).

    Args:
        model: a :class:`~suspjax.fast.models.FastModel`.
        vehicle: its parameter pytree; each leaf a scalar or ``(B,)`` (one vehicle per road).
        controller: a :class:`~suspjax.fast.controllers.FastController`.
        controller_params: its parameter pytree (the per-road controller's type).
        roads: ``(B, 2 n_steps + 1, n_corners)``, m, sampled every ``dt / 2`` (as
            :func:`suspjax.rollout.simulate_batch`).
        dt: step, s.
        metrics: accumulate every metric of :func:`suspjax.metrics.compute_metrics`.
        travel_limit, step_like, skip: as :func:`suspjax.metrics.compute_metrics`.
        cost: accumulate the tuning cost's terms (:func:`suspjax.cost.cost_terms`, its own
            ``skip`` window).
        outputs: names of per-step signals to return in full (``"body_acc"``, ``"force"``
            ... any key of the per-road model's outputs); none by default (no trajectory).
        batch_params: ``controller_params`` carries a leading road axis (one set per road).
        chunk: steps per chunk (module docstring; the nearest divisor of ``n_steps`` is
            used, :func:`pick_chunk`).
        checkpoint: what reverse mode stores: ``"step"`` (default) only each step's carry
            (the step is recomputed in the backward pass), ``"chunk"`` only each chunk's
            first carry (the chunk is recomputed, storing its steps), ``"both"`` (chunk
            boundaries, then per step: the least memory, one more forward), ``None``
            every intermediate of every step, ``"adjoint"`` as ``"step"`` but the whole
            time loop is one custom VJP (:mod:`suspjax.fast.adjoint`): its forward pass
            runs the plain primal step, not its JVP-traced form (whose custom-VJP rules
            compute their residuals: 1.7× the forward's operations), storing each step's
            carry — less the Wk filters' state, of which it stores the outputs only — and
            its backward is one reverse loop applying ``jax.vjp`` of the recomputed step
            (docs/PERFORMANCE.md, attempts 35, 74, 75: the step is traced twice, not four
            times). Above ``STACK_BELOW`` roads, ``"adjoint"``, ``"both"`` and
            ``"chunk"`` carry the Wk filters' state as separate rows, and ``"adjoint"``'s
            recompute reads per-road copies of the controller's parameters, so their
            cotangents are reduced once, not per step (attempts 60-61; the fuzzy rule
            table stays shared, its cotangent one matrix product per step: attempt 77;
            the FLC reads its centres, widths and scalings shared and sends their
            cotangents to per-road sinks: attempt 82).
        unroll: inner-scan unroll factor.
        fence: compute each shared intermediate of the step once (see below).
        stack_corners: filter the corners' accelerations (ISO 2631 Wk) as one
            ``(n_corners B,)`` array: half the operations per step, which pays where the step
            is bound by the number of kernels (small batches and their gradient); ``"auto"``:
            for at most :data:`suspjax.fast.controllers.STACK_BELOW` roads. (The fuzzy
            controller has its own ``stack_corners``.)
        grad_fence: with ``fence``, also fence the cotangents of each RK4 stage's input,
            the step's state and command in reverse mode (``grad`` only; the forward is
            unchanged): 10 % fewer flops in the gradient, no change in its time at 16 roads
            (docs/PERFORMANCE.md), hence off by default.
        block_size: roads simulated together; a larger batch runs block after block
            (``lax.map``), which keeps a block's working set in cache. ``"auto"``: on CPU
            as few equal blocks of at most :data:`CPU_BLOCK` roads as cover the batch, and
            with ``checkpoint="adjoint"`` above ``STACK_BELOW`` roads each block padded
            where its arrays would alias in the first-level cache (:func:`cache_width`:
            1 024 float32 roads run as 1 040, the gradient 10-19 % faster); the whole
            batch elsewhere. An int: blocks of exactly that many roads. ``None``: the
            whole batch. Padding repeats the last road; its results are dropped.

    Forward mode (``jax.jvp``, ``jax.jacfwd``) works where no custom-VJP rule is on the
    path, and JAX refuses it otherwise ("can't apply forward-mode autodiff (jvp) to a
    custom_vjp function"): ``checkpoint="adjoint"`` (make_loss's default), ``grad_fence``,
    a plant's hand-written adjoint (``front_axle(adjoint=True)``) and the fuzzy controller's
    hand-written backward (``fuzzy_controller(custom_gradient=True)``, the default) each
    hold one. The other checkpoint modes, and ``custom_gradient=False``, take forward mode.

    Why ``fence``: XLA fuses elementwise chains into loops and *recomputes* a shared
    cheap intermediate in every loop that consumes it; across the four RK4 stages, the
    signals and the accumulators that multiplied the step's arithmetic 3-5 times
    (docs/PERFORMANCE.md). With ``fence`` the stage derivatives, the per-stage trig and
    corner forces and the step's signals are divided by a runtime 1, which is exact and
    which XLA does not duplicate, so each is computed once.

    Returns:
        A :class:`FastResult`.
    """
    options = _Options(
        metrics,
        travel_limit,
        step_like,
        skip,
        cost,
        tuple(outputs),
        batch_params,
        chunk,
        checkpoint,
        unroll,
        fence,
        grad_fence,
        stack_corners,
    )
    check_stack(stack_corners)
    _check_count("chunk", chunk)
    _check_count("unroll", unroll)
    if checkpoint not in CHECKPOINT_MODES:
        raise ValueError(f"checkpoint={checkpoint!r} is not one of {CHECKPOINT_MODES}")
    roads = jnp.asarray(roads)
    batch = roads.shape[0] if roads.ndim == 3 else 0
    plan = _resolve_block(block_size, batch, roads.dtype.itemsize, checkpoint)
    if plan is None:
        return _simulate_block(model, vehicle, controller, controller_params, roads, dt, options)
    n_blocks, block = plan
    size = n_blocks * block

    def split(x):
        x = jnp.asarray(x)
        if size > batch:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], size - batch, axis=0)])
        return x.reshape((n_blocks, block) + x.shape[1:])

    leaves, treedef = jax.tree_util.tree_flatten(vehicle)
    per_road = [i for i, x in enumerate(leaves) if np.ndim(x) >= 1 and np.shape(x)[0] == batch]
    mapped = (
        split(roads),
        [split(leaves[i]) for i in per_road],
        jax.tree_util.tree_map(split, controller_params) if batch_params else None,
    )

    def one_block(args):
        block_roads, block_leaves, block_params = args
        new_leaves = list(leaves)
        for i, x in zip(per_road, block_leaves, strict=True):
            new_leaves[i] = x
        block_vehicle = jax.tree_util.tree_unflatten(treedef, new_leaves)
        params = block_params if batch_params else controller_params
        return _simulate_block(model, block_vehicle, controller, params, block_roads, dt, options)

    if n_blocks > 1:
        result = jax.lax.map(one_block, mapped)
    else:  # one padded block: no loop around it
        result = one_block(jax.tree_util.tree_map(lambda x: x[0], mapped))
        result = jax.tree_util.tree_map(lambda y: y[None], result)
    result = jax.tree_util.tree_map(lambda y: y.reshape((size,) + y.shape[2:])[:batch], result)

    # Pytree dicts come back key-sorted: restore the documented order.
    def reorder(values, names):
        return None if values is None else {k: values[k] for k in names}

    return result._replace(
        metrics=reorder(result.metrics, _metric_names(model, roads.dtype, step_like)),
        cost=reorder(result.cost, (*TERMS, "total")),
        outputs=reorder(result.outputs, tuple(outputs)),
    )
