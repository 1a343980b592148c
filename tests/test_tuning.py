"""The tuning cost, the parameterisations and the optax loop (suspjax.cost / parameterise /
tuning), in float64.

Gradients. For every tunable family the gradient of the whole tuning cost (closed loop over
a batch of roads, :func:`suspjax.tuning.make_loss`) is checked against central finite
differences of the same cost along single raw coordinates and one random direction:

    |FD_h − ∇J·v| <= RTOL |∇J·v| + ATOL,   RTOL = 1e-4, ATOL = 1e-9,   h = FD_STEP = 1e-5.

Why ``h = 1e-5`` (raw units: log-ratios, or O(1)-scaled offsets): the truncation error of the
central difference is ~h² J''' ≈ 1e-10 of J, the rounding error ~eps·|J|/h ≈ 2e-16·3/1e-5
≈ 7e-11; the two are balanced there and both are far below RTOL for every derivative that is
not itself tiny (ATOL covers those, at ~10x the rounding floor). The fuzzy inference clips its
inputs to the universes and the fuzzy PD is piecewise linear (|e|, the Mamdani grid, the
force clip, max(., 0) on K_min); the points are chosen away from those kinks (no input near a
universe edge, K_min > 0) and h is small enough that no sample crosses one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from suspjax import front_axle, quarter_car, simulate_batch, threefry
from suspjax import roads as road_lib
from suspjax.controllers import (
    FuzzyParams,
    FuzzyPDParams,
    SkyhookParams,
    fuzzy_controller,
    fuzzy_pd,
    lqr_gain,
    passive,
    physical_weights,
    skyhook,
    state_feedback,
    thesis_params,
    thesis_weights,
)
from suspjax.cost import TERMS, CostSpec, CostWeights, references_from
from suspjax.parameterise import (
    FAMILY_GROUPS,
    Tunable,
    fuzzy_pd_tunable,
    fuzzy_tunable,
    lqr_tunable,
    make_tunable,
    passive_tunable,
    skyhook_tunable,
)
from suspjax.tuning import (
    OptimiserSpec,
    init_state,
    make_lbfgs_step,
    make_loss,
    make_optimiser,
    make_step,
    make_stepper,
    tune,
)

DT = 1e-3
FD_STEP = 1e-5
RTOL = 1e-4
ATOL = 1e-9
SEED_TOL = 1e-12  # to_params(seed raw) vs the seed, relative and absolute
SKIP = 0.2  # s of warm-up left out of the cost

tree_map = jax.tree_util.tree_map
leaves = jax.tree_util.tree_leaves


# ----------------------------------------------------------------------------- set-up


def _f64(tree):
    return tree_map(lambda x: jnp.asarray(x, jnp.float64), tree)


def _iso(model, key, duration, n_roads):
    t = road_lib.time_grid(duration, DT, dtype=jnp.float64)
    kw = dict(road_class="C", speed=20.0, n_wheels=model.n_corners)
    if model.n_corners == 2:
        kw.update(tracks="correlated", correlation=0.5)
    return road_lib.iso8608_batch(key, t, n_roads, **kw).astype(jnp.float64)


class Bench(NamedTuple):
    """A model, its float64 vehicle, a batch of roads and the cost normalised on them."""

    model: Any
    vehicle: Any
    roads: jnp.ndarray
    cost: CostSpec


def _bench(model, key=0, duration=1.0, n_roads=2, skip=SKIP) -> Bench:
    vehicle = _f64(model.default_params())
    roads = _iso(model, jax.random.PRNGKey(key), duration, n_roads)
    run = simulate_batch(model, vehicle, passive(), (), roads, DT)
    refs = references_from(run.outputs, model.static_tire_load(vehicle), DT, skip=skip)
    return Bench(model, vehicle, roads, CostSpec(CostWeights(), refs, skip=skip))


@pytest.fixture(scope="module")
def front():
    return _bench(front_axle())


@pytest.fixture(scope="module")
def quarter():
    return _bench(quarter_car())


class Case(NamedTuple):
    """One family on one bench: the tunable, its loss and the jitted value-and-gradient."""

    bench: Bench
    controller: Any
    tunable: Tunable
    loss: Any
    value_and_grad: Any  # raw -> ((cost, terms), grads) on bench.roads


def _case(bench: Bench, spec: dict, params, controller) -> Case:
    tunable = make_tunable(spec, params, bench.model, FAMILY_GROUPS[spec["type"]])
    tunable = tunable._replace(raw=_f64(tunable.raw))
    loss = make_loss(bench.model, controller, tunable, bench.vehicle, DT, bench.cost)
    vg = jax.jit(jax.value_and_grad(lambda raw: loss(raw, bench.roads), has_aux=True))
    return Case(bench, controller, tunable, loss, vg)


FAMILY_CASES = ("fuzzy", "passive", "skyhook", "lqr_physical", "lqr_thesis", "fuzzy_pd")


@pytest.fixture(scope="module")
def cases(front, quarter):
    """Each family's case, built (and compiled) once, on first use."""
    built: dict[str, Case] = {}
    makers = {
        "fuzzy": lambda: _case(
            front, {"type": "fuzzy"}, thesis_params(dtype=jnp.float64), fuzzy_controller()
        ),
        "passive": lambda: _case(front, {"type": "passive"}, (), passive()),
        "skyhook": lambda: _case(
            quarter, {"type": "skyhook"}, SkyhookParams(jnp.asarray(1500.0)), skyhook()
        ),
        "lqr_physical": lambda: _case(
            front, {"type": "lqr", "weights": "physical"}, None, state_feedback()
        ),
        "lqr_thesis": lambda: _case(
            quarter, {"type": "lqr", "weights": "thesis"}, None, state_feedback()
        ),
        "fuzzy_pd": lambda: _case(
            quarter, {"type": "fuzzy_pd"}, FuzzyPDParams(), fuzzy_pd(dt=DT, n_corners=1)
        ),
    }

    def get(name: str) -> Case:
        if name not in built:
            built[name] = makers[name]()
        return built[name]

    return get


# ----------------------------------------------------------------------------- helpers


def _at(raw: dict, key: str, *where) -> dict:
    """A direction: 1 at ``raw[key][where]`` (``where`` = (tuple index,) array index), else 0."""
    direction = tree_map(jnp.zeros_like, raw)
    if isinstance(raw[key], tuple):
        i, index = where[0], tuple(where[1:])
        parts = list(direction[key])
        parts[i] = parts[i].at[index].set(1.0)
        direction[key] = tuple(parts)
    else:
        direction[key] = direction[key].at[tuple(where)].set(1.0)
    return direction


def _random_direction(raw: dict, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return tree_map(lambda x: jnp.asarray(rng.normal(size=np.shape(x))), raw)


def _shift(raw: dict, direction: dict, h: float) -> dict:
    return tree_map(lambda x, d: x + h * d, raw, direction)


def _dot(a: dict, b: dict) -> float:
    return float(sum(jnp.vdot(x, y) for x, y in zip(leaves(a), leaves(b), strict=True)))


def _check_directional(case: Case, point: dict, directions: dict):
    (value, _), grads = case.value_and_grad(point)
    assert np.isfinite(float(value))
    errors = {}
    for label, d in directions.items():
        analytic = _dot(grads, d)
        plus = float(case.value_and_grad(_shift(point, d, FD_STEP))[0][0])
        minus = float(case.value_and_grad(_shift(point, d, -FD_STEP))[0][0])
        fd = (plus - minus) / (2.0 * FD_STEP)
        errors[label] = (analytic, fd)
        assert abs(fd - analytic) <= RTOL * abs(analytic) + ATOL, (label, analytic, fd)
    return errors


def _all_finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in leaves(tree))


# ----------------------------------------------------------------------------- gradients


def _fuzzy_point(raw):
    rng = np.random.default_rng(0)  # off the symmetric seed, far from every universe edge
    return tree_map(lambda x: x + 0.05 * jnp.asarray(rng.normal(size=np.shape(x))), raw)


def test_gradient_fuzzy_front_axle(cases):
    case = cases("fuzzy")
    point = _fuzzy_point(case.tunable.raw)
    directions = {
        "centres[defl] gap 2": _at(point, "centres", 0, 2),
        "centres[defl] first": _at(point, "centres", 0, 0),
        "centres[vel] gap 1": _at(point, "centres", 1, 1),
        "widths[defl] PS": _at(point, "widths", 0, 3),
        "widths[vel] PS": _at(point, "widths", 1, 3),
        "rule_outputs[Z, Z]": _at(point, "rule_outputs", 2, 2),
        "rule_outputs[NS, Z]": _at(point, "rule_outputs", 1, 2),
        "rule_outputs[Z, PS]": _at(point, "rule_outputs", 2, 3),
        "output_gain": _at(point, "output_gain"),
        "input_scaling[defl]": _at(point, "input_scaling", 0),
        "input_scaling[vel]": _at(point, "input_scaling", 1),
        "random": _random_direction(point, 1),
    }
    errors = _check_directional(case, point, directions)
    assert abs(errors["random"][0]) > 1e-3  # a real slope, not a vacuous comparison


@pytest.mark.parametrize(
    "name, point",
    [
        ("passive", {"spring_stiffness": 0.1, "damping": -0.1}),
        ("skyhook", {"sky_damping": 0.1, "spring_stiffness": 0.05, "damping": -0.05}),
        ("lqr_physical", {"weights": [0.1, -0.1, 0.05, 0.2]}),
        # The thesis weights (Q = 2 I, R = I) are almost passive (dJ/draw ~ 1e-8): also check
        # where they act, with R scaled down by e^-14.
        ("lqr_thesis", {"weights": [0.0] * 5}),
        ("lqr_thesis", {"weights": [0.1, -0.1, 0.0, 0.2, -14.0]}),
        # K_min > 0 (off the max(., 0) kink of the gain-range map).
        ("fuzzy_pd", {"scaling": [0.1, -0.1], "gain_ranges": [0.05, 0.1, -0.05, 0.1]}),
    ],
)
def test_gradient_other_families(cases, name, point):
    case = cases(name)
    point = {k: jnp.asarray(v, jnp.float64) for k, v in point.items()}
    assert set(point) == set(case.tunable.raw)
    directions = {"random": _random_direction(point, 2)}
    for key, value in point.items():
        for index in np.ndindex(np.shape(value)):
            directions[f"{key}{list(index)}"] = _at(point, key, *index)
    errors = _check_directional(case, point, directions)
    if point.get("weights") is not None and float(jnp.max(jnp.abs(point["weights"]))) == 0:
        assert abs(errors["random"][0]) < 1e-6  # the thesis seed: almost no leverage
    else:
        assert abs(errors["random"][0]) > 1e-3


def test_passive_seed_scores_its_reference(cases):
    """The references are the seed passive's terms on the same roads: J = 1 + 1 + 0.5."""
    case = cases("passive")
    (value, terms), _ = case.value_and_grad(case.tunable.raw)
    assert float(value) == pytest.approx(2.5, rel=1e-12)
    assert float(terms["effort"]) == 0.0


# ----------------------------------------------------------------------------- parameterisations


def _assert_tree_close(got, want):
    g, w = leaves(got), leaves(want)
    assert len(g) == len(w)
    for a, b in zip(g, w, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=SEED_TOL, atol=SEED_TOL)


def _perturbed_fuzzy() -> FuzzyParams:
    rng = np.random.default_rng(3)
    base = thesis_params(dtype=jnp.float64)
    return FuzzyParams(
        centres=tuple(
            jnp.asarray(np.sort(np.asarray(c) + rng.uniform(-0.3, 0.3, np.shape(c))))
            for c in base.centres
        ),
        widths=tuple(jnp.asarray(rng.uniform(0.4, 1.6, np.shape(w))) for w in base.widths),
        rule_outputs=jnp.asarray(rng.normal(0.0, 80.0, np.shape(base.rule_outputs))),
        output_gain=jnp.asarray(137.25),
        input_scaling=jnp.asarray([23.5, 4.75]),
    )


@pytest.mark.parametrize("which", ["thesis", "thesis_antisymmetric", "perturbed"])
def test_seed_round_trip_fuzzy(which):
    seed = _perturbed_fuzzy() if which == "perturbed" else thesis_params(which, dtype=jnp.float64)
    tunable = fuzzy_tunable(seed, FAMILY_GROUPS["fuzzy"])
    vehicle = front_axle().default_params()
    vehicle_out, params = tunable.to_params(tunable.raw, vehicle)
    assert vehicle_out is vehicle
    _assert_tree_close(params, seed)


def _asymmetric_front():
    return dataclasses.replace(
        _f64(front_axle().default_params()),
        spring_stiffness_left=jnp.asarray(15000.0),
        spring_stiffness_right=jnp.asarray(17250.5),
        damping_left=jnp.asarray(950.25),
        damping_right=jnp.asarray(1100.0),
    )


def test_seed_round_trip_passive_and_skyhook():
    vehicle = _asymmetric_front()
    tunable = passive_tunable(FAMILY_GROUPS["passive"])
    vehicle_out, params = tunable.to_params(tunable.raw, vehicle)
    assert params == ()
    _assert_tree_close(vehicle_out, vehicle)
    # A value float32 cannot hold exactly (the seed must come back to float64 precision).
    seed = SkyhookParams(jnp.asarray(1234.5678901, jnp.float64))
    tunable = skyhook_tunable(seed, FAMILY_GROUPS["skyhook"])
    vehicle_out, params = tunable.to_params(_f64(tunable.raw), vehicle)
    _assert_tree_close(vehicle_out, vehicle)
    _assert_tree_close(params, seed)
    # Left and right rates scale together, by exp(raw).
    vehicle_out, _ = tunable.to_params(
        {"sky_damping": 0.0, "spring_stiffness": jnp.log(2.0), "damping": jnp.log(0.5)}, vehicle
    )
    np.testing.assert_allclose(float(vehicle_out.spring_stiffness_right), 2 * 17250.5, rtol=1e-14)
    np.testing.assert_allclose(float(vehicle_out.damping_left), 0.5 * 950.25, rtol=1e-14)


@pytest.mark.parametrize("weights", ["physical", "thesis", "user"])
def test_seed_round_trip_lqr(weights):
    model = front_axle()
    vehicle = _f64(model.default_params())
    if weights == "physical":
        spec = {"type": "lqr", "weights": "physical", "body_acc": 1.5, "susp_travel": 0.02}
        want = lqr_gain(
            model, vehicle, *physical_weights(model, vehicle, body_acc=1.5, susp_travel=0.02)
        )
    elif weights == "thesis":
        spec = {"type": "lqr", "weights": "thesis"}
        want = lqr_gain(model, vehicle, *thesis_weights(model))
    else:
        q = [1e4, 1.0, 1e5, 10.0, 2e4, 2.0, 1e5, 10.0]
        r = [1e-6, 2e-6]
        spec = {"type": "lqr", "weights": "user", "q_diag": q, "r_diag": r}
        want = lqr_gain(model, vehicle, jnp.diag(jnp.asarray(q)), jnp.diag(jnp.asarray(r)))
    tunable = lqr_tunable(model, spec, ("weights",))
    _, params = tunable.to_params(_f64(tunable.raw), vehicle)
    _assert_tree_close(params.gain, want)
    with pytest.raises(ValueError, match="printed"):
        lqr_tunable(model, {"type": "lqr", "weights": "printed_gain"}, ("weights",))


def test_seed_round_trip_fuzzy_pd():
    for seed in (
        FuzzyPDParams(),
        FuzzyPDParams(psf=31.5, dsf=1.7, kp_min=500.0, kp_max=9000.0, kd_min=1500.0, kd_max=7e3),
    ):
        seed = _f64(seed)
        tunable = fuzzy_pd_tunable(seed, FAMILY_GROUPS["fuzzy_pd"])
        _, params = tunable.to_params(_f64(tunable.raw), quarter_car().default_params())
        _assert_tree_close(params, seed)


@pytest.mark.parametrize("spread", ["normal(0, 5)", "uniform(-20, 20)"])
def test_centres_ordered_widths_positive_for_any_raw(spread):
    rng = np.random.default_rng(11)
    vehicle = front_axle().default_params()
    for seed in (thesis_params(dtype=jnp.float64), _perturbed_fuzzy()):
        tunable = fuzzy_tunable(seed, FAMILY_GROUPS["fuzzy"])
        for _ in range(20):
            if spread.startswith("normal"):
                raw = tree_map(
                    lambda x: jnp.asarray(rng.normal(0.0, 5.0, np.shape(x))), tunable.raw
                )
            else:
                raw = tree_map(
                    lambda x: jnp.asarray(rng.uniform(-20.0, 20.0, np.shape(x))), tunable.raw
                )
            _, params = tunable.to_params(raw, vehicle)
            assert _all_finite(params)
            for c, w in zip(params.centres, params.widths, strict=True):
                assert np.all(np.diff(np.asarray(c)) > 0), c
                assert np.all(np.asarray(w) > 0), w
            assert float(params.output_gain) > 0 and np.all(np.asarray(params.input_scaling) > 0)
    pd = fuzzy_pd_tunable(_f64(FuzzyPDParams()), FAMILY_GROUPS["fuzzy_pd"])
    for _ in range(20):
        raw = {
            "scaling": jnp.asarray(rng.normal(0, 5, 2)),
            "gain_ranges": jnp.asarray(rng.normal(0, 5, 4)),
        }
        _, p = pd.to_params(raw, None)
        assert 0 <= float(p.kp_min) < float(p.kp_max) and 0 <= float(p.kd_min) < float(p.kd_max)
        assert float(p.psf) > 0 and float(p.dsf) > 0


# ----------------------------------------------------------------------------- extremes


def _extreme_points(raw: dict, seed: int = 5) -> dict:
    """Each group at +20 and at -20 alone, and every entry at a random ±20."""
    rng = np.random.default_rng(seed)
    points = {}
    for value in (20.0, -20.0):
        for key in raw:
            p = dict(raw)
            p[key] = tree_map(lambda x, v=value: jnp.full_like(x, v), raw[key])
            points[f"{key}={value:+g}"] = p
    points["all=±20"] = tree_map(
        lambda x: jnp.asarray(20.0 * rng.choice([-1.0, 1.0], np.shape(x))), raw
    )
    return points


@pytest.mark.parametrize("name", FAMILY_CASES)
def test_extreme_raw_values_finite_or_diverged(cases, name):
    """At raw ±20 every cost term and the gradient are finite — except where the closed loop
    itself diverges (e.g. a spring 5e8 times stiffer: RK4 at dt = 1 ms cannot hold it); those
    points are flagged diverged by the simulator, and the tuner skips them (next test)."""
    case = cases(name)

    def diverged(raw):
        vehicle, params = case.tunable.to_params(raw, case.bench.vehicle)
        run = simulate_batch(
            case.bench.model, vehicle, case.controller, params, case.bench.roads, DT
        )
        return jnp.any(run.diverged)

    diverged = jax.jit(diverged)
    finite = []
    for label, point in _extreme_points(case.tunable.raw).items():
        (value, terms), grads = case.value_and_grad(point)
        ok = _all_finite((value, terms, grads))
        finite.append(ok)
        if not ok:
            assert bool(diverged(point)), (label, float(value), terms)
    assert any(finite)


def test_step_skips_a_divergent_simulation(quarter):
    """A spring 5e8 times stiffer than the seed: RK4 at 1 ms blows up, the cost is NaN, and
    the step leaves the parameters and the optimiser state exactly as they were."""
    tunable = passive_tunable(FAMILY_GROUPS["passive"])
    loss = make_loss(quarter.model, passive(), tunable, quarter.vehicle, DT, quarter.cost)
    optimiser = make_optimiser(OptimiserSpec())
    roads = quarter.roads
    step = make_step(loss, optimiser, lambda key: roads)
    for raw in (
        {"spring_stiffness": jnp.asarray(20.0), "damping": jnp.asarray(0.0)},
        {"spring_stiffness": jnp.asarray(0.0), "damping": jnp.asarray(0.0)},  # a normal step
    ):
        state = optimiser.init(raw)
        new_raw, new_state, info = step(raw, state, jax.random.PRNGKey(0), 0)
        diverged = float(raw["spring_stiffness"]) == 20.0
        assert bool(info["skipped"]) == diverged
        assert np.isfinite(float(info["cost"])) != diverged
        same = [
            np.array_equal(np.asarray(a), np.asarray(b))
            for a, b in zip(leaves((new_raw, new_state)), leaves((raw, state)), strict=True)
        ]
        assert all(same) if diverged else not all(same)


def test_step_compiler_options(quarter):
    """``make_step(compiler_options="auto")`` (what ``tune`` uses) compiles with
    :func:`suspjax.runtime.fast_compile_options` (on CPU XLA's classic emitters): the same
    update as XLA's defaults, to rounding; a value that is neither "auto", None nor a dict
    is refused by name."""
    tunable = passive_tunable(FAMILY_GROUPS["passive"])
    loss = make_loss(quarter.model, passive(), tunable, quarter.vehicle, DT, quarter.cost)
    optimiser = make_optimiser(OptimiserSpec())
    raw = {"spring_stiffness": jnp.asarray(0.1), "damping": jnp.asarray(-0.2)}
    state = optimiser.init(raw)
    outs = [
        make_step(loss, optimiser, lambda key: quarter.roads, compiler_options=options)(
            raw, state, jax.random.PRNGKey(0), 0
        )
        for options in ("auto", None)
    ]
    rtol = 1e-10 if quarter.roads.dtype == jnp.float64 else 1e-5
    for a, b in zip(leaves(outs[0]), leaves(outs[1]), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=rtol, atol=0)
    assert not bool(outs[0][2]["skipped"])
    with pytest.raises(ValueError, match="compiler_options='fast'.*'auto', None or a dict"):
        make_step(loss, optimiser, lambda key: quarter.roads, compiler_options="fast")


def test_step_nests_in_a_jitted_function_by_default():
    """The default step (XLA's compile options) can be called inside a user's ``jax.jit``
    (as the Pareto notebook does), where ``jax.jit`` refuses compiler options."""

    def loss(free, roads):
        value = jnp.sum((free["x"] - 1.0) ** 2)
        return value, {t: value for t in TERMS}

    raw = {"x": jnp.asarray([0.0, 3.0])}
    optimiser = make_optimiser(OptimiserSpec())
    step = make_step(loss, optimiser, lambda key: jnp.zeros(()))
    outer = jax.jit(lambda r, s: step(r, s, jax.random.PRNGKey(0), 1))
    new_raw, _, info = outer(raw, optimiser.init(raw))
    assert not bool(info["skipped"])
    assert float(loss(new_raw, None)[0]) < float(loss(raw, None)[0])


@pytest.mark.parametrize("broken", ["value", "gradient"])
def test_step_skips_a_non_finite_loss_and_tune_survives(broken):
    """A NaN cost, or a finite cost with a non-finite gradient (what the fuzzy controller at
    G = 100 e^20 gives: the adjoint overflows), skips the update."""

    def loss(free, roads):
        x = free["x"]
        if broken == "value":
            value = jnp.sum(x**2) * jnp.nan
        else:
            value = jnp.sum(jnp.sqrt(jnp.abs(x - jnp.asarray([1.0, -2.0]))))  # at its kink
        return value, {t: value for t in TERMS}

    raw = {"x": jnp.asarray([1.0, -2.0])}
    optimiser = make_optimiser(OptimiserSpec())
    step = make_step(loss, optimiser, lambda key: jnp.zeros(()))
    state = optimiser.init(raw)
    new_raw, new_state, info = step(raw, state, jax.random.PRNGKey(0), 3)
    assert bool(info["skipped"])
    assert np.isfinite(float(info["cost"])) == (broken == "gradient")
    assert not np.isfinite(float(info["grad_norm"]))
    assert np.array_equal(np.asarray(new_raw["x"]), np.asarray(raw["x"]))
    for a, b in zip(leaves(new_state), leaves(state), strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    # The loop reports every skipped step and leaves the parameters where they were.
    tunable = Tunable(raw, ("x",), lambda r, v: (v, r), ("x",))
    result = tune(
        tunable,
        loss,
        lambda key: jnp.zeros(()),
        OptimiserSpec(steps=3, patience=100),
        key=jax.random.PRNGKey(0),
        vehicle=None,
    )
    assert [h["skipped"] for h in result.history] == [1.0, 1.0, 1.0]
    assert np.array_equal(np.asarray(result.raw["x"]), np.asarray(raw["x"]))


# ----------------------------------------------------------------------------- loop: resume


@pytest.fixture(scope="module")
def resume_setup():
    """A cheap stand-in for a closed-loop loss with the same ingredients: a nested raw pytree
    (a tuple, like the fuzzy centres), a fresh random batch per step from fold_in(key, step),
    Adam with a cosine schedule (its step count lives in the optimiser state), all cost
    terms. (The real loss is resumed end to end, after a SIGKILL, in tests/test_cli.py.)"""
    raw = {"pair": (jnp.asarray([0.3, -0.2]), jnp.asarray([1.0, 0.5, -0.5])), "gain": jnp.zeros(())}
    tunable = Tunable(raw, ("pair", "gain"), lambda r, v: (v, r), ("pair", "gain"))

    def loss(free, roads):
        a, b = free["pair"]
        pred = jnp.exp(free["gain"]) * jnp.tanh(roads[:, :2] @ a[:, None] + jnp.sum(b))
        residual = pred[:, 0] - roads[:, 2]
        value = jnp.mean(residual**2) + 0.01 * jnp.sum(b**2)
        terms = {t: jnp.zeros(()) for t in TERMS} | {"ride": jnp.mean(residual**2)}
        return value, terms

    def sample_roads(key):
        return jax.random.normal(key, (4, 3), jnp.float64)

    spec = OptimiserSpec(learning_rate=0.05, schedule="cosine", steps=6, patience=100)
    return None, tunable, loss, sample_roads, spec


def _run(setup, out_dir, **kw):
    vehicle, tunable, loss, sample_roads, spec = setup
    return tune(
        tunable,
        kw.pop("loss", loss),
        sample_roads,
        spec,
        key=jax.random.PRNGKey(42),
        vehicle=vehicle,
        out_dir=out_dir,
        label="flc",
        checkpoint_every=2,
        **kw,
    )


def _same_result(a, b):
    assert a.stopped == b.stopped
    assert [h["step"] for h in a.history] == [h["step"] for h in b.history]
    for field in ("cost", "grad_norm", "smoothed_cost", "skipped", "evaluations", *TERMS):
        # (NaN equals NaN here: lbfgs rows have no terms)
        np.testing.assert_array_equal(
            [h[field] for h in a.history], [h[field] for h in b.history], err_msg=field
        )
    for x, y in zip(leaves(a.raw), leaves(b.raw), strict=True):
        assert np.array_equal(np.asarray(x), np.asarray(y))
    for x, y in zip(leaves(a.params), leaves(b.params), strict=True):
        assert np.array_equal(np.asarray(x), np.asarray(y))


def test_resume_reproduces_uninterrupted_run(resume_setup, tmp_path):
    whole = _run(resume_setup, tmp_path / "whole")
    assert whole.stopped == "steps" and len(whole.history) == 6
    assert (tmp_path / "whole" / "flc.ckpt").exists()
    assert (tmp_path / "whole" / "flc_history.csv").read_text().count("\n") == 7

    first = _run(resume_setup, tmp_path / "split", stop_after=3)
    assert first.stopped == "stop_after" and len(first.history) == 3
    resumed = _run(resume_setup, tmp_path / "split", resume=True)
    _same_result(whole, resumed)
    assert not np.array_equal(  # it did move
        np.asarray(resumed.raw["gain"]), np.asarray(resume_setup[1].raw["gain"])
    )

    def must_not_run(free, roads):
        raise AssertionError("a finished run must not take another step")

    start = time.perf_counter()
    again = _run(resume_setup, tmp_path / "split", resume=True, loss=must_not_run)
    assert time.perf_counter() - start < 5.0
    _same_result(whole, again)


def test_lbfgs_resume_reproduces_uninterrupted_run(resume_setup, tmp_path):
    """The same for ``lbfgs``: its line-search state (the stored value and gradient, the
    curvature pairs) survives the checkpoint, its fixed batch is the same on resume, and a
    warm-up's two optimiser states survive too, either side of the switch."""
    vehicle, tunable, loss, sample_roads, _ = resume_setup
    for warmup in (0, 2):  # with a warm-up, killed before, at and after the switch
        spec = OptimiserSpec(name="lbfgs", steps=6, patience=100, warmup_steps=warmup)
        setup = (vehicle, tunable, loss, sample_roads, spec)
        whole = _run(setup, tmp_path / f"whole{warmup}")
        assert whole.stopped == "steps" and len(whole.history) == 6
        for stop in (1, 2, 3) if warmup else (3,):
            out = tmp_path / f"split{warmup}_{stop}"
            assert _run(setup, out, stop_after=stop).stopped == "stop_after"
            _same_result(whole, _run(setup, out, resume=True))


def test_resume_keeps_the_plateau_bookkeeping(tmp_path):
    """The plateau test compares with the best smoothed cost *that counted* (an improvement
    by min_delta), which is not the minimum of the history on a slow decline. A resumed run
    must restore it, or it stops (or not) at other steps than an uninterrupted one."""

    def loss(free, roads):
        value = 2.0 - jnp.sum(free["x"])  # a steady decline: 0.075 %/step < min_delta = 0.1 %
        return value, {t: jnp.zeros(()) for t in TERMS}

    tunable = Tunable({"x": jnp.zeros((1,))}, ("x",), lambda r, v: (v, r), ("x",))
    spec = OptimiserSpec(
        name="sgd", learning_rate=0.0015, steps=10, patience=2, min_delta=1e-3, smoothing=0.0
    )

    def run(out, **kw):
        return tune(
            tunable,
            loss,
            lambda key: jnp.zeros(()),
            spec,
            key=jax.random.PRNGKey(0),
            vehicle=None,
            out_dir=out,
            checkpoint_every=1,
            **kw,
        )

    whole = run(tmp_path / "whole")
    assert whole.stopped == "steps" and len(whole.history) == 10
    for stop in (1, 2, 3, 4):
        out = tmp_path / f"split{stop}"
        run(out, stop_after=stop)
        _same_result(whole, run(out, resume=True))


# ----------------------------------------------------------------------------- loop: L-BFGS


@pytest.mark.parametrize("warmup", [0, 3])
def test_lbfgs_minimises_one_fixed_batch_as_scipy_does(quarter, warmup):
    """``lbfgs`` minimises the cost on one fixed batch, ``fold_in(key, warmup_steps)``'s
    roads: its minimum is scipy's L-BFGS-B minimum of that batch's cost (an independent line
    search and two-loop recursion), and not the minimum of another batch (so a tuner that
    resampled its roads, or took another batch, would fail here). The line search never lets
    the cost rise by more than its approximate-Wolfe tolerance (optax's ``approx_dec_rtol``,
    1e-6 of the cost: at the minimum the steps differ in the last bits). With a warm-up, the
    first steps are those of adam alone (constant learning rate, the same clip), bit for
    bit, and the plateau test waits for L-BFGS."""
    from scipy.optimize import minimize

    model = quarter_car()
    tunable = passive_tunable(FAMILY_GROUPS["passive"])
    tunable = tunable._replace(raw=_f64(tunable.raw))
    loss = make_loss(model, passive(), tunable, quarter.vehicle, DT, quarter.cost)

    def sample_roads(key):
        return _iso(model, key, 1.0, 2)

    key = jax.random.PRNGKey(3)
    spec = OptimiserSpec(  # (patience 2 < the warm-up: the plateau test must wait)
        name="lbfgs", learning_rate=0.05, steps=40, patience=2, min_delta=0.0, warmup_steps=warmup
    )
    result = tune(tunable, loss, sample_roads, spec, key=key, vehicle=quarter.vehicle)
    assert result.stopped == "plateau" and not any(h["skipped"] for h in result.history)
    assert len(result.history) > warmup + 4
    costs = [h["cost"] for h in result.history][warmup:]
    assert all(b <= a * (1 + 1e-6) for a, b in zip(costs, costs[1:], strict=False)), costs
    assert costs[-1] < costs[0] * (0.99 if warmup == 0 else 1.0)  # (adam did some of it)
    # the plateau test waits for L-BFGS: no count during the warm-up
    assert [h["since_best"] for h in result.history[: warmup + 1]] == [0] * (warmup + 1)
    # the line search keeps no terms; the warm-up's adam steps do
    assert all(np.isnan(result.history[warmup][t]) for t in TERMS)
    if warmup:
        adam = OptimiserSpec(learning_rate=0.05, steps=warmup, patience=100)
        progress = io.StringIO()
        with contextlib.redirect_stderr(progress):  # the progress line follows sys.stderr
            alone = tune(tunable, loss, sample_roads, adam, key=key, vehicle=quarter.vehicle)
        assert f"{warmup:>4}/{warmup} cost" in progress.getvalue()
        for a, b in zip(alone.history, result.history[:warmup], strict=True):
            assert [a[k] for k in ("cost", "grad_norm", *TERMS)] == [
                b[k] for k in ("cost", "grad_norm", *TERMS)
            ]

    names = sorted(tunable.free)

    def scipy_minimum(index):
        roads = sample_roads(threefry.fold_in(key, index))
        vg = jax.jit(jax.value_and_grad(lambda x: loss(dict(zip(names, x, strict=True)), roads)[0]))
        res = minimize(
            lambda x: tuple(np.asarray(v, np.float64) for v in vg(jnp.asarray(x))),
            np.zeros(len(names)),
            jac=True,
            method="L-BFGS-B",
            options={"gtol": 1e-12, "ftol": 1e-15, "maxiter": 200},
        )
        return res.x, res.fun

    tuned = np.asarray([float(result.raw[n]) for n in names])
    x_fixed, f_fixed = scipy_minimum(warmup)
    x_other, _ = scipy_minimum(warmup + 1)
    np.testing.assert_allclose(tuned, x_fixed, rtol=0, atol=1e-4)
    assert np.max(np.abs(x_other - x_fixed)) > 1e-2  # another batch's minimum is elsewhere
    fixed_roads = sample_roads(threefry.fold_in(key, warmup))
    final = float(loss({n: result.raw[n] for n in names}, fixed_roads)[0])
    assert final == pytest.approx(f_fixed, rel=1e-9)


def test_lbfgs_counts_every_evaluation_and_finds_the_rosenbrock_minimum():
    """``info["evaluations"]`` adds up to the closed-loop evaluations the step really ran
    (counted by a host callback inside the loss), and L-BFGS reaches Rosenbrock's minimum
    (1, 1), a closed form, from (-1.2, 1)."""
    calls = [0]

    def count():
        calls[0] += 1

    def loss(free, roads):
        x, y = free["x"][0], free["x"][1]
        jax.debug.callback(count)
        value = (1.0 - x) ** 2 + 100.0 * (y - x**2) ** 2
        return value, {t: value for t in TERMS}

    tunable = Tunable({"x": jnp.asarray([-1.2, 1.0])}, ("x",), lambda r, v: (v, r), ("x",))
    spec = OptimiserSpec(name="lbfgs", steps=200, patience=3, min_delta=0.0)
    result = tune(
        tunable, loss, lambda key: jnp.zeros(()), spec, key=jax.random.PRNGKey(0), vehicle=None
    )
    np.testing.assert_allclose(np.asarray(result.raw["x"]), [1.0, 1.0], atol=1e-6)
    evaluations = [h["evaluations"] for h in result.history]
    assert sum(evaluations) == calls[0]
    assert evaluations[0] >= 2 and min(evaluations) >= 1  # the fresh start, then the trials
    assert len(result.history) < 100  # quasi-Newton: tens of steps, not thousands


def test_lbfgs_step_skips_a_non_finite_loss_and_tune_stops():
    """A NaN cost at the step's start: no line search runs (one evaluation, the fresh
    start's, counted by a host callback), parameters and state stay, and ``tune`` stops
    (``non_finite``): on its one fixed batch every later step would skip again."""
    calls = [0]

    def count():
        calls[0] += 1

    def loss(free, roads):
        jax.debug.callback(count)
        value = jnp.sum(free["x"] ** 2) * jnp.nan
        return value, {t: value for t in TERMS}

    raw = {"x": jnp.asarray([1.0, -2.0])}
    optimiser = make_optimiser(OptimiserSpec(name="lbfgs"))
    step = make_lbfgs_step(loss, optimiser, lambda key: jnp.zeros(()))
    state = init_state(optimiser, raw)
    new_raw, new_state, info = step(raw, state, jax.random.PRNGKey(0), 0)
    jax.effects_barrier()
    assert bool(info["skipped"]) and int(info["evaluations"]) == 1 == calls[0]
    for a, b in zip(leaves((new_raw, new_state)), leaves((raw, state)), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    tunable = Tunable(raw, ("x",), lambda r, v: (v, r), ("x",))
    for warmup in (0, 2):  # the warm-up's adam steps skip and go on; L-BFGS's first stops
        spec = OptimiserSpec(name="lbfgs", steps=20, patience=100, warmup_steps=warmup)
        result = tune(
            tunable, loss, lambda key: jnp.zeros(()), spec, key=jax.random.PRNGKey(0), vehicle=None
        )
        assert result.stopped == "non_finite" and len(result.history) == warmup + 1
        np.testing.assert_array_equal(np.asarray(result.raw["x"]), np.asarray(raw["x"]))


def test_lbfgs_never_takes_a_non_finite_point():
    """A cost finite only at the start: every trial of the line search is NaN. optax's
    line search then stays where it was (its 20 trials counted); whatever it ends on, the
    step's parameters and stored cost stay finite, and ``tune`` ends on the plateau."""

    def loss(free, roads):
        x = free["x"]
        value = jnp.where(jnp.all(x == 0.0), jnp.sum((x - 3.0) ** 2), jnp.nan)
        return value, {t: value for t in TERMS}

    raw = {"x": jnp.zeros(2)}
    optimiser = make_optimiser(OptimiserSpec(name="lbfgs"))
    step = make_lbfgs_step(loss, optimiser, lambda key: jnp.zeros(()))
    new_raw, new_state, info = step(raw, init_state(optimiser, raw), jax.random.PRNGKey(0), 0)
    assert np.all(np.isfinite(np.asarray(new_raw["x"])))
    assert np.isfinite(float(optax.tree.get(new_state, "value")))
    assert int(info["evaluations"]) == 21  # the fresh start and 20 NaN trials
    tunable = Tunable(raw, ("x",), lambda r, v: (v, r), ("x",))
    spec = OptimiserSpec(name="lbfgs", steps=20, patience=3)
    result = tune(
        tunable, loss, lambda key: jnp.zeros(()), spec, key=jax.random.PRNGKey(0), vehicle=None
    )
    assert result.stopped == "plateau"
    assert np.all(np.isfinite(np.asarray(result.raw["x"])))


def test_lbfgs_state_keeps_its_types_so_the_step_compiles_once():
    """``optax.lbfgs``'s own init holds weak-typed scalars that its update does not return;
    :func:`init_state` makes them strong, so the step's output state has its input's
    abstract values (else ``tune`` would compile the step twice). Float32 parameters stay
    float32 (and the loss sees float32) where x64 is on and optax's line search is float64."""

    def loss(free, roads):
        value = jnp.sum((free["x"] - 1.0) ** 2)
        return value, {t: value for t in TERMS}

    # float32 parameters where x64 is on (as here): optax's line search works in float64
    raw = {"x": jnp.asarray([0.0, 3.0], jnp.float32)}
    optimiser = make_optimiser(OptimiserSpec(name="lbfgs"))
    assert any(getattr(x, "weak_type", False) for x in leaves(optimiser.init(raw)))
    state = init_state(optimiser, raw)
    step = make_lbfgs_step(loss, optimiser, lambda key: jnp.zeros(()))
    new_raw, new_state, _ = step(raw, state, jax.random.PRNGKey(0), 0)
    assert new_raw["x"].dtype == jnp.float32
    assert float(loss(new_raw, None)[0]) < float(loss(raw, None)[0])

    def avals(tree):
        return [jax.typeof(x) for x in leaves(tree)]

    assert avals(new_state) == avals(state)
    assert [a.weak_type for a in avals(state)] == [False] * len(avals(state))
    for index in (1, 2):
        new_raw, new_state, _ = step(new_raw, new_state, jax.random.PRNGKey(0), index)
    assert step._cache_size() == 1  # one compile for three steps
    # the warm-up's stepper: both optimisers' states keep their types across its switch
    stepper = make_stepper(
        loss, OptimiserSpec(name="lbfgs", warmup_steps=1), lambda key: jnp.zeros(())
    )
    state = stepper.init(raw)
    new_raw, new_state, _ = stepper.step(raw, state, jax.random.PRNGKey(0), 0)
    new_raw, new_state, _ = stepper.step(new_raw, new_state, jax.random.PRNGKey(0), 1)
    assert avals(new_state) == avals(state) and avals(new_raw) == avals(raw)


def test_optimiser_refuses_bad_settings_by_name():
    with pytest.raises(ValueError, match="schedule 'cosine': lbfgs takes none.*'constant'"):
        make_optimiser(OptimiserSpec(name="lbfgs", schedule="cosine"))
    with pytest.raises(ValueError, match="optimiser 'bfgs' is not one of adam, .*lbfgs"):
        make_optimiser(OptimiserSpec(name="bfgs"))
    with pytest.raises(ValueError, match="warmup_steps=5: only lbfgs has a warm-up"):
        make_optimiser(OptimiserSpec(warmup_steps=5))
    for field, value in (
        ("clip_norm", None),
        ("clip_norm", 0.0),
        ("clip_norm", True),
        ("learning_rate", -0.1),
        ("learning_rate", float("nan")),
        ("learning_rate", "0.05"),
    ):
        with pytest.raises(ValueError, match=rf"{field}={value!r}: allowed is .*number > 0"):
            make_optimiser(OptimiserSpec(**{field: value}))
    # numbers of any kind pass, and an optax schedule as the learning rate
    for value in (np.float32(0.05), jnp.asarray(0.05), 1):
        make_optimiser(OptimiserSpec(learning_rate=value, clip_norm=value))
    make_optimiser(OptimiserSpec(learning_rate=optax.constant_schedule(0.05)))
    assert OptimiserSpec(name="lbfgs").plateau_smoothing == 0.0
    assert OptimiserSpec().plateau_smoothing == 0.9


# ----------------------------------------------------------------------------- loop: plateau


def test_plateau_stops_early(quarter):
    tunable = passive_tunable(())  # nothing free: the loss is constant on fixed roads
    loss = make_loss(quarter.model, passive(), tunable, quarter.vehicle, DT, quarter.cost)
    roads = quarter.roads
    result = tune(
        tunable,
        loss,
        lambda key: roads,
        OptimiserSpec(steps=50, patience=2),
        key=jax.random.PRNGKey(0),
        vehicle=quarter.vehicle,
    )
    assert result.stopped == "plateau"
    assert len(result.history) == 3  # best at step 0, then 2 steps without improvement
    assert len({h["cost"] for h in result.history}) == 1
    assert result.history[0]["cost"] == pytest.approx(2.5, rel=1e-12)


# ----------------------------------------------------------------------------- held-out improvement


HELD_OUT_STEPS = 20


@pytest.fixture(scope="module")
def held_out_bench():
    """Training roads from fold_in(PRNGKey(0), step); references from PRNGKey(7); the 8
    held-out roads from PRNGKey(999): three disjoint streams."""
    model = front_axle()
    bench = _bench(model, key=7, duration=1.5, n_roads=8, skip=0.5)
    held_out = _iso(model, jax.random.PRNGKey(999), 1.5, 8)
    t = road_lib.time_grid(1.5, DT, dtype=jnp.float64)

    def sample_roads(key):
        return road_lib.iso8608_batch(
            key,
            t,
            4,
            road_class="C",
            speed=20.0,
            n_wheels=2,
            tracks="correlated",
            correlation=0.5,
        )

    return bench, held_out, sample_roads


@pytest.mark.parametrize(
    "family, min_gain",
    [("fuzzy", 0.03), ("passive", 0.003)],  # relative decrease of the held-out mean cost
)
def test_tuning_improves_held_out_cost(held_out_bench, family, min_gain):
    """20 Adam steps (lr 0.05, batch 4, 1.5 s roads) lower the mean cost of 8 held-out roads.
    Measured (3 training seeds): fuzzy 2.43 -> 2.23-2.25 (-8 %), passive 2.224 -> 2.200-2.206
    (-0.8 to -1.1 %): a tuned passive suspension is close to the seed on class C roads."""
    bench, held_out, sample_roads = held_out_bench
    params, controller = {
        "fuzzy": (thesis_params(dtype=jnp.float64), fuzzy_controller()),
        "passive": ((), passive()),
    }[family]
    tunable = make_tunable({"type": family}, params, bench.model, FAMILY_GROUPS[family])
    tunable = tunable._replace(raw=_f64(tunable.raw))
    loss = make_loss(bench.model, controller, tunable, bench.vehicle, DT, bench.cost)
    held_out_cost = jax.jit(lambda raw: loss(raw, held_out)[0])
    before = float(held_out_cost(tunable.raw))
    result = tune(
        tunable,
        loss,
        sample_roads,
        OptimiserSpec(learning_rate=0.05, steps=HELD_OUT_STEPS, patience=1000),
        key=jax.random.PRNGKey(0),
        vehicle=bench.vehicle,
    )
    assert len(result.history) == HELD_OUT_STEPS and not any(h["skipped"] for h in result.history)
    after = float(held_out_cost({k: result.raw[k] for k in tunable.free}))
    assert after < before * (1.0 - min_gain), (before, after)
