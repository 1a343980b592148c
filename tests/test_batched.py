"""The batched core (suspjax.fast) against the per-road code on the same roads, in float64.

Reference: ``suspjax.rollout.simulate_batch`` + ``suspjax.metrics.metrics_batch`` (metrics),
``suspjax.cost.cost_terms`` (cost), ``suspjax.tuning.make_loss`` (gradient) and
``suspjax.roads.iso8608_batch`` (roads). Runs are short and compiled once per shape.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from suspjax import fast, metrics_batch, roads, simulate_batch
from suspjax.controllers import faults, fuzzy, lqr
from suspjax.controllers.passive import passive
from suspjax.controllers.skyhook import SkyhookParams, skyhook
from suspjax.cost import CostReferences, CostSpec, CostWeights, cost_terms
from suspjax.fast import roads as fast_roads
from suspjax.fast.controllers import STACK_BELOW, centre_average, pack_fuzzy, split_fuzzy_roads
from suspjax.fast.trig import sincos, with_derivative
from suspjax.fast.tuning import make_loss as fast_loss
from suspjax.models import front_axle, quarter_car
from suspjax.parameterise import FAMILY_GROUPS, fuzzy_tunable, passive_tunable, skyhook_tunable
from suspjax.tuning import make_loss

DT = 1e-3
SKIP = 0.1
SPEC = CostSpec(
    CostWeights(),
    CostReferences(0.8, 0.05, 0.01),
    travel_limit=0.02,
    force_limit=500.0,
    skip=0.2,
)


def _roads(n_wheels: int, duration: float = 0.5):
    """Three random class-E roads and a one-sided (or plain) step, float64."""
    t = roads.time_grid(duration, DT)
    kw = {"tracks": "correlated", "correlation": 0.5} if n_wheels == 2 else {}
    iso = roads.iso8608_batch(
        jax.random.PRNGKey(1),
        t,
        3,
        road_class="E",
        speed=20.0,
        n_wheels=n_wheels,
        n_components=64,
        **kw,
    )
    side = "left" if n_wheels == 2 else "both"
    step = roads.step(t, height=0.05, start=0.2, rise_time=0.02, n_wheels=n_wheels, side=side)
    return jnp.concatenate([iso, step[None]], axis=0)


def _check_metrics(ref: dict, got: dict, rtol=1e-9):
    assert list(got) == list(ref)
    for name in ref:
        a, b = np.asarray(ref[name]), np.asarray(got[name])
        assert np.all(np.abs(a - b) <= rtol * np.abs(a) + 1e-13), (name, a, b)


def _pair(model, fast_model, controller, fast_controller, road_batch, outputs=(), cost=None):
    """Jitted per-road reference and batched runs, as functions of (params, roads)."""
    vehicle = model.default_params()

    @jax.jit
    def reference(params, r):
        res = simulate_batch(model, vehicle, controller, params, r, DT)
        m = metrics_batch(res, model=model, vehicle=vehicle, dt=DT, step_like=True, skip=SKIP)
        static = model.static_tire_load(vehicle)
        c = (
            None
            if cost is None
            else jax.vmap(lambda o: cost_terms(o, static, DT, cost))(res.outputs)
        )
        return res, m, c

    @jax.jit
    def batched(params, r):
        return fast.simulate(
            fast_model,
            vehicle,
            fast_controller,
            params,
            r,
            DT,
            step_like=True,
            skip=SKIP,
            outputs=outputs,
            cost=cost,
        )

    return reference, batched


def _compare(ref, got, outputs=()):
    res, ref_metrics, ref_cost = ref
    _check_metrics(ref_metrics, got.metrics)
    np.testing.assert_allclose(got.final_state, res.final_state, rtol=1e-10, atol=1e-14)
    for name in outputs:
        np.testing.assert_allclose(got.outputs[name], res.outputs[name], rtol=1e-9, atol=1e-10)
    np.testing.assert_array_equal(got.diverged, res.diverged)
    np.testing.assert_array_equal(got.divergence_step, res.divergence_step)
    if ref_cost is not None:
        for name in ref_cost:
            np.testing.assert_allclose(got.cost[name], ref_cost[name], rtol=1e-9, err_msg=name)


def test_front_axle_thesis_flc_metrics_cost_and_trajectories():
    """The thesis FLC on random and step roads: every metric (step metrics included), the
    cost terms (their own skip window), trajectories on request, divergence flags."""
    road_batch = _roads(2)
    outputs = ("body_acc", "force", "roll")
    reference, batched = _pair(
        front_axle(),
        fast.front_axle(),
        fuzzy.fuzzy_controller(),
        fast.fuzzy_controller(stack_corners=False),  # one inference per corner
        road_batch,
        outputs,
        SPEC,
    )
    params = fuzzy.thesis_params()
    got = batched(params, road_batch)
    _compare(reference(params, road_batch), got, outputs)
    assert float(jnp.max(got.cost["force_penalty"])) > 0.0  # the force limit is felt


def test_front_axle_options_under_lqr():
    """Small-angle model, tire lift-off and a smooth force limit, LQR feedback (the lag is
    tested on the quarter car)."""
    options = dict(tire_liftoff=True, force_limit="smooth")
    model = front_axle(linear=True, **options)
    # a fixed gain with every entry distinct (tests the state order), of LQR's magnitude
    scale = np.asarray([3000.0, 1500.0, 5000.0, 200.0] * 2)[None, :]
    gain = jnp.asarray(np.linspace(-1.0, 1.0, 16).reshape(2, 8) * scale)
    road_batch = _roads(2)[2:]
    reference, batched = _pair(
        model,
        fast.front_axle(linear=True, **options),
        lqr.state_feedback(),
        fast.state_feedback(),
        road_batch,
    )
    params = lqr.LQRParams(gain)
    _compare(reference(params, road_batch), batched(params, road_batch))


def test_front_axle_increment_trig_single_controller_fault():
    """The other trig mode, and the thesis's single-controller fault case (on skyhook)."""
    road_batch = _roads(2)[2:]
    reference, batched = _pair(
        front_axle(),
        fast.front_axle(trig="increment"),
        faults.single_controller(skyhook(), 0),
        fast.single_controller(fast.skyhook(), 0),
        road_batch,
    )
    params = SkyhookParams(jnp.asarray([2500.0, 1000.0]))
    _compare(reference(params, road_batch), batched(params, road_batch))


def test_quarter_car_skyhook_and_divergence():
    """Quarter car with lift-off and an actuator lag; a destabilising (negative) skyhook
    diverges and is flagged at the same sample."""
    options = dict(tire_liftoff=True, actuator_lag=True)
    road_batch = _roads(1)
    reference, batched = _pair(
        quarter_car(**options),
        fast.quarter_car(**options),
        skyhook(),
        fast.skyhook(),
        road_batch,
    )
    for gain in (1500.0, -3.0e4):
        params = SkyhookParams(jnp.asarray(gain))
        ref, got = reference(params, road_batch), batched(params, road_batch)
        if gain > 0:
            _compare(ref, got)
        else:
            assert bool(jnp.all(got.diverged))
            np.testing.assert_array_equal(got.divergence_step, ref[0].divergence_step)


def _away_from_seed(tunable, seed: int):
    """``tunable.raw`` moved by 0.3 × a standard normal per entry, and the keys drawn."""
    leaves, treedef = jax.tree_util.tree_flatten(tunable.raw)
    keys = jax.random.split(jax.random.PRNGKey(seed), len(leaves))
    point = jax.tree_util.tree_unflatten(
        treedef,
        [x + 0.3 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys, strict=True)],
    )
    return point, keys


def test_tuning_gradient_matches_per_road():
    """The gradient of the batched tuning loss (hand-written fuzzy backward, corners stacked;
    packed or split parameters, autodiff or hand-derived plant adjoint, ``checkpoint``
    "adjoint" or "step") equals the per-road tuner's, for every FLC group, at a point away
    from the seed, and a float64 central difference along a random direction."""
    model, vehicle = front_axle(), front_axle().default_params()
    road_batch = _roads(2, duration=0.3)[1:3]
    groups = ("centres", "widths", "rule_outputs", "output_gain", "input_scaling")
    tunable = fuzzy_tunable(fuzzy.thesis_params(), groups)
    leaves, treedef = jax.tree_util.tree_flatten(tunable.raw)
    point, keys = _away_from_seed(tunable, 5)
    spec = SPEC._replace(skip=SKIP)
    ref_loss = make_loss(model, fuzzy.fuzzy_controller(), tunable, vehicle, DT, spec)
    new_loss = fast_loss(fast.front_axle(), fast.fuzzy_controller(), tunable, vehicle, DT, spec)
    (v_ref, _), g_ref = jax.jit(jax.value_and_grad(ref_loss, has_aux=True))(point, road_batch)
    new_value_and_grad = jax.jit(jax.value_and_grad(new_loss, has_aux=True))
    (v_new, _), g_new = new_value_and_grad(point, road_batch)
    # the default packs the fuzzy parameters (2-D backward, attempt 37) and runs the
    # primal-form forward (checkpoint="adjoint", attempt 35); this one: the scalar split with
    # the hand-derived plant adjoint (attempt 34), jax.checkpoint per step
    adjoint_loss = fast_loss(
        fast.front_axle(adjoint=True),
        fast.fuzzy_controller(pack_params=False),
        tunable,
        vehicle,
        DT,
        spec,
        checkpoint="step",
    )
    (v_adj, _), g_adj = jax.jit(jax.value_and_grad(adjoint_loss, has_aux=True))(point, road_batch)
    # the default stores the RK4 stages' values at this small batch (store_stages="auto",
    # attempt 101); this one recomputes them in the backward
    recompute_loss = fast_loss(
        fast.front_axle(store_stages=False), fast.fuzzy_controller(), tunable, vehicle, DT, spec
    )
    (v_rec, _), g_rec = jax.jit(jax.value_and_grad(recompute_loss, has_aux=True))(point, road_batch)
    np.testing.assert_allclose(v_new, v_ref, rtol=1e-10)
    np.testing.assert_allclose(v_adj, v_ref, rtol=1e-10)
    np.testing.assert_allclose(v_rec, v_ref, rtol=1e-10)
    for a, c, r, b in zip(
        jax.tree_util.tree_leaves(g_new),
        jax.tree_util.tree_leaves(g_adj),
        jax.tree_util.tree_leaves(g_rec),
        jax.tree_util.tree_leaves(g_ref),
        strict=True,
    ):
        for x in (a, c, r):
            np.testing.assert_allclose(x, b, rtol=1e-7, atol=1e-9 * float(np.max(np.abs(b))))
    direction = jax.tree_util.tree_unflatten(
        treedef, [jax.random.normal(k, x.shape) for x, k in zip(leaves, keys[::-1], strict=True)]
    )

    def value(p):  # the compiled gradient's value: no other program to compile
        return new_value_and_grad(p, road_batch)[0][0]

    h = 1e-6

    def moved(sign):
        return jax.tree_util.tree_map(lambda x, d: x + sign * h * d, point, direction)

    central = (float(value(moved(1.0))) - float(value(moved(-1.0)))) / (2 * h)
    along = sum(
        float(jnp.vdot(g, d))
        for g, d in zip(
            jax.tree_util.tree_leaves(g_new), jax.tree_util.tree_leaves(direction), strict=True
        )
    )
    np.testing.assert_allclose(along, central, rtol=1e-5)


def test_wide_batch_gradient_matches_per_road(monkeypatch):
    """Above STACK_BELOW roads make_loss's reverse mode changes layout (docs/PERFORMANCE.md,
    attempts 60-61): the Wk filters' state as separate rows and the recompute reading
    per-road copies of the FLC's parameters. Its gradient equals the per-road tuner's, with
    the RK4 stages stored (attempt 86) and in a padded block (attempt 93)."""
    model, vehicle = front_axle(), front_axle().default_params()
    n = STACK_BELOW + 4
    t = roads.time_grid(0.15, DT)
    road_batch = roads.iso8608_batch(
        jax.random.PRNGKey(3),
        t,
        n,
        road_class="E",
        speed=20.0,
        n_wheels=2,
        n_components=16,
        tracks="correlated",
        correlation=0.5,
    )
    tunable = fuzzy_tunable(fuzzy.thesis_params(), FAMILY_GROUPS["fuzzy"])
    point, _ = _away_from_seed(tunable, 6)
    spec = SPEC._replace(skip=SKIP)
    ref_loss = make_loss(model, fuzzy.fuzzy_controller(), tunable, vehicle, DT, spec)
    ref_value, want = jax.jit(jax.value_and_grad(lambda p: ref_loss(p, road_batch)[0]))(point)
    for model_fast, padded in (
        (fast.front_axle(), False),
        # store_stages: the RK4 stages' values stored, not recomputed (attempt 86)
        (fast.front_axle(store_stages=True), False),
        # block_size="auto" pads 1 024 float32 roads to 1 040 (attempt 93); forced here on
        # these 68 (to 73, the last road repeated): the padding's results are dropped
        (fast.front_axle(), True),
    ):
        if padded:
            if jax.default_backend() != "cpu":  # "auto" pads on CPU only
                continue
            monkeypatch.setattr(fast.core, "cache_width", lambda width, itemsize: width + 5)
        loss = fast_loss(model_fast, fast.fuzzy_controller(), tunable, vehicle, DT, spec)
        traced = jax.jit(jax.value_and_grad(lambda p, loss=loss: loss(p, road_batch)[0])).trace(
            point
        )
        # the traced gradient runs n + 5 roads exactly where padded
        widths = str(traced.jaxpr)
        assert (f"[{n + 5}," in widths or f"[{n + 5}]" in widths) == padded
        value, got = traced.lower().compile()(point)
        np.testing.assert_allclose(value, ref_value, rtol=1e-9)
        for a, b in zip(
            jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want), strict=True
        ):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9 * float(np.max(np.abs(b))))


def test_stored_stages_with_a_tuned_vehicle():
    """``front_axle(store_stages=True)`` on a wide batch: the forward stores 16 stage values
    per road and step (sin φ, cos φ, v_φ and the roll moment of each RK4 stage) on top of
    the carry, and the gradient with respect to the vehicle's own rates, which the re-run
    still needs the stages' primal values for, equals the per-road tuner's. The default
    (``"auto"``) stores them at small batches only, and only where the options allow."""
    vehicle = front_axle().default_params()
    batch = 2 * STACK_BELOW
    tunable = passive_tunable(("spring_stiffness", "damping"))
    point = {"spring_stiffness": jnp.asarray(0.2), "damping": jnp.asarray(-0.3)}

    def temp_bytes(model_fast, n_steps):
        r = jax.ShapeDtypeStruct((batch, 2 * n_steps + 1, 2), jnp.float32)
        p32 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), point)
        loss = fast_loss(model_fast, fast.passive(), tunable, vehicle, DT, SPEC)
        grad = jax.jit(jax.grad(lambda p, r: loss(p, r)[0]))
        return grad.lower(p32, r).compile().memory_analysis().temp_size_in_bytes

    # Both programs' fixed temporaries are the same to within a few hundred bytes (measured:
    # 608 B of 10-27 MB), so one length separates the stored stages' 16 floats per road and
    # step from them: 16.4 MB at 2 000 steps, against a 2 % window of 330 kB.
    n_steps = 2000
    extra = temp_bytes(fast.front_axle(store_stages=True), n_steps) - temp_bytes(
        fast.front_axle(), n_steps
    )
    assert 0.98 * 16 * batch * 4 * n_steps <= extra <= 1.02 * 16 * batch * 4 * n_steps

    def stage_buffer(model_fast, width, n_steps=300):
        # the adjoint's (n_steps, 4, width) buffer per RK4 stage, in the traced gradient
        r = jax.ShapeDtypeStruct((width, 2 * n_steps + 1, 2), jnp.float32)
        loss = fast_loss(model_fast, fast.passive(), tunable, vehicle, DT, SPEC)
        traced = str(jax.make_jaxpr(jax.grad(lambda p, r: loss(p, r)[0]))(point, r))
        return traced.count(f"f32[{n_steps},4,{width}]")

    # "auto" (the default) stores them at a small batch too (attempt 101); at the wide one
    # it stores nothing: `extra` above is all of True's 16 floats
    assert stage_buffer(fast.front_axle(), 16) > 0
    assert stage_buffer(fast.front_axle(store_stages=False), 16) == 0
    # "auto" under options store_stages=True refuses: nothing stored, nothing refused
    assert fast.front_axle(linear=True).stage_values is None
    assert fast.front_axle(adjoint=True).stage_values is None
    assert fast.front_axle(trig="increment").stage_values is None

    road_batch = _roads(2, duration=0.3)
    road_batch = jnp.concatenate([road_batch] * (STACK_BELOW // 4 + 1))[: STACK_BELOW + 2]
    ref = make_loss(front_axle(), passive(), tunable, vehicle, DT, SPEC)
    want = jax.jit(jax.grad(lambda p: ref(p, road_batch)[0]))(point)
    loss = fast_loss(fast.front_axle(store_stages=True), fast.passive(), tunable, vehicle, DT, SPEC)
    got = jax.jit(jax.grad(lambda p: loss(p, road_batch)[0]))(point)
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9 * float(np.max(np.abs(b))))


def test_hand_written_fuzzy_backward_equals_autodiff():
    """The custom backward of the centre-average against autodiff of the per-road inference,
    at perturbed parameters and inputs inside and outside the universes."""
    params = fuzzy.thesis_params()
    params = jax.tree_util.tree_map(
        lambda x: x * (1 + 0.05 * jnp.sin(jnp.arange(x.size).reshape(x.shape) + 1.0)), params
    )
    x = (jnp.linspace(-3.0, 3.0, 9), jnp.linspace(4.0, -4.0, 9))

    def reference(p, x):
        return jnp.sum(jnp.sin(fuzzy.fuzzy_inference(p, jnp.stack(x, axis=-1))))

    want = jax.jit(jax.value_and_grad(reference, argnums=(0, 1)))(params, x)

    def check(prepare):
        """Value and gradient of ``centre_average(prepare(p), x)`` against autodiff."""

        def loss(p, x):
            return jnp.sum(jnp.sin(centre_average(prepare(p), x)))

        got = jax.jit(jax.value_and_grad(loss, argnums=(0, 1)))(params, x)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-12)
        for a, b in zip(
            jax.tree_util.tree_leaves(got[1]), jax.tree_util.tree_leaves(want[1]), strict=True
        ):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)

    check(lambda p: p)  # the plain params: split into scalars inside centre_average
    # the packed parameters' 2-D backward (attempt 37), cotangents mapped back through packing
    check(pack_fuzzy)
    # the wide recompute's layout (attempts 77, 82): the rule table, centres, widths and
    # scalings read shared (the table's cotangent one matrix product over the roads), the
    # others' cotangents sent per road to per-road sinks and mapped back through the copies
    wide = split_fuzzy_roads(params, 9)
    assert np.ndim(wide.rules) == 2 and np.ndim(wide.centres[0][0]) == 0
    assert np.shape(wide.sinks[0][0][0]) == (9,)
    check(lambda p: split_fuzzy_roads(p, 9))


def test_vehicle_gradient_with_chunk_checkpoints():
    """Passive spring/damper rates are differentiable too, with the leanest reverse mode
    (chunk boundaries, then per step; a chunk length that leaves a remainder) and the
    cotangent fences."""
    model, vehicle = quarter_car(), quarter_car().default_params()
    road_batch = _roads(1, duration=0.25)
    tunable = passive_tunable(("spring_stiffness", "damping"))
    point = {"spring_stiffness": jnp.asarray(0.2), "damping": jnp.asarray(-0.3)}
    spec = SPEC._replace(skip=SKIP)
    ref_loss = make_loss(model, passive(), tunable, vehicle, DT, spec)
    want = jax.jit(jax.grad(lambda p: ref_loss(p, road_batch)[0]))(point)

    loss = fast_loss(
        fast.quarter_car(),
        fast.passive(),
        tunable,
        vehicle,
        DT,
        spec,
        checkpoint="both",
        chunk=60,
        grad_fence=True,
    )
    got = jax.jit(jax.grad(lambda q: loss(q, road_batch)[0]))(point)
    for name in point:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-9, err_msg=name)


def _adjoint_equals_step(scalar, args):
    """``scalar(checkpoint, *args)``'s value and gradient (every argument) with
    ``checkpoint="adjoint"`` equal to JAX's own reverse mode (``"step"``), float64; returns
    the adjoint's gradient and how many of its leaves are nonzero."""
    (v_adj, g_adj), (v_step, g_step) = (
        jax.jit(jax.value_and_grad(partial(scalar, ck), argnums=tuple(range(len(args)))))(*args)
        for ck in ("adjoint", "step")
    )
    np.testing.assert_allclose(v_adj, v_step, rtol=1e-13)
    pairs = zip(
        jax.tree_util.tree_leaves_with_path(g_adj), jax.tree_util.tree_leaves(g_step), strict=True
    )
    nonzero = 0
    for (path, a), b in pairs:
        scale = float(np.max(np.abs(b)))
        nonzero += scale > 0
        np.testing.assert_allclose(
            a, b, rtol=1e-10, atol=1e-12 * scale, err_msg=jax.tree_util.keystr(path)
        )
    return g_adj, nonzero


def test_adjoint_time_loop_equals_reverse_mode_for_every_input():
    """``checkpoint="adjoint"`` is one custom VJP over the whole time loop with a hand-built
    reverse loop (suspjax.fast.adjoint, attempt 74). Its cotangents equal JAX's own reverse
    mode through the same loop (``checkpoint="step"``) for the roads, the controller's and
    the vehicle's parameters, through every metric (maxima and the step response's integer
    accumulators included), the cost, a returned trajectory and the final state, with a
    chunk length that leaves a remainder (293 steps: four chunks of 70 and 13 steps). The
    skyhook controller keeps the programs small; the FLC's path, and the wide layout's
    (per-road parameter copies in the recompute), are the tuning tests' above."""
    vehicle = front_axle().default_params()
    road_batch = _roads(2, duration=0.293)
    n_steps = (road_batch.shape[1] - 1) // 2
    assert n_steps % fast.pick_chunk(n_steps, 70) == 13

    def scalar(checkpoint, r, params, veh):
        res = fast.simulate(
            fast.front_axle(),
            veh,
            fast.skyhook(),
            params,
            r,
            DT,
            step_like=True,
            skip=SKIP,
            outputs=("body_acc",),
            cost=SPEC,
            checkpoint=checkpoint,
            chunk=70,
        )
        parts = jax.tree_util.tree_leaves((res.metrics, res.cost))
        return (
            sum(jnp.sum(p) for p in parts)
            + 10.0 * jnp.sum(res.outputs["body_acc"] ** 2)
            + jnp.sum(res.final_state)
        )

    _, nonzero = _adjoint_equals_step(
        scalar, (road_batch, SkyhookParams(jnp.asarray(2500.0)), vehicle)
    )
    assert nonzero >= 12  # the roads, the skyhook gain, the vehicle's masses and rates


def test_adjoint_through_blocks_and_per_road_parameters():
    """The adjoint's custom VJP under the blocked batch (``lax.map`` over padded blocks) and
    per-road parameter sets (``batch_params``): cotangents equal JAX's reverse mode
    (``checkpoint="step"``) for the roads, each road's gain and the vehicle. Quarter car,
    4 roads in blocks of 3 (the second padded), 151 steps in chunks of 7 (a remainder of 4)."""
    vehicle = quarter_car().default_params()
    road_batch = _roads(1, duration=0.151)
    n_steps = (road_batch.shape[1] - 1) // 2
    assert n_steps % fast.pick_chunk(n_steps, 7) == 4
    gains = SkyhookParams(jnp.asarray([500.0, 1000.0, 1500.0, 2000.0]))

    def scalar(checkpoint, r, params, veh):
        res = fast.simulate(
            fast.quarter_car(),
            veh,
            fast.skyhook(),
            params,
            r,
            DT,
            batch_params=True,
            block_size=3,
            chunk=7,
            skip=0.05,
            cost=SPEC._replace(skip=0.05),
            checkpoint=checkpoint,
        )
        return sum(jnp.sum(p) for p in jax.tree_util.tree_leaves((res.metrics, res.cost)))

    g_adj, _ = _adjoint_equals_step(scalar, (road_batch, gains, vehicle))
    # each road's own gain: the random roads move theirs, the step (at 0.2 s, after the
    # run's end) leaves its road flat and its gain's cotangent exactly zero
    per_road = np.abs(np.asarray(g_adj[1].sky_damping))
    assert np.all(per_road[:3] > 0) and per_road[3] == 0.0


def _assert_jvp_matches_central_difference(fn, h=1e-6):
    """``jax.jvp`` of ``fn`` at 1 along 1 is nonzero and equals a float64 central difference."""
    scale = jnp.asarray(1.0)
    _, tangent = jax.jit(lambda s: jax.jvp(fn, (s,), (jnp.ones_like(s),)))(scale)
    value = jax.jit(fn)
    central = (value(scale + h) - value(scale - h)) / (2 * h)
    assert np.all(np.abs(np.asarray(tangent)) > 0)
    np.testing.assert_allclose(tangent, central, rtol=1e-6)


def test_forward_mode_through_simulate():
    """simulate's default path holds no custom-VJP rule (checkpoint "step", a controller
    without one), so forward mode works: ``jax.jvp`` of the Wk-weighted acceleration along
    the roads' scale equals a float64 central difference (a custom-VJP read of the Wk
    state's rows once broke this: docs/PERFORMANCE.md, attempt 60)."""
    vehicle = front_axle().default_params()
    road_batch = _roads(2, duration=0.25)
    gain = SkyhookParams(jnp.asarray(1500.0))

    def wk_rms(scale):
        result = fast.simulate(
            fast.front_axle(), vehicle, fast.skyhook(), gain, road_batch * scale, DT, skip=SKIP
        )
        return result.metrics["rms_body_acc_wk_left"]

    _assert_jvp_matches_central_difference(wk_rms)


def test_forward_mode_through_the_fuzzy_controller_needs_autodiff_backward():
    """As simulate's docstring says: the FLC's hand-written backward (the default) is a
    custom-VJP rule, which JAX refuses to push a tangent through; with
    ``custom_gradient=False`` forward mode works and matches a float64 central difference."""
    vehicle = front_axle().default_params()
    road_batch = _roads(2, duration=0.25)[:2]
    params = fuzzy.thesis_params()

    def wk_rms(scale, controller):
        result = fast.simulate(
            fast.front_axle(), vehicle, controller, params, road_batch * scale, DT, skip=SKIP
        )
        return result.metrics["rms_body_acc_wk_left"]

    scale = jnp.asarray(1.0)
    with pytest.raises(TypeError, match="forward-mode autodiff"):
        jax.jvp(lambda s: wk_rms(s, fast.fuzzy_controller()), (scale,), (jnp.ones_like(scale),))
    plain = fast.fuzzy_controller(custom_gradient=False)
    _assert_jvp_matches_central_difference(lambda s: wk_rms(s, plain))


def test_skyhook_and_passive_rates_gradient_on_the_front_axle():
    """The tuning gradient of skyhook's gain and the passive rates (the groups
    ``python -m suspjax.tune`` tunes on the batched core) equals the per-road tuner's."""
    model, vehicle = front_axle(), front_axle().default_params()
    road_batch = _roads(2, duration=0.25)[1:3]
    tunable = skyhook_tunable(SkyhookParams(jnp.asarray(2500.0)), FAMILY_GROUPS["skyhook"])
    point = {"sky_damping": jnp.asarray(0.3), "spring_stiffness": 0.1, "damping": -0.2}
    point = {k: jnp.asarray(v) for k, v in point.items()}
    spec = SPEC._replace(skip=SKIP)
    ref_loss = make_loss(model, skyhook(), tunable, vehicle, DT, spec)
    new_loss = fast_loss(fast.front_axle(), fast.skyhook(), tunable, vehicle, DT, spec)
    want = jax.jit(jax.grad(lambda p: ref_loss(p, road_batch)[0]))(point)
    got = jax.jit(jax.grad(lambda p: new_loss(p, road_batch)[0]))(point)
    for name in point:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-8, err_msg=name)


def test_lqr_weights_gradient_on_the_front_axle():
    """The tuning gradient of the LQR's physical weights — through the Riccati solution
    (implicit differentiation, suspjax.controllers.riccati) and the gain's feedback of every
    state — on the batched core equals the per-road tuner's, and a float64 central
    difference."""
    from suspjax.parameterise import lqr_tunable

    model, vehicle = front_axle(), front_axle().default_params()
    road_batch = _roads(2, duration=0.25)[1:3]
    spec = {"weights": "physical", "body_acc": 1.0, "susp_travel": 0.03}
    spec |= {"tire_deflection": 0.006, "force": 1000.0}
    tunable = lqr_tunable(model, spec, FAMILY_GROUPS["lqr"])
    point = {"weights": jnp.asarray([0.3, -0.2, 0.1, -0.4])}
    cost = SPEC._replace(skip=SKIP)
    ref_loss = make_loss(model, lqr.state_feedback(), tunable, vehicle, DT, cost)
    new_loss = fast_loss(fast.front_axle(), fast.state_feedback(), tunable, vehicle, DT, cost)
    (v_ref, _), want = jax.jit(jax.value_and_grad(ref_loss, has_aux=True))(point, road_batch)
    # one compiled program for the gradient and the central differences' values
    value_and_grad = jax.jit(jax.value_and_grad(lambda p: new_loss(p, road_batch)[0]))
    v_new, got = value_and_grad(point)

    def value(p):
        return value_and_grad(p)[0]

    np.testing.assert_allclose(v_new, v_ref, rtol=1e-10)
    np.testing.assert_allclose(got["weights"], want["weights"], rtol=1e-8)
    assert np.all(np.abs(np.asarray(got["weights"])) > 1e-6)  # every weight matters
    h = 1e-6
    for i in range(4):
        e = jnp.zeros(4).at[i].set(h)
        central = value({"weights": point["weights"] + e}) - value(
            {"weights": point["weights"] - e}
        )
        np.testing.assert_allclose(
            float(central) / (2 * h), got["weights"][i], rtol=1e-5, atol=1e-9 * abs(float(v_new))
        )


def test_blocks_batch_params_and_chunks_agree():
    """Blocking a batch (with padding), per-road parameter sets and a chunk length that does
    not divide the run change nothing; a per-road set equals the same run alone."""
    model, vehicle = fast.quarter_car(), quarter_car().default_params()
    road_batch = _roads(1, duration=0.3)
    gains = SkyhookParams(jnp.asarray([500.0, 1000.0, 1500.0, 2000.0]))

    @jax.jit
    def runs(r):
        def run(**kw):
            return fast.simulate(
                model, vehicle, fast.skyhook(), gains, r, DT, batch_params=True, **kw
            ).metrics

        alone = fast.simulate(model, vehicle, fast.skyhook(), SkyhookParams(1500.0), r[2:3], DT)
        return run(block_size=None), run(block_size=3), run(chunk=7), alone.metrics

    whole, blocked, chunked, alone = runs(road_batch)
    _check_metrics(whole, blocked, rtol=1e-12)
    _check_metrics(whole, chunked, rtol=1e-11)
    _check_metrics({k: v[2:3] for k, v in whole.items()}, alone, rtol=1e-12)


def test_block_plan_equal_blocks_and_padded_widths():
    """``block_size``: "auto" on CPU runs as few equal blocks of at most CPU_BLOCK roads as
    cover the batch, a wide ``checkpoint="adjoint"`` block padded where each of its arrays
    would span a multiple of 4 KiB (attempt 93); an int gives blocks of exactly that size;
    anything else is refused with the value named."""
    plan, width = fast.core._resolve_block, fast.core.cache_width
    assert [width(n, 4) for n in (1024, 1023, 1008, 1000, 768, 512, 2048)] == [
        1040,
        1040,
        1008,
        1000,
        768,
        512,
        2064,
    ]
    assert [width(n, 8) for n in (512, 511, 500, 256)] == [520, 520, 500, 256]
    assert plan(3, 10, 8, "step") == (4, 3) and plan(16, 10, 8, "adjoint") is None
    assert plan(None, 5000, 4, "adjoint") is None
    if jax.default_backend() == "cpu":
        assert fast.core.CPU_BLOCK == 1024
        assert plan("auto", 1024, 4, "step") is None
        assert plan("auto", 1024, 4, "adjoint") == (1, 1040)
        assert plan("auto", 1008, 4, "adjoint") is None
        assert plan("auto", 8192, 4, "step") == (8, 1024)
        assert plan("auto", 8192, 4, "adjoint") == (8, 1040)
        assert plan("auto", 1500, 4, "step") == (2, 750)
        # the small layout is never padded (64 elements of a hypothetical 64 bytes: 4 KiB)
        assert plan("auto", 64, 64, "adjoint") is None
        assert plan("auto", 128, 64, "adjoint") == (1, 129)
        assert plan("auto", 512, 8, "adjoint") == (1, 520)
    else:
        assert plan("auto", 8192, 4, "adjoint") is None
    vehicle = front_axle().default_params()
    for block_size in ("auto", 3, None):  # a misshapen batch still gets the shape error
        with pytest.raises(ValueError, match="roads must have shape"):
            fast.simulate(
                fast.front_axle(),
                vehicle,
                fast.passive(),
                (),
                jnp.zeros((11, 2)),
                DT,
                block_size=block_size,
            )
    zeros = jnp.zeros((2, 11, 2))
    for bad in (0, -4, 2.5, "big", True):
        with pytest.raises(ValueError, match=f"block_size={bad!r} is not allowed"):
            fast.simulate(fast.front_axle(), vehicle, fast.passive(), (), zeros, DT, block_size=bad)


def test_memory_does_not_grow_with_duration():
    """Without ``outputs`` the forward's temporaries do not depend on the run length (metrics
    accumulate in the scan) and stay below one signal's trajectory; float32 as in use."""
    vehicle = front_axle().default_params()

    def temp_bytes(duration):
        r = jax.ShapeDtypeStruct((128, 2 * int(round(duration / DT)) + 1, 2), jnp.float32)
        run = jax.jit(
            lambda r: fast.simulate(fast.front_axle(), vehicle, fast.passive(), (), r, DT)
        )
        return run.lower(r).compile().memory_analysis().temp_size_in_bytes

    short, long = temp_bytes(1.0), temp_bytes(4.0)
    assert long <= 1.05 * short
    assert long < 128 * 4000 * 2 * 4  # one per-corner float32 signal over 4 s


def test_adjoint_stores_the_state_and_the_wk_outputs_per_step():
    """What the gradient's memory grows by per step (``checkpoint="adjoint"``, a wide batch,
    float32): the plant state and one output per Wk filter — not each filter's 8 states
    (attempt 75: 5 arrays per step here, 12 before), whose cotangents the backward carries
    without their values."""
    vehicle = quarter_car().default_params()
    model, batch = fast.quarter_car(), 2 * STACK_BELOW
    n_state = len(model.state_names)

    def temp_bytes(n_steps):
        r = jax.ShapeDtypeStruct((batch, 2 * n_steps + 1, 1), jnp.float32)
        veh = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), vehicle)

        def total(v, r):
            res = fast.simulate(
                model, v, fast.passive(), (), r, DT, metrics=False, cost=SPEC, checkpoint="adjoint"
            )
            return jnp.sum(res.cost["total"])

        grad = jax.jit(jax.grad(total))
        return grad.lower(veh, r).compile().memory_analysis().temp_size_in_bytes

    per_step = (temp_bytes(4000) - temp_bytes(1000)) / 3000
    per_array = batch * 4
    stored = (n_state + model.n_corners) * per_array
    assert 0.98 * stored <= per_step <= 1.02 * stored


def test_fast_roads_equal_iso8608_batch():
    t = roads.time_grid(0.5, DT)
    for kw in (
        dict(tracks="correlated", correlation=0.5, n_components=64),
        dict(n_wheels=1, road_class="D", speed=15.0, spacing="linear", jitter=False),
    ):
        want = roads.iso8608_batch(jax.random.PRNGKey(3), t, 3, **kw)
        got = fast_roads.iso8608_batch(jax.random.PRNGKey(3), 0.5, DT, 3, **kw)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="tracks"):
        fast_roads.iso8608_batch(0, 1.0, DT, 2, tracks="sideways")


def test_wk_filter_as_one_linear_map():
    """The Wk sections as one map (``x' = A x + b u``, ``y = g.x + h u``: suspjax.fast's
    form in the backward recompute of small batches) filter a signal as scipy's
    ``sosfilt`` does with the same digital sections, and ``A`` is block lower triangular
    (a cascade)."""
    import scipy.signal

    from suspjax.fast.core import _wk_matrices
    from suspjax.iso2631 import _normal_form, wk_sos

    a, b, g, h = _wk_matrices(_normal_form(DT))
    signal = np.random.default_rng(3).normal(size=4000)
    x, out = np.zeros(len(b)), np.empty_like(signal)
    for k, u in enumerate(signal):
        out[k] = g @ x + h * u
        x = a @ x + b * u
    expected = scipy.signal.sosfilt(wk_sos(DT), signal)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))
    assert np.count_nonzero(np.triu(a, 2)) == 0  # section i reads sections < i only


def test_sincos_accuracy_and_gradient():
    x = jnp.linspace(-40.0, 40.0, 20001)
    s, c = jax.jit(sincos)(x)
    np.testing.assert_allclose(s, jnp.sin(x), atol=2e-15)
    np.testing.assert_allclose(c, jnp.cos(x), atol=2e-15)
    ds = jax.jit(jax.vmap(jax.grad(lambda v: sincos(v)[0])))(x)
    np.testing.assert_allclose(ds, jnp.cos(x), atol=2e-15)
    s32, _ = jax.jit(sincos)(x.astype(jnp.float32))
    np.testing.assert_allclose(s32, np.sin(np.asarray(x)), atol=3e-6)


def test_with_derivative_first_and_higher_derivatives():
    """``with_derivative`` (the front axle's fenced sin/cos, whose tangent reads the given
    values): value, first, second and third derivatives of a product of its outputs equal
    ``jnp.sin``/``jnp.cos``'s, in reverse and forward mode."""
    one = jnp.asarray(1.0) + 0.0 * jnp.asarray(0.3)

    def fenced(x):
        s, c = with_derivative(x, *(v / one for v in sincos(x)))
        return s * c + s * s * x

    def exact(x):
        return jnp.sin(x) * jnp.cos(x) + jnp.sin(x) ** 2 * x

    for x in (0.7, -2.9, 11.0):
        for order in range(4):
            f, g = fenced, exact
            for _ in range(order):
                f, g = jax.grad(f), jax.grad(g)
            np.testing.assert_allclose(float(f(x)), float(g(x)), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(
            jax.jvp(fenced, (x,), (1.0,))[1], jax.jvp(exact, (x,), (1.0,))[1], rtol=1e-12
        )


def test_bad_arguments_are_refused():
    vehicle = front_axle().default_params()
    with pytest.raises(ValueError, match="roads must have shape"):
        fast.simulate(fast.front_axle(), vehicle, fast.passive(), (), jnp.zeros((2, 10, 2)), DT)
    with pytest.raises(ValueError, match="trig"):
        fast.front_axle(trig="table")
    with pytest.raises(ValueError, match="stack_corners"):
        fast.fuzzy_controller(stack_corners="yes")
    zeros = jnp.zeros((1, 11, 2))
    for option, match in (
        ({"outputs": ("nope",)}, "unknown output"),
        ({"checkpoint": "steps"}, "checkpoint='steps' is not one of"),
        # chunk=0 / -3 ran as 1, 2.5 as 2; unroll=0 did not finish compiling
        *(({"chunk": bad}, rf"chunk={bad!r}: must be a whole number") for bad in (0, -3, 2.5)),
        *(({"unroll": bad}, rf"unroll={bad!r}: must be a whole number") for bad in (0, -1, True)),
    ):
        with pytest.raises(ValueError, match=match):
            fast.simulate(fast.front_axle(), vehicle, fast.passive(), (), zeros, DT, **option)
    with pytest.raises(ValueError, match="adjoint=True supports only"):
        fast.front_axle(adjoint=True, linear=True)
    with pytest.raises(ValueError, match="store_stages=True supports only"):
        fast.front_axle(store_stages=True, trig="increment")
    with pytest.raises(ValueError, match="exclude each other"):
        fast.front_axle(store_stages=True, adjoint=True)
    for bad in ("always", 1):
        with pytest.raises(ValueError, match=f"store_stages={bad!r} is not one of"):
            fast.front_axle(store_stages=bad)
    # the plant's hand-derived adjoint holds the vehicle fixed: tuning it is refused
    tunable = passive_tunable(("spring_stiffness",))
    loss = fast_loss(fast.front_axle(adjoint=True), fast.passive(), tunable, vehicle, DT, SPEC)
    with pytest.raises(ValueError, match="holds the vehicle's parameters fixed"):
        jax.grad(lambda p: loss(p, jnp.zeros((1, 1001, 2)))[0])(
            {"spring_stiffness": jnp.asarray(0.1)}
        )
