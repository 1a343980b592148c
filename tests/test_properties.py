"""Property-based tests (hypothesis): finite in, finite out — values and gradients.

Issue 8's numerical guard: the fuzzy inference and every cost term stay finite for any
finite input and parameter, extreme and subnormal values included; road generators give
finite heights for any allowed parameters. "Any finite" is bounded at |x| <= 1e100 (and
subnormals down to 5e-324 included): the controller's force is ``G · y`` with ``y`` a convex
combination of the rule outputs, so two factors near the float64 maximum would overflow
in any implementation; 1e100 squared still fits.

Every function under test is jitted once for fixed shapes, so examples do not recompile.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from suspjax import roads as road_lib
from suspjax.controllers import FuzzyParams, fuzzy_controller, fuzzy_inference, thesis_params
from suspjax.cost import CostReferences, CostSpec, CostWeights, batch_cost
from suspjax.models import front_axle
from suspjax.rollout import simulate_batch

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,  # the same examples in every run: CI cannot flake on a new draw
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
BIG = 1e100

finite = st.floats(
    min_value=-BIG, max_value=BIG, allow_nan=False, allow_infinity=False, allow_subnormal=True
)
positive = st.floats(
    min_value=5e-324, max_value=BIG, allow_nan=False, allow_infinity=False, allow_subnormal=True
)
# Extremes and subnormals are drawn often, not only by luck.
special = st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 2.2e-308, 1e-300, 1.0, -BIG, BIG])
any_finite = st.one_of(special, finite)
any_positive = st.one_of(st.sampled_from([5e-324, 2.2e-308, 1e-300, 1.0, BIG]), positive)


def _arrays(elements, shape):
    n = int(np.prod(shape))
    return st.lists(elements, min_size=n, max_size=n).map(
        lambda v: np.asarray(v, np.float64).reshape(shape)
    )


@st.composite
def fuzzy_params(draw):
    return FuzzyParams(
        centres=tuple(jnp.asarray(draw(_arrays(any_finite, (5,)))) for _ in range(2)),
        widths=tuple(jnp.asarray(draw(_arrays(any_positive, (5,)))) for _ in range(2)),
        rule_outputs=jnp.asarray(draw(_arrays(any_finite, (5, 5)))),
        output_gain=jnp.asarray(draw(st.one_of(special, st.floats(-1e6, 1e6)))),
        input_scaling=jnp.asarray(draw(_arrays(st.one_of(special, st.floats(-1e6, 1e6)), (2,)))),
    )


def _all_finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


@pytest.fixture(scope="module")
def inference():
    def out(params, x, saturate):
        return fuzzy_inference(params, x, saturate_inputs=saturate)

    fns = {}
    for saturate in (True, False):
        value = jax.jit(lambda p, x, s=saturate: out(p, x, s))
        grad = jax.jit(jax.grad(lambda p, x, s=saturate: out(p, x, s), argnums=(0, 1)))
        fns[saturate] = (value, grad)
    return fns


@SETTINGS
@given(params=fuzzy_params(), x=_arrays(any_finite, (2,)), saturate=st.booleans())
def test_fuzzy_inference_and_its_gradient_are_finite(inference, params, x, saturate):
    value, grad = inference[saturate]
    y = value(params, jnp.asarray(x))
    assert bool(jnp.isfinite(y)), (y, params, x)
    # A centre average: y lies within the rule outputs (up to rounding).
    lo, hi = float(jnp.min(params.rule_outputs)), float(jnp.max(params.rule_outputs))
    assert lo - 1e-12 * abs(lo) <= float(y) <= hi + 1e-12 * abs(hi)
    assert _all_finite(grad(params, jnp.asarray(x))), (params, x)


@pytest.fixture(scope="module")
def controller_force():
    controller = fuzzy_controller(("susp_deflection", "susp_velocity"))

    def force(params, deflection, velocity):
        obs = {"susp_deflection": deflection, "susp_velocity": velocity}
        u, _ = controller.apply(params, obs, controller.init(params))
        return jnp.sum(u)

    return jax.jit(force), jax.jit(jax.grad(force, argnums=(0, 1, 2)))


@SETTINGS
@given(params=fuzzy_params(), d=_arrays(any_finite, (2,)), v=_arrays(any_finite, (2,)))
def test_fuzzy_controller_force_and_gradient_are_finite(controller_force, params, d, v):
    force, grad = controller_force
    args = (params, jnp.asarray(d), jnp.asarray(v))
    assert bool(jnp.isfinite(force(*args)))
    assert _all_finite(grad(*args))


# ------------------------------------------------------------------------------------- roads

T = road_lib.time_grid(1.0, 1e-3)  # 1 s, every dt / 2


@SETTINGS
@given(
    road_class=st.one_of(st.sampled_from(list("ABCDEFGH")), st.floats(1e-12, 1.0)),
    speed=st.floats(0.1, 100.0),
    seed=st.integers(0, 2**31 - 1),
    tracks=st.sampled_from(["identical", "independent", "correlated"]),
    correlation=st.floats(0.0, 1.0),
    fade_in=st.floats(0.0, 2.0),
)
def test_iso8608_roads_are_finite(road_class, speed, seed, tracks, correlation, fade_in):
    kw = {"correlation": correlation} if tracks == "correlated" else {}
    roads = road_lib.iso8608_batch(
        jax.random.PRNGKey(seed),
        T,
        2,
        road_class=road_class,
        speed=speed,
        n_wheels=2,
        tracks=tracks,
        fade_in=fade_in,
        **kw,
    )
    assert roads.shape == (2, T.shape[0], 2) and _all_finite(roads)


@pytest.fixture(scope="module")
def bump_grad():
    """Gradient of a bump's heights (summed) w.r.t. height, start, speed and length."""

    def total(height, start, speed, length):
        road = road_lib.bump(
            T, height=height, start=start, speed=speed, length=length, side="both", n_wheels=2
        )
        return jnp.sum(road)

    return jax.grad(total, argnums=(0, 1, 2, 3))


@SETTINGS
@given(
    height=st.floats(-1.0, 1.0),
    start=st.floats(0.0, 2.0),
    rise=st.floats(0.0, 1.0),
    second=st.floats(0.0, 2.0),
    speed=st.floats(0.1, 100.0),
    length=st.floats(1e-3, 20.0),
    side=st.sampled_from(["both", "left", "right"]),
    amplitude=st.floats(-0.1, 0.1),
    f_lo=st.floats(0.01, 100.0),
    f_hi=st.floats(0.01, 100.0),
)
def test_deterministic_roads_are_finite(
    height, start, rise, second, speed, length, side, amplitude, f_lo, f_hi
):
    wheels = dict(side=side, n_wheels=2)
    cases = {
        "step": road_lib.step(T, height=height, start=start, rise_time=rise, **wheels),
        "double_step": road_lib.double_step(
            T, height=height, start=start, second_start=start + second, rise_time=rise, **wheels
        ),
        "obstacle": road_lib.obstacle(
            T, height=height, start=start, speed=speed, ramp_length=rise * speed, **wheels
        ),
        "bump": road_lib.bump(T, height=height, length=length, speed=speed, start=start, **wheels),
        "sine_sweep": road_lib.sine_sweep(
            T, amplitude=amplitude, f_start=f_lo, f_end=f_hi, sweep_time=1.0, method="log", **wheels
        ),
    }
    for name, road in cases.items():
        assert road.shape == (T.shape[0], 2) and _all_finite(road), name
        assert float(jnp.max(jnp.abs(road))) <= 2.0 * max(abs(height), abs(amplitude)) + 1e-12


@SETTINGS
@given(
    height=st.floats(-1.0, 1.0),
    start=st.floats(0.0, 2.0),
    speed=st.floats(0.1, 100.0),
    length=st.floats(1e-3, 20.0),
)
def test_bump_gradient_is_finite(bump_grad, height, start, speed, length):
    grads = bump_grad(height, start, speed, length)
    assert _all_finite(grads)


# ------------------------------------------------------------------------------------- cost

N_COST = 400  # samples of a synthetic run (0.4 s at dt = 1e-3)
DT = 1e-3
REFS = CostReferences(ride=0.5, handling=0.1, travel=0.01, force_scale=1000.0)
SIGNALS = ("body_acc", "tire_load", "susp_deflection", "force")


@pytest.fixture(scope="module")
def cost_of_outputs():
    """The batch cost as a function of (weights, limits, outputs), and its gradient."""
    static = jnp.asarray([3000.0, 3000.0])

    def cost(weights, limits, outputs):
        spec = CostSpec(
            CostWeights(*(weights[i] for i in range(6))),
            REFS,
            travel_limit=limits[0],
            force_limit=limits[1],
            skip=0.1,
        )
        return batch_cost(outputs, static, DT, spec)

    value = jax.jit(cost)
    grad = jax.jit(jax.grad(lambda w, lim, o: cost(w, lim, o)[0], argnums=(0, 2)))
    return value, grad


@st.composite
def outputs(draw):
    """Finite signals of every magnitude: each one a random record times 10^e (e from
    -320, subnormal, to 100), or exactly zero (the RMS's kink at 0 must keep a finite
    gradient), or constant."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    out = {}
    for name in SIGNALS:
        kind = draw(st.sampled_from(["random", "zero", "constant"]))
        exponent = draw(st.integers(-320, 100))
        base = {
            "random": rng.standard_normal((2, N_COST, 2)),
            "zero": np.zeros((2, N_COST, 2)),
            "constant": np.ones((2, N_COST, 2)),
        }[kind]
        out[name] = jnp.asarray(base * 10.0**exponent)
    return out


@SETTINGS
@given(
    weights=_arrays(
        st.one_of(st.sampled_from([0.0, 5e-324, 1e-300, 1e6]), st.floats(0, 1e6)), (6,)
    ),
    limits=_arrays(st.floats(1e-4, 1e6), (2,)),
    signals=outputs(),
)
def test_cost_terms_and_gradients_are_finite_for_any_finite_run(
    cost_of_outputs, weights, limits, signals
):
    """Every term stays finite (and >= 0) for any finite simulation output and weights >= 0
    — huge, tiny, subnormal or exactly zero signals; so do the gradients the tuner uses.
    (Limits and references are physical quantities of a validated config: >= 1e-4 m / N.)"""
    value, grad = cost_of_outputs
    total, terms = value(jnp.asarray(weights), jnp.asarray(limits), signals)
    assert _all_finite(terms) and bool(jnp.isfinite(total)), terms
    assert all(float(v) >= 0.0 for v in terms.values())
    assert _all_finite(grad(jnp.asarray(weights), jnp.asarray(limits), signals))


@pytest.fixture(scope="module")
def closed_loop_cost():
    """A short closed loop (front axle, thesis FLC, 0.4 s, 2 roads): the tuning cost as a
    function of the weights and of the fuzzy controller's output gain."""
    model = front_axle()
    vehicle = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), model.default_params())
    t = road_lib.time_grid(0.4, DT)
    roads = road_lib.iso8608_batch(
        jax.random.PRNGKey(3), t, 2, road_class="E", speed=20.0, n_wheels=2, tracks="independent"
    )
    controller = fuzzy_controller(("susp_deflection", "susp_velocity"))
    static = model.static_tire_load(vehicle)
    seed = thesis_params(dtype=jnp.float64)

    def cost(weights, gain):
        params = FuzzyParams(seed.centres, seed.widths, seed.rule_outputs, gain, seed.input_scaling)
        spec = CostSpec(CostWeights(*(weights[i] for i in range(6))), REFS, skip=0.1)
        run = simulate_batch(model, vehicle, controller, params, roads, DT)
        return batch_cost(run.outputs, static, DT, spec)[0]

    return jax.jit(cost), jax.jit(jax.grad(cost, argnums=(0, 1)))


@SETTINGS
@given(
    weights=_arrays(st.one_of(st.sampled_from([0.0, 5e-324, 1e6]), st.floats(0, 1e6)), (6,)),
    gain=st.one_of(st.sampled_from([0.0, 5e-324]), st.floats(0.0, 300.0)),
)
def test_closed_loop_cost_and_gradient_are_finite(closed_loop_cost, weights, gain):
    value, grad = closed_loop_cost
    total = value(jnp.asarray(weights), jnp.asarray(gain))
    assert bool(jnp.isfinite(total)) and float(total) >= 0.0
    assert _all_finite(grad(jnp.asarray(weights), jnp.asarray(gain)))
