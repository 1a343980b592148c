"""Metrics: names, hand-made signals with known answers, real simulations, gradients."""

import functools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from suspjax.controllers.passive import passive
from suspjax.controllers.skyhook import SkyhookParams, skyhook
from suspjax.iso2631 import wk_gain
from suspjax.metrics import (
    METRIC_KINDS,
    METRICS,
    compute_metrics,
    metric_names,
    metrics_batch,
    metrics_table_markdown,
    safe_rms,
    to_python,
)
from suspjax.models import front_axle, quarter_car
from suspjax.rollout import SimResult, simulate

DT = 1e-3
N = 2000  # synthetic signals: 2 s
T = np.arange(N) * DT
QC = quarter_car()
FA = front_axle()
QC_PARAMS = QC.default_params()
FA_PARAMS = FA.default_params()

QC_NAMES = [
    "rms_body_acc",
    "rms_body_acc_wk",
    "peak_body_acc",
    "rms_susp_travel",
    "max_susp_travel",
    "time_over_travel_limit",
    "rms_tire_load_ratio",
    "liftoff_time",
    "rms_force",
    "peak_force",
    "mean_power",
]
STEP_NAMES = ["settling_time", "overshoot"]


def fa_names(step_like):
    names = []
    for name in QC_NAMES + (STEP_NAMES if step_like else []):
        names += [f"{name}_left", f"{name}_right"]
        if name == "liftoff_time":
            names += ["rms_roll", "rms_roll_rate"]
    return names


def fake_result(model, n=N, **signals):
    """A SimResult with the given per-corner signals (n, n_corners) and zeros elsewhere."""
    nc = model.n_corners
    keys = (
        "body_displacement",
        "body_velocity",
        "body_acc",
        "wheel_displacement",
        "susp_deflection",
        "susp_velocity",
        "tire_deflection",
        "tire_load",
        "force",
        "road",
    )
    outputs = {k: jnp.zeros((n, nc)) for k in keys}
    if model.name == "front_axle":
        outputs.update(heave=jnp.zeros(n), heave_acc=jnp.zeros(n))
        outputs.update(roll=jnp.zeros(n), roll_rate=jnp.zeros(n))
    for k, v in signals.items():
        v = jnp.asarray(v, dtype=jnp.float64)
        outputs[k] = v if k in ("roll", "roll_rate") else jnp.reshape(v, (n, -1))
    return SimResult(
        jnp.arange(n) * DT, outputs, jnp.zeros(model.n_state), jnp.asarray(False), jnp.asarray(n)
    )


@pytest.fixture(scope="module")
def qc_metrics():
    return jax.jit(functools.partial(compute_metrics, model=QC, dt=DT, step_like=True))


@pytest.fixture(scope="module")
def fa_metrics():
    return jax.jit(functools.partial(compute_metrics, model=FA, dt=DT, step_like=True))


def numpy_step_metrics(z, road, dt=DT):
    """Direct numpy (loop) transcription of the settling-time / overshoot definitions."""
    z, road = np.asarray(z), np.asarray(road)
    scale = np.max(np.abs(road))
    onset = next((k for k in range(len(road)) if np.any(road[k] != road[0])), 0)
    settling, overshoot = [], []
    for c in range(road.shape[1]):
        ref = road[-1, c]
        outside = [k for k in range(len(z)) if abs(z[k, c] - ref) > 0.02 * scale]
        settling.append(max(outside[-1] - onset, 0) * dt if outside else 0.0)
        if abs(ref) > 0.02 * scale:
            overshoot.append(100 * max(np.max(np.sign(ref) * (z[:, c] - ref)), 0) / abs(ref))
        else:
            overshoot.append(0.0)
    return settling, overshoot


# ---------------------------------------------------------------------------------------
# the table and the names


def test_metric_table():
    assert list(METRICS) == [
        "rms_body_acc",
        "rms_body_acc_wk",
        "peak_body_acc",
        "rms_susp_travel",
        "max_susp_travel",
        "time_over_travel_limit",
        "rms_tire_load_ratio",
        "liftoff_time",
        "rms_roll",
        "rms_roll_rate",
        "rms_pitch",
        "rms_pitch_rate",
        "rms_pitch_acc",
        "rms_force",
        "peak_force",
        "mean_power",
        "settling_time",
        "overshoot",
    ]
    units = {k: v.unit for k, v in METRICS.items()}
    assert units["rms_body_acc_wk"] == "m/s^2" and units["rms_susp_travel"] == "m"
    assert units["time_over_travel_limit"] == "s" and units["rms_tire_load_ratio"] == "-"
    assert units["rms_roll"] == "rad" and units["rms_roll_rate"] == "rad/s"
    assert units["rms_force"] == "N" and units["mean_power"] == "W"
    assert units["settling_time"] == "s" and units["overshoot"] == "%"
    assert not METRICS["rms_roll"].per_corner and not METRICS["rms_roll_rate"].per_corner
    assert all(v.kind in METRIC_KINDS for v in METRICS.values())
    for name in ("rms_body_acc_wk", "rms_tire_load_ratio", "rms_susp_travel", "rms_force"):
        assert METRICS[name].differentiable
    assert METRICS["mean_power"].differentiable
    table = metrics_table_markdown()
    assert table.startswith("| Metric | Unit |")
    for name in METRICS:
        assert f"`{name}`" in table
    rows = [line for line in table.splitlines() if line.startswith("|")]
    assert len(rows) == len(METRICS) + 2
    assert all(line.count(" | ") == 5 for line in rows[2:])  # a | in a definition is escaped


def test_metric_names():
    assert metric_names(QC) == QC_NAMES
    assert metric_names(QC, step_like=True) == QC_NAMES + STEP_NAMES
    assert metric_names(FA) == fa_names(False)
    assert metric_names(FA, step_like=True) == fa_names(True)


def test_skip_validation():
    result = fake_result(QC)
    for skip in (-0.1, N * DT, 5.0):
        with pytest.raises(ValueError, match="skip"):
            compute_metrics(result, model=QC, vehicle=QC_PARAMS, dt=DT, skip=skip)


# ---------------------------------------------------------------------------------------
# hand-made signals with known answers


def test_rms_and_peaks_of_sines(qc_metrics):
    static = float(QC.static_tire_load(QC_PARAMS)[0])
    sine = np.sin(2 * np.pi * 2.0 * T)  # 4 whole periods; sample 125 is a crest
    result = fake_result(
        QC,
        body_acc=3.0 * sine,
        susp_deflection=0.05 * sine,
        tire_load=0.3 * static * sine,
        force=-400.0 * sine,
    )
    m = qc_metrics(result, vehicle=QC_PARAMS)
    np.testing.assert_allclose(m["rms_body_acc"], 3.0 / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(m["peak_body_acc"], 3.0, rtol=1e-12)
    np.testing.assert_allclose(m["rms_susp_travel"], 0.05 / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(m["max_susp_travel"], 0.05, rtol=1e-12)
    np.testing.assert_allclose(m["rms_tire_load_ratio"], 0.3 / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(m["rms_force"], 400.0 / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(m["peak_force"], 400.0, rtol=1e-12)
    assert m["time_over_travel_limit"] == 0.0 and m["liftoff_time"] == 0.0
    assert m["mean_power"] == 0.0  # no suspension velocity


def test_wk_weighted_rms_and_skip():
    n = 6000
    t = np.arange(n) * DT
    acc = 2.0 * np.sin(2 * np.pi * 6.0 * t)  # whole periods in the 3 s tail
    result = fake_result(QC, n=n, body_acc=acc, susp_deflection=0.01 * t)
    m = compute_metrics(result, model=QC, vehicle=QC_PARAMS, dt=DT, skip=3.0)
    np.testing.assert_allclose(m["rms_body_acc"], 2.0 / math.sqrt(2), rtol=1e-9)
    np.testing.assert_allclose(m["rms_body_acc_wk"], 2.0 / math.sqrt(2) * wk_gain(6.0), rtol=1e-3)
    # skip leaves out the first 3000 samples of every statistic
    tail = 0.01 * t[3000:]
    np.testing.assert_allclose(m["rms_susp_travel"], np.sqrt(np.mean(tail**2)), rtol=1e-12)
    np.testing.assert_allclose(m["max_susp_travel"], tail[-1], rtol=1e-12)


def test_time_over_travel_limit(qc_metrics, fa_metrics):
    defl = 0.2 * np.sin(2 * np.pi * T)  # |sin| > 1/2 for 2/3 of the time
    m = qc_metrics(fake_result(QC, susp_deflection=defl), vehicle=QC_PARAMS, travel_limit=0.1)
    expected = np.sum(np.abs(defl) > 0.1) * DT
    assert abs(expected - 4.0 / 3.0) < 3 * DT
    np.testing.assert_allclose(m["time_over_travel_limit"], expected, rtol=1e-12)
    # one limit per corner on the front axle
    both = np.stack([defl, defl], axis=1)
    m = fa_metrics(
        fake_result(FA, susp_deflection=both),
        vehicle=FA_PARAMS,
        travel_limit=jnp.array([0.1, 0.15]),
    )
    np.testing.assert_allclose(m["time_over_travel_limit_left"], expected, rtol=1e-12)
    np.testing.assert_allclose(
        m["time_over_travel_limit_right"], np.sum(np.abs(defl) > 0.15) * DT, rtol=1e-12
    )


def test_liftoff_time(qc_metrics):
    static = float(QC.static_tire_load(QC_PARAMS)[0])
    total = np.full(N, static)
    total[100:200] = -50.0  # the linear tire in tension: lifted off
    total[300:310] = 5.0  # below ln 2 * 10 N = 6.93 N: the smoothed tire's zero
    total[400:410] = 8.0  # above it: still in contact
    m = qc_metrics(fake_result(QC, tire_load=total - static), vehicle=QC_PARAMS)
    np.testing.assert_allclose(m["liftoff_time"], 110 * DT, rtol=1e-12)
    ratio = (total - static) / static
    np.testing.assert_allclose(m["rms_tire_load_ratio"], np.sqrt(np.mean(ratio**2)), rtol=1e-12)


def test_mean_power_counts_supplied_power_only(qc_metrics):
    w = 2 * np.pi * 2.0
    force, vel = 300.0 * np.sin(w * T), 0.2 * np.cos(w * T)
    m = qc_metrics(fake_result(QC, force=force, susp_velocity=vel), vehicle=QC_PARAMS)
    expected = np.mean(np.maximum(force * vel, 0.0))
    np.testing.assert_allclose(m["mean_power"], expected, rtol=1e-12)
    np.testing.assert_allclose(m["mean_power"], 300 * 0.2 / (2 * np.pi), rtol=1e-3)
    # in phase: the actuator always supplies power, mean u v = F V / 2
    m = qc_metrics(
        fake_result(QC, force=force, susp_velocity=0.2 * np.sin(w * T)), vehicle=QC_PARAMS
    )
    np.testing.assert_allclose(m["mean_power"], 30.0, rtol=1e-12)
    # a pure damper (u = -c v) only absorbs: nothing supplied, no regeneration credited
    m = qc_metrics(fake_result(QC, force=-force, susp_velocity=force / 1500), vehicle=QC_PARAMS)
    assert m["mean_power"] == 0.0


def damped_step(t, t0, height, zeta=0.4, wn=2 * np.pi * 2.0):
    tau = np.maximum(t - t0, 0.0)
    wd = wn * np.sqrt(1 - zeta**2)
    shape = 1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau) + zeta * wn / wd * np.sin(wd * tau))
    return height * np.where(t >= t0, shape, 0.0)


@pytest.mark.parametrize("height", [0.035, -0.02])
def test_settling_and_overshoot_of_damped_response(qc_metrics, height):
    t0, zeta = 0.1, 0.4
    road = np.where(T >= t0, height, 0.0)
    z = damped_step(T, t0, height, zeta)
    m = qc_metrics(fake_result(QC, body_displacement=z, road=road), vehicle=QC_PARAMS)
    settling, overshoot = numpy_step_metrics(z[:, None], road[:, None])
    np.testing.assert_allclose(m["settling_time"], settling[0], rtol=1e-12)
    np.testing.assert_allclose(m["overshoot"], overshoot[0], rtol=1e-10)
    # against the textbook second-order values
    np.testing.assert_allclose(
        m["overshoot"], 100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)), rtol=1e-3
    )
    assert 0.5 < float(m["settling_time"]) < 4.0 / (zeta * 2 * np.pi * 2.0) + 0.1


def test_settling_zero_when_never_outside(qc_metrics):
    road = np.where(T >= 0.5, 0.03, 0.0)
    m = qc_metrics(fake_result(QC, body_displacement=road, road=road), vehicle=QC_PARAMS)
    assert m["settling_time"] == 0.0 and m["overshoot"] == 0.0
    # a flat road and a body at rest: nothing to settle, no NaN
    m = qc_metrics(fake_result(QC), vehicle=QC_PARAMS)
    assert m["settling_time"] == 0.0 and m["overshoot"] == 0.0


def test_one_sided_step_on_front_axle(fa_metrics):
    t0, h = 0.2, 0.03
    road = np.stack([np.where(T >= t0, h, 0.0), np.zeros(N)], axis=1)
    tau = np.maximum(T - t0, 0.0)
    right = 0.2 * h * np.exp(-3 * tau) * np.sin(2 * np.pi * 1.5 * tau)  # roll coupling
    z = np.stack([damped_step(T, t0, h), right], axis=1)
    roll = 0.01 * np.sin(2 * np.pi * T)
    m = fa_metrics(
        fake_result(FA, body_displacement=z, road=road, roll=roll, roll_rate=2 * roll),
        vehicle=FA_PARAMS,
    )
    settling, overshoot = numpy_step_metrics(z, road)
    np.testing.assert_allclose([m["settling_time_left"], m["settling_time_right"]], settling)
    np.testing.assert_allclose(m["overshoot_left"], overshoot[0], rtol=1e-10)
    assert float(m["settling_time_right"]) > 0.1
    assert m["overshoot_right"] == 0.0  # not applicable: the reference (0) is negligible
    np.testing.assert_allclose(m["rms_roll"], 0.01 / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(m["rms_roll_rate"], 0.02 / math.sqrt(2), rtol=1e-12)


def test_batch_and_to_python(qc_metrics):
    sine = np.sin(2 * np.pi * 2.0 * T)
    results = [fake_result(QC, body_acc=a * sine, road=np.where(T > 1, 0.01, 0.0)) for a in (1, 2)]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *results)
    batch = jax.jit(functools.partial(metrics_batch, model=QC, dt=DT, step_like=True))(
        stacked, vehicle=QC_PARAMS
    )
    assert set(batch) == set(QC_NAMES + STEP_NAMES)
    for i, result in enumerate(results):
        single = qc_metrics(result, vehicle=QC_PARAMS)
        for name in single:
            np.testing.assert_allclose(batch[name][i], single[name], rtol=1e-12, atol=1e-15)
    plain = to_python(qc_metrics(results[0], vehicle=QC_PARAMS))
    assert all(type(v) is float for v in plain.values())
    assert json.loads(json.dumps(plain)) == plain
    listed = to_python(batch)
    assert listed["rms_body_acc"] == pytest.approx([1 / math.sqrt(2), 2 / math.sqrt(2)])


# ---------------------------------------------------------------------------------------
# real simulations


def step_road(model, n=500, t0=0.05, heights=None):
    heights = np.full(model.n_corners, 0.02) if heights is None else np.asarray(heights)
    t = np.arange(2 * n + 1) * DT / 2
    return jnp.asarray(np.where(t[:, None] >= t0, heights[None, :], 0.0))


@pytest.mark.parametrize(
    "model, heights, names",
    [(QC, [0.02], QC_NAMES + STEP_NAMES), (FA, [0.02, 0.0], fa_names(True))],
    ids=["quarter_car", "front_axle"],
)
def test_names_and_values_on_a_real_simulation(model, heights, names):
    params = model.default_params()

    @jax.jit
    def run(road):
        result = simulate(model, params, passive(), (), road, DT)
        return result, compute_metrics(result, model=model, vehicle=params, dt=DT, step_like=True)

    result, m = run(step_road(model, heights=heights))
    # jit returns dicts with sorted keys; the eager order is metric_names' order
    assert sorted(m) == sorted(names) and names == metric_names(model, step_like=True)
    assert not bool(result.diverged)
    assert all(np.isfinite(float(v)) for v in m.values())
    suffixes = [f"_{c}" if c else "" for c in model.corner_names]
    for s in suffixes:
        assert m["rms_force" + s] == 0.0 and m["mean_power" + s] == 0.0
        assert m["peak_force" + s] == 0.0
    out = result.outputs
    settling, overshoot = numpy_step_metrics(out["body_displacement"], out["road"])
    for i, s in enumerate(suffixes):
        np.testing.assert_allclose(m["settling_time" + s], settling[i], rtol=1e-12)
        np.testing.assert_allclose(m["overshoot" + s], overshoot[i], rtol=1e-10, atol=1e-12)
        acc = np.asarray(out["body_acc"][:, i])
        np.testing.assert_allclose(m["rms_body_acc" + s], np.sqrt(np.mean(acc**2)), rtol=1e-12)
    assert float(m["rms_body_acc_wk" + suffixes[0]]) > 0.0
    if model.name == "front_axle":
        assert m["overshoot_right"] == 0.0  # unstepped side: not applicable
        assert float(m["rms_roll"]) > 0.0 and float(m["rms_roll_rate"]) > 0.0


COST_METRICS = (
    "rms_body_acc_wk",
    "rms_tire_load_ratio",
    "rms_susp_travel",
    "rms_force",
    "mean_power",
)


def test_gradients_finite_at_zero_signals():
    def cost(outputs):
        result = fake_result(QC)._replace(outputs=outputs)
        m = compute_metrics(result, model=QC, vehicle=QC_PARAMS, dt=DT)
        return sum(m[name] for name in COST_METRICS)

    grads = jax.jit(jax.grad(cost))(fake_result(QC).outputs)
    for name, g in grads.items():
        assert np.all(np.isfinite(np.asarray(g))), name
    assert float(jax.grad(lambda x: safe_rms(x))(jnp.zeros(5)).sum()) == 0.0


def test_gradients_through_a_simulation_at_zero_force():
    road = step_road(QC)

    def metrics_of(c_sky):
        result = simulate(QC, QC_PARAMS, skyhook(), SkyhookParams(c_sky), road, DT)
        return compute_metrics(result, model=QC, vehicle=QC_PARAMS, dt=DT)

    @jax.jit
    def cost(c_sky):
        m = metrics_of(c_sky)
        return jnp.stack([m[name] for name in COST_METRICS])

    jac = jax.jit(jax.jacrev(cost))
    at_zero = np.asarray(jac(jnp.asarray(0.0)))  # passive force: u = 0 everywhere
    assert np.all(np.isfinite(at_zero))
    assert at_zero[0] != 0.0  # the comfort metric does respond to the skyhook gain
    # and the gradient is right where the force is not zero
    c, eps = 800.0, 1e-3
    g = np.asarray(jac(jnp.asarray(c)))
    fd = (np.asarray(cost(jnp.asarray(c + eps))) - np.asarray(cost(jnp.asarray(c - eps)))) / (
        2 * eps
    )
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-12)


def test_float32_simulation_metrics():
    road = step_road(QC).astype(jnp.float32)
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), QC_PARAMS)

    @jax.jit
    def run(road):
        result = simulate(QC, params, passive(), (), road, DT)
        return compute_metrics(result, model=QC, vehicle=params, dt=DT, step_like=True)

    m32 = run(road)
    m64 = run(road.astype(jnp.float64))
    for name, value in m32.items():
        assert value.dtype == jnp.float32, name
        np.testing.assert_allclose(value, m64[name], rtol=2e-3, atol=1e-6, err_msg=name)
