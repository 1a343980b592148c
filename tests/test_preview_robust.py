"""Preview control (suspjax.controllers.preview, the rollout's look-ahead window) and robust
tuning (suspjax.robust), in float64.

Gradients are checked like tests/test_tuning.py: central finite differences of the whole
closed-loop cost along single raw coordinates and one random direction,
``|FD_h − ∇J·v| <= RTOL |∇J·v| + ATOL`` with ``h = 1e-5``, ``RTOL = 1e-4``, ``ATOL = 1e-9``
(truncation ~h² J''' and rounding ~eps·|J|/h are both ~1e-10 of J there). The preview term
is linear in the gains and the skyhook smooth, so no kink is near the points.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from suspjax import front_axle, quarter_car, simulate, simulate_batch
from suspjax import roads as road_lib
from suspjax.config import ROBUST_QUANTITIES, load_config
from suspjax.controllers import SkyhookParams, passive, single_controller, skyhook
from suspjax.controllers.base import PREVIEW_KEY, PreviewSpec
from suspjax.controllers.preview import PreviewParams, preview_spec, with_preview, zero_gains
from suspjax.cost import CostSpec, CostWeights, cost_terms, raw_terms, references_from
from suspjax.parameterise import make_tunable, preview_tunable, skyhook_tunable, split
from suspjax.robust import (
    QUANTITIES,
    VehicleDistribution,
    draw_factors,
    held_out_costs,
    make_robust_loss,
    perturb,
    summarise,
    vehicle_sampler,
)
from suspjax.rollout import preview_windows
from suspjax.tuning import make_loss

DT = 1e-3
FD_STEP = 1e-5
RTOL = 1e-4
ATOL = 1e-9
SKIP = 0.2
DURATION = 1.5
N_PREVIEW, PREVIEW_STEP = 10, 0.01  # 0.1 s of look-ahead

tree_map = jax.tree_util.tree_map


def _f64(tree):
    return tree_map(lambda x: jnp.asarray(x, jnp.float64), tree)


def _iso(model, seed: int, n_roads: int, duration: float = DURATION):
    t = road_lib.time_grid(duration, DT, dtype=jnp.float64)
    kw = dict(road_class="C", speed=20.0, n_wheels=model.n_corners)
    if model.n_corners == 2:
        kw.update(tracks="correlated", correlation=0.5)
    return road_lib.iso8608_batch(jax.random.PRNGKey(seed), t, n_roads, **kw).astype(jnp.float64)


def _cost(model, vehicle, roads) -> CostSpec:
    run = jax.jit(lambda r: simulate_batch(model, vehicle, passive(), (), r, DT))
    static = model.static_tire_load(vehicle)
    refs = references_from(run(roads).outputs, static, DT, skip=SKIP)
    return CostSpec(CostWeights(), refs, travel_limit=0.08, force_limit=3000.0, skip=SKIP)


def _check_fd(value_fn, grad, point: dict, directions: dict):
    for label, v in directions.items():
        plus = tree_map(lambda x, d: x + FD_STEP * d, point, v)
        minus = tree_map(lambda x, d: x - FD_STEP * d, point, v)
        fd = (float(value_fn(plus)) - float(value_fn(minus))) / (2 * FD_STEP)
        ad = sum(
            float(jnp.vdot(g, d))
            for g, d in zip(*map(jax.tree_util.tree_leaves, (grad, v)), strict=True)
        )
        assert abs(fd - ad) <= RTOL * abs(ad) + ATOL, (label, fd, ad)


def _unit(point: dict, key: str, index: int) -> dict:
    out = tree_map(jnp.zeros_like, point)
    out[key] = out[key].at[index].set(1.0) if out[key].ndim else jnp.ones_like(out[key])
    return out


def _random(point: dict, seed: int) -> dict:
    leaves, tree = jax.tree_util.tree_flatten(point)
    keys = jax.random.split(jax.random.PRNGKey(seed), len(leaves))
    return tree.unflatten(
        [jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves, strict=True)]
    )


# ----------------------------------------------------------------------------- the window


def test_preview_windows_are_the_road_ahead_with_end_padding():
    rng = np.random.default_rng(0)
    n_steps, n_corners, stride = 10, 2, 3
    road = jnp.asarray(rng.normal(size=(2 * n_steps + 1, n_corners)))
    spec = PreviewSpec(4, stride * DT / 2)  # 1.5 ms between points, 6 ms ahead
    got = np.asarray(preview_windows(road, spec, DT))
    assert got.shape == (n_steps, n_corners, 4)
    r = np.asarray(road)
    for k in range(n_steps):
        for j in range(1, 5):
            i = min(2 * k + j * stride, 2 * n_steps)  # past the end: the last sample
            np.testing.assert_array_equal(got[k, :, j - 1], r[i] - r[2 * k])
    # The last steps look past the end: their far points all read the last sample.
    assert np.all(got[-1, :, 1:] == got[-1, :, :1])
    with pytest.raises(ValueError, match="multiple of dt / 2"):
        preview_windows(road, PreviewSpec(2, 0.7 * DT), DT)
    with pytest.raises(ValueError, match="multiple of the step"):
        preview_spec(0.25, 0.1)
    assert preview_spec(0.2, 0.01) == PreviewSpec(20, 0.01)


def test_simulate_feeds_the_window_to_the_controller():
    """With a passive base and a unit gain on point j the force IS the window's column j."""
    model = front_axle(linear=False)
    vehicle = _f64(model.default_params())
    road = _iso(model, 7, 1, duration=0.3)[0]
    n_steps = (road.shape[0] - 1) // 2
    step, n = 0.005, 8  # stride 10 samples; the last 40 ms look past the end of the road
    controller = with_preview(passive(), n, step)
    run = jax.jit(lambda g: simulate(model, vehicle, controller, PreviewParams((), g), road, DT))
    r = np.asarray(road)
    for j in (0, n - 1):
        out = run(zero_gains(n, jnp.float64).at[j].set(1.0)).outputs
        k = np.arange(n_steps)
        ahead = np.minimum(2 * k + (j + 1) * 10, 2 * n_steps)
        np.testing.assert_array_equal(np.asarray(out["force"]), r[ahead] - r[2 * k])


def test_zero_gains_reproduce_the_base_controller():
    """The force is bit-for-bit the base's for any observation; a whole simulation agrees
    to rounding (XLA fuses the two programs differently: last-bit differences, 5e-13)."""
    rng = np.random.default_rng(1)
    sky = _f64(SkyhookParams(jnp.asarray(2500.0)))
    wrapped = with_preview(skyhook(), N_PREVIEW, PREVIEW_STEP)
    zero = PreviewParams(sky, zero_gains(N_PREVIEW, jnp.float64))
    for _ in range(5):
        obs = {"body_velocity": jnp.asarray(rng.normal(size=2))}
        window = jnp.asarray(rng.normal(size=(2, N_PREVIEW)))
        want, _ = skyhook().apply(sky, obs, ())
        got, _ = wrapped.apply(zero, {**obs, PREVIEW_KEY: window}, ())
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    model = quarter_car()
    vehicle = _f64(model.default_params())
    road = _iso(model, 3, 1, duration=0.5)[0]
    base = simulate(model, vehicle, skyhook(), sky, road, DT)
    got = simulate(model, vehicle, wrapped, zero, road, DT)
    for name, value in base.outputs.items():
        np.testing.assert_allclose(
            np.asarray(got.outputs[name]), np.asarray(value), rtol=1e-11, atol=1e-15, err_msg=name
        )
    assert not bool(got.diverged)


def test_faults_keep_the_preview_and_replicate_its_corner_row():
    wrapped = with_preview(passive(), 3, PREVIEW_STEP)
    single = single_controller(wrapped, 1)
    assert single.preview == wrapped.preview == PreviewSpec(3, PREVIEW_STEP)
    window = jnp.asarray([[1.0, 2.0, 3.0], [10.0, 20.0, 30.0]])
    obs = {"susp_deflection": jnp.zeros(2), PREVIEW_KEY: window}
    force, _ = single.apply(PreviewParams((), jnp.asarray([1.0, 0.0, 0.5])), obs, ())
    np.testing.assert_array_equal(np.asarray(force), [25.0, 25.0])  # the right row, twice


# ----------------------------------------------------------------------------- preview tuning


class Bench(NamedTuple):
    model: Any
    vehicle: Any
    controller: Any
    tunable: Any
    value: Any  # jitted loss(free, roads) -> (cost, terms)
    value_and_grad: Any
    train: jnp.ndarray
    held_out: jnp.ndarray


@pytest.fixture(scope="module")
def preview_bench():
    model = quarter_car()
    vehicle = _f64(model.default_params())
    train, held_out = _iso(model, 11, 2), _iso(model, 12, 2)
    cost = _cost(model, vehicle, train)
    spec = {"type": "skyhook", "preview": {"horizon": N_PREVIEW * PREVIEW_STEP, "step": 0.01}}
    seed = PreviewParams(SkyhookParams(jnp.asarray(1500.0)), zero_gains(N_PREVIEW))
    tunable = make_tunable(spec, seed, model, ("sky_damping", "preview"))
    tunable = tunable._replace(raw=_f64(tunable.raw))
    controller = with_preview(skyhook(), N_PREVIEW, PREVIEW_STEP)
    loss = make_loss(model, controller, tunable, vehicle, DT, cost)
    return Bench(
        model,
        vehicle,
        controller,
        tunable,
        jax.jit(loss),
        jax.jit(jax.value_and_grad(loss, has_aux=True)),
        train,
        held_out,
    )


def test_preview_tunable_round_trip_and_groups(preview_bench):
    raw = preview_bench.tunable.raw
    assert set(raw) == {"sky_damping", "spring_stiffness", "damping", "preview"}
    vehicle, params = preview_bench.tunable.to_params(raw, preview_bench.vehicle)
    assert isinstance(params, PreviewParams)
    for f in dataclasses.fields(vehicle):
        want = getattr(preview_bench.vehicle, f.name)
        np.testing.assert_allclose(float(getattr(vehicle, f.name)), float(want), rtol=1e-12)
    np.testing.assert_allclose(float(params.base.sky_damping), 1500.0, rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(params.gains), np.zeros(N_PREVIEW))
    with pytest.raises(ValueError, match="already has a preview"):
        preview_tunable(preview_bench.tunable, jnp.zeros(2), 0.01, ("preview",))


def test_gradient_wrt_preview_gains_matches_finite_differences(preview_bench):
    b = preview_bench
    free, _ = split(b.tunable.raw, b.tunable.free)
    # Away from the seed (zero gains) so that every term of the cost is felt.
    point = {
        "sky_damping": jnp.asarray(0.3),
        "preview": jnp.linspace(-1.0, 1.0, N_PREVIEW) * 0.5,
    }
    assert set(point) == set(free)
    (_, _), grad = b.value_and_grad(point, b.train)
    assert all(np.all(np.isfinite(np.asarray(g))) for g in jax.tree_util.tree_leaves(grad))
    assert np.all(np.abs(np.asarray(grad["preview"])) > 1e-6)  # every gain matters
    directions = {
        "preview[0]": _unit(point, "preview", 0),
        "preview[9]": _unit(point, "preview", N_PREVIEW - 1),
        "sky_damping": _unit(point, "sky_damping", 0),
        "random": _random(point, 1),
    }
    _check_fd(lambda p: b.value(p, b.train)[0], grad, point, directions)


def test_tuned_preview_improves_held_out_ride(preview_bench):
    """Tune only the preview gains (the skyhook base fixed) on two roads; on two other
    roads both the cost and the ride term fall well below the base controller's."""
    b = preview_bench
    point = {"preview": jnp.zeros(N_PREVIEW)}
    fixed_sky = {"sky_damping": jnp.asarray(0.0)}
    opt = optax.adam(0.1)
    state = opt.init(point)
    for _ in range(40):
        (_, _), grad = b.value_and_grad({**fixed_sky, **point}, b.train)
        updates, state = opt.update({"preview": grad["preview"]}, state)
        point = optax.apply_updates(point, updates)
    base_cost, base_terms = b.value({**fixed_sky, "preview": jnp.zeros(N_PREVIEW)}, b.held_out)
    cost, terms = b.value({**fixed_sky, **point}, b.held_out)
    # Measured: cost −23 %, ride term −15 % (quarter car, 0.1 s of preview, class C).
    assert float(cost) < 0.90 * float(base_cost), (float(cost), float(base_cost))
    assert float(terms["ride"]) < 0.92 * float(base_terms["ride"])


# ----------------------------------------------------------------------------- vehicle draws


DIST = VehicleDistribution(sprung_mass=0.2, tire_stiffness=0.1, damping=0.15)


def test_quantities_match_the_config_schema():
    assert QUANTITIES == ROBUST_QUANTITIES


def test_draws_are_deterministic_in_range_and_map_to_fields():
    vehicle = front_axle().default_params()
    sampler = vehicle_sampler(lambda key: jax.random.normal(key, (3,)), DIST, vehicle, 500)
    key = jax.random.PRNGKey(4)
    roads_a, a = sampler(jax.random.fold_in(key, 7))
    roads_b, b = sampler(jax.random.fold_in(key, 7))
    _, c = sampler(jax.random.fold_in(key, 8))
    np.testing.assert_array_equal(np.asarray(roads_a), np.asarray(roads_b))
    assert np.array_equal(
        np.asarray(roads_a), np.asarray(jax.random.normal(jax.random.fold_in(key, 7), (3,)))
    )  # the roads are the tuner's own
    assert sorted(a) == sorted(
        ["sprung_mass", "roll_inertia"]
        + [f"{q}_{s}" for q in ("damping", "tire_stiffness") for s in ("left", "right")]
    )
    for name in a:
        np.testing.assert_array_equal(np.asarray(a[name]), np.asarray(b[name]))
        assert not np.array_equal(np.asarray(a[name]), np.asarray(c[name]))
    for name, h in (("sprung_mass", 0.2), ("damping_left", 0.15), ("tire_stiffness_right", 0.1)):
        x = np.asarray(a[name])
        assert x.min() >= 1 - h and x.max() <= 1 + h, name
        assert x.min() < 1 - 0.9 * h and x.max() > 1 + 0.9 * h, name  # it spans the range
    np.testing.assert_array_equal(np.asarray(a["roll_inertia"]), np.asarray(a["sprung_mass"]))
    np.testing.assert_array_equal(np.asarray(a["damping_left"]), np.asarray(a["damping_right"]))
    assert not np.array_equal(np.asarray(a["damping_left"]), np.asarray(a["sprung_mass"]))
    split_sides = draw_factors(key, DIST._replace(independent_sides=True), vehicle, 50)
    assert not np.array_equal(
        np.asarray(split_sides["damping_left"]), np.asarray(split_sides["damping_right"])
    )
    # The quarter car's single damper, and a quantity the model lacks.
    qc = draw_factors(key, DIST, quarter_car().default_params(), 5)
    assert sorted(qc) == ["damping", "sprung_mass", "tire_stiffness"]
    with pytest.raises(ValueError, match="no field"):
        draw_factors(key, VehicleDistribution(tire_stiffness=0.1), _NoTire(), 2)


@dataclasses.dataclass(frozen=True)
class _NoTire:
    sprung_mass: float = 1.0


def test_perturbed_batch_simulates_like_a_loop_over_vehicles():
    model = front_axle(linear=False)
    vehicle = _f64(model.default_params())
    roads = _iso(model, 5, 3, duration=0.4)
    factors = draw_factors(jax.random.PRNGKey(0), DIST, vehicle, 3)
    plants = perturb(vehicle, factors)
    assert float(plants.sprung_mass[1]) == 575.0 * float(factors["sprung_mass"][1])
    assert np.all(np.asarray(plants.unsprung_mass_left) == 60.0)
    sky = _f64(SkyhookParams(jnp.asarray(2500.0)))
    batch = simulate_batch(model, plants, skyhook(), sky, roads, DT, batch_vehicles=True)
    run_one = jax.jit(lambda v, r: simulate(model, v, skyhook(), sky, r, DT).outputs)
    for i in range(3):
        want = run_one(tree_map(lambda x, i=i: x[i], plants), roads[i])
        for name, value in want.items():
            np.testing.assert_allclose(
                np.asarray(batch.outputs[name][i]), np.asarray(value), rtol=1e-12, atol=1e-15
            )
    # The vehicles really differ: the same road on vehicles 0 and 1 gives other motions.
    other = run_one(tree_map(lambda x: x[1], plants), roads[0])
    assert not np.allclose(np.asarray(other["body_acc"]), batch.outputs["body_acc"][0])


# ----------------------------------------------------------------------------- robust loss


class RobustBench(NamedTuple):
    model: Any
    vehicle: Any
    cost: CostSpec
    tunable: Any
    roads: jnp.ndarray
    factors: dict
    value: Any  # jitted free -> cost on (roads, factors)
    grad: Any
    one_road: Any  # jitted (plant, params, road) -> (total cost, raw ride) of one road


@pytest.fixture(scope="module")
def robust_bench():
    model = quarter_car()
    vehicle = _f64(model.default_params())
    roads = _iso(model, 21, 2)
    cost = _cost(model, vehicle, roads)
    tunable = skyhook_tunable(SkyhookParams(jnp.asarray(1500.0)), ("sky_damping", "damping"))
    tunable = tunable._replace(raw=_f64(tunable.raw))
    loss = make_robust_loss(model, skyhook(), tunable, vehicle, DT, cost)
    factors = _f64(draw_factors(jax.random.PRNGKey(2), DIST, vehicle, 2))

    def one_road(plant, params, road):
        out = simulate(model, plant, skyhook(), params, road, DT).outputs
        static = model.static_tire_load(plant)
        return cost_terms(out, static, DT, cost)["total"], raw_terms(out, static, DT, SKIP)["ride"]

    def value(p):
        return loss(p, (roads, factors))[0]

    return RobustBench(
        model,
        vehicle,
        cost,
        tunable,
        roads,
        factors,
        jax.jit(value),
        jax.jit(jax.grad(value)),
        jax.jit(one_road),
    )


def _scaled(vehicle, factors, i):
    return dataclasses.replace(
        vehicle, **{k: getattr(vehicle, k) * f[i] for k, f in factors.items()}
    )


ROBUST_POINT = {"sky_damping": 0.2, "damping": -0.1}


def test_robust_loss_is_the_mean_over_per_vehicle_costs(robust_bench):
    b = robust_bench
    free = {k: jnp.asarray(v) for k, v in ROBUST_POINT.items()}
    vehicle_, params = b.tunable.to_params({**b.tunable.raw, **free}, b.vehicle)
    plants = [_scaled(vehicle_, b.factors, i) for i in (0, 1)]
    want = [float(b.one_road(plants[i], params, b.roads[i])[0]) for i in (0, 1)]
    np.testing.assert_allclose(float(b.value(free)), np.mean(want), rtol=1e-12)
    assert abs(want[0] - want[1]) > 1e-3  # per-vehicle costs differ


def test_robust_loss_gradient_matches_finite_differences(robust_bench):
    b = robust_bench
    point = {k: jnp.asarray(v) for k, v in ROBUST_POINT.items()}
    directions = {
        "sky_damping": _unit(point, "sky_damping", 0),
        "damping": _unit(point, "damping", 0),
        "random": _random(point, 3),
    }
    _check_fd(b.value, b.grad(point), point, directions)


def test_held_out_mean_and_worst_on_a_tiny_case(robust_bench):
    b = robust_bench
    factors = _f64(draw_factors(jax.random.PRNGKey(9), DIST, b.vehicle, 3))
    sky = _f64(SkyhookParams(jnp.asarray(1500.0)))
    got = held_out_costs(b.model, skyhook(), sky, b.vehicle, factors, b.roads, DT, b.cost)
    want_cost, want_ride = np.zeros(3), np.zeros(3)
    for v in range(3):
        for r in range(2):
            total, ride = b.one_road(_scaled(b.vehicle, factors, v), sky, b.roads[r])
            want_cost[v] += float(total) / 2
            want_ride[v] += float(ride) / 2
    np.testing.assert_allclose(got["cost"], want_cost, rtol=1e-10)
    np.testing.assert_allclose(got["ride"], want_ride, rtol=1e-10)
    assert not got["diverged"].any()
    summary = summarise(got)
    np.testing.assert_allclose(summary["cost_mean"], want_cost.mean(), rtol=1e-10)
    np.testing.assert_allclose(summary["cost_worst"], want_cost.max(), rtol=1e-10)
    np.testing.assert_allclose(summary["rms_body_acc_wk_worst"], want_ride.max(), rtol=1e-10)
    assert summary["worst_vehicle"] == float(np.argmax(want_cost))
    assert summary["n_vehicles"] == 3.0 and len(set(np.round(want_cost, 8))) == 3


# ----------------------------------------------------------------------------- configs


def test_configs_load_and_bad_values_are_refused():
    from suspjax.schema import ConfigError

    pv = load_config("configs/preview.yaml")
    assert any(c["preview"]["horizon"] > 0 for c in pv["controllers"])
    rb = load_config("configs/robust.yaml")
    assert any(t["robust"] for t in rb["tuning"]["tune"])
    assert any(not t["robust"] for t in rb["tuning"]["tune"])
    assert rb["tuning"]["vehicle_distribution"]["held_out"] > 0
    base = {
        "model": {"type": "quarter_car"},
        "scenarios": [{"name": "iso", "road": {"type": "iso8608"}}],
        "controllers": [{"name": "sky", "type": "skyhook"}],
    }
    bad_step = {
        **base,
        "controllers": [{**base["controllers"][0], "preview": {"horizon": 0.1, "step": 0.0007}}],
    }
    with pytest.raises(ConfigError, match="preview.step"):
        load_config(bad_step)
    bad_horizon = {
        **base,
        "controllers": [{**base["controllers"][0], "preview": {"horizon": 0.105}}],
    }
    with pytest.raises(ConfigError, match="preview.horizon"):
        load_config(bad_horizon)
    no_spread = {**base, "tuning": {"tune": [{"controller": "sky", "robust": True}]}}
    with pytest.raises(ConfigError, match="robust"):
        load_config(no_spread)
    bad_group = {**base, "tuning": {"tune": [{"controller": "sky", "free": ["preview"]}]}}
    with pytest.raises(ConfigError, match="free"):
        load_config(bad_group)  # no preview on this controller: no preview group
