"""The closed loop (RK4, zero-order hold, ``lax.scan``, ``vmap``) against references written here.

The right-hand sides of SPEC §3.1 / §3.2 are written again below in plain numpy (not taken
from suspjax) and integrated by ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-11,
atol 1e-13), on hand-built smooth roads: raised-cosine ramps, half-cosine bumps, sines.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from suspjax.controllers.passive import passive
from suspjax.controllers.skyhook import SkyhookParams, skyhook
from suspjax.models.front_axle import FrontAxleParams, front_axle
from suspjax.models.quarter_car import QuarterCarParams, quarter_car
from suspjax.rollout import DIVERGENCE_THRESHOLD, simulate, simulate_batch

DT = 1e-3
N_STEPS = 1500  # 1.5 s, one shape for most runs here (one compile per model and controller)
RTOL, ATOL = 1e-11, 1e-13  # solve_ivp

# ------------------------------------------------------------------------- roads


def ramp(t, height, t0, length):
    """Raised-cosine step from 0 to ``height`` over ``[t0, t0 + length]``."""
    s = np.clip((t - t0) / length, 0.0, 1.0)
    return height * 0.5 * (1.0 - np.cos(np.pi * s))


def bump(t, height, t0, length):
    """Half-cosine (1 - cos) bump of ``height`` over ``[t0, t0 + length]``, 0 elsewhere."""
    inside = (t >= t0) & (t <= t0 + length)
    return np.where(inside, height * 0.5 * (1.0 - np.cos(2.0 * np.pi * (t - t0) / length)), 0.0)


def sine(t, amplitude, freq, phase=0.0):
    return amplitude * (np.sin(2.0 * np.pi * freq * t + phase) - np.sin(phase))


# name -> (per-corner road function of t, breakpoints where it is only C^1)
QC_ROADS = {
    "bump": (lambda t: [bump(t, 0.03, 0.1, 0.25)], (0.1, 0.35)),
    "step": (lambda t: [ramp(t, 0.035, 0.1, 0.1)], (0.1, 0.2)),
    "sine": (lambda t: [sine(t, 0.01, 3.0)], ()),
}
FA_ROADS = {
    "same_bump": (lambda t: [bump(t, 0.05, 0.1, 0.3)] * 2, (0.1, 0.4)),
    "one_sided": (lambda t: [bump(t, 0.08, 0.1, 0.3), 0.0 * t], (0.1, 0.4)),
    "sine": (lambda t: [sine(t, 0.02, 2.0), sine(t, 0.02, 2.0, np.pi / 2)], ()),
}


def road_array(fn, n_steps, dt, dtype=jnp.float64):
    """``(2 n_steps + 1, n_corners)`` road samples every ``dt / 2``."""
    t = np.arange(2 * n_steps + 1) * (dt / 2)
    cols = [np.broadcast_to(np.asarray(c, float), t.shape) for c in fn(t)]
    return jnp.asarray(np.stack(cols, axis=1), dtype=dtype)


# ------------------------------------------------------------- reference equations


def qc_rhs(p, road_fn, force):
    """SPEC §3.1 in numpy: ``y = [z_s, z_u, z_s', z_u']``; ``force`` a constant (N)."""
    ms, mu, ks, cs, kt = (
        p.sprung_mass,
        p.unsprung_mass,
        p.spring_stiffness,
        p.damping,
        p.tire_stiffness,
    )

    def rhs(t, y):
        zs, zu, vs, vu = y
        zr = road_fn(t)[0]
        f_susp = -ks * (zs - zu) - cs * (vs - vu) + force[0]
        return [vs, vu, f_susp / ms, (-f_susp - kt * (zu - zr)) / mu]

    return rhs


def qc_corner_velocity(p, y):
    return np.array([y[2]])


def fa_rhs(p, road_fn, force, linear):
    """SPEC §3.2 in numpy: ``y = [z, phi, z_ul, z_ur, z', phi', z_ul', z_ur']``."""
    a, b = p.half_track_left, p.half_track_right

    def rhs(t, y):
        z, phi, zul, zur, vz, vphi, vul, vur = y
        s, c = (phi, 1.0) if linear else (np.sin(phi), np.cos(phi))
        zsl, zsr = z + a * s, z - b * s
        vsl, vsr = vz + a * c * vphi, vz - b * c * vphi
        fl = -p.spring_stiffness_left * (zsl - zul) - p.damping_left * (vsl - vul) + force[0]
        fr = -p.spring_stiffness_right * (zsr - zur) - p.damping_right * (vsr - vur) + force[1]
        zrl, zrr = road_fn(t)
        return [
            vz,
            vphi,
            vul,
            vur,
            (fl + fr) / p.sprung_mass,
            (a * fl - b * fr) * c / p.roll_inertia,
            (-fl - p.tire_stiffness_left * (zul - zrl)) / p.unsprung_mass_left,
            (-fr - p.tire_stiffness_right * (zur - zrr)) / p.unsprung_mass_right,
        ]

    return rhs


def fa_corner_velocity(p, y, linear):
    c = 1.0 if linear else np.cos(y[1])
    return np.array([y[4] + p.half_track_left * c * y[5], y[4] - p.half_track_right * c * y[5]])


def reference(rhs, y0, t_end, t_eval, breaks=()):
    """solve_ivp in segments split where the road is only C^1, evaluated at ``t_eval``."""
    edges = sorted({0.0, t_end, *(b for b in breaks if 0.0 < b < t_end)})
    out = np.empty((t_eval.size, len(y0)))
    y = np.asarray(y0, float)
    for t0, t1 in zip(edges[:-1], edges[1:], strict=True):
        sol = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=RTOL, atol=ATOL, dense_output=True)
        assert sol.success
        inside = (t_eval >= t0) & (t_eval <= t1)
        out[inside] = sol.sol(t_eval[inside]).T
        y = sol.y[:, -1]
    return out


# -------------------------------------------------------------------- shared runs

MODELS = {
    "qc": (quarter_car, {}),
    "fa": (front_axle, {}),
    "fa_lin": (front_axle, {"linear": True}),
}
CONTROLLERS = {"passive": passive, "skyhook": skyhook}


@functools.cache
def jitted_sim(model_key, controller_key="passive", dt=DT):
    """A jitted ``(vehicle, controller_params, road) -> SimResult`` shared across tests."""
    build, options = MODELS[model_key]
    model, controller = build(**options), CONTROLLERS[controller_key]()

    @jax.jit
    def run(vehicle, controller_params, road):
        return simulate(model, vehicle, controller, controller_params, road, dt)

    return model, run


def run(model_key, road, controller_key="passive", controller_params=(), vehicle=None, dt=DT):
    model, fn = jitted_sim(model_key, controller_key, dt)
    vehicle = model.default_params() if vehicle is None else vehicle
    return jax.device_get(fn(vehicle, controller_params, road))


def physical_trajectory(model_key, res, vehicle=None):
    """``(n_steps, n_q)`` physical states at t_0 .. t_n-1, rebuilt from the outputs."""
    out = res.outputs
    with np.errstate(invalid="ignore", over="ignore"):  # also used on diverged runs
        v_wheel = out["body_velocity"] - out["susp_velocity"]
        if model_key == "qc":
            cols = [out["body_displacement"], out["wheel_displacement"], out["body_velocity"]]
            return np.concatenate([*cols, v_wheel], axis=1)
        p = front_axle().default_params() if vehicle is None else vehicle
        a, b = p.half_track_left, p.half_track_right
        v_corner = out["body_velocity"]
        v_heave = (b * v_corner[:, 0] + a * v_corner[:, 1]) / (a + b)  # z' +- a cos(phi) phi'
        cols = [out["heave"][:, None], out["roll"][:, None], out["wheel_displacement"]]
        cols += [v_heave[:, None], out["roll_rate"][:, None], v_wheel]
        return np.concatenate(cols, axis=1)


# ------------------------------------------------------------- against solve_ivp


SOLVE_IVP_CASES = [("qc", name) for name in QC_ROADS] + [
    (m, name) for m in ("fa", "fa_lin") for name in FA_ROADS
]


def reference_corner_acc(model_key, road_fn, states, dt=DT):
    """Passive body corner accelerations at t_k = k dt from reference states, default vehicle."""
    build, options = MODELS[model_key]
    p = build(**options).default_params()
    linear = model_key == "fa_lin"
    if model_key == "qc":
        rhs = qc_rhs(p, road_fn, np.zeros(1))
    else:
        rhs = fa_rhs(p, road_fn, np.zeros(2), linear)
    acc = []
    for k, y in enumerate(states):
        dy = rhs(k * dt, y)
        if model_key == "qc":
            acc.append([dy[2]])
            continue
        s, c = (0.0, 1.0) if linear else (np.sin(y[1]), np.cos(y[1]))
        roll_acc = c * dy[5] - s * y[5] ** 2
        acc.append([dy[4] + p.half_track_left * roll_acc, dy[4] - p.half_track_right * roll_acc])
    return np.array(acc)


def reference_for(model_key, road_name, n_steps=N_STEPS, dt=DT, vehicle=None):
    build, options = MODELS[model_key]
    p = build(**options).default_params() if vehicle is None else vehicle
    if model_key == "qc":
        fn, breaks = QC_ROADS[road_name]
        rhs = qc_rhs(p, fn, np.zeros(1))
        n_q = 4
    else:
        fn, breaks = FA_ROADS[road_name]
        rhs = fa_rhs(p, fn, np.zeros(2), model_key == "fa_lin")
        n_q = 8
    t_eval = np.arange(n_steps + 1) * dt
    return reference(rhs, np.zeros(n_q), n_steps * dt, t_eval, breaks), fn


@pytest.mark.parametrize(("model_key", "road_name"), SOLVE_IVP_CASES)
def test_passive_matches_solve_ivp(model_key, road_name):
    """RK4 at dt = 1e-3 agrees with DOP853 on displacements to 1e-8 m (rad) and on
    velocities to 1e-6 m/s (rad/s), at every sample and at the end (measured: <= 3e-9 m,
    <= 2.1e-7 m/s)."""
    ref, fn = reference_for(model_key, road_name)
    res = run(model_key, road_array(fn, N_STEPS, DT))
    got = np.concatenate([physical_trajectory(model_key, res), res.final_state[None, :]])
    n_disp = got.shape[1] // 2
    disp_err = np.max(np.abs(got[:, :n_disp] - ref[:, :n_disp]))
    vel_err = np.max(np.abs(got[:, n_disp:] - ref[:, n_disp:]))
    assert disp_err < 1e-8, disp_err
    assert vel_err < 1e-6, vel_err
    # body (corner) acceleration output against the reference's own second derivative,
    # d2/dt2 (z +- a sin phi) = z'' +- a (cos phi phi'' - sin phi phi'^2) on the front axle
    acc_ref = reference_corner_acc(model_key, fn, ref[:-1])
    acc_err = np.max(np.abs(res.outputs["body_acc"] - acc_ref))
    assert acc_err < 1e-5, acc_err  # measured: <= 8.2e-7 m/s^2
    assert np.max(np.abs(ref[:, :2])) > 1e-3  # the road did excite it


def test_nonlinear_and_linear_front_axle_differ():
    """The one-sided bump rolls the body enough that sin(phi) != phi shows far above the
    solve_ivp tolerance: the nonlinear and linear comparisons are not testing one thing."""
    ref_nl, _ = reference_for("fa", "one_sided")
    ref_lin, _ = reference_for("fa_lin", "one_sided")
    assert np.max(np.abs(ref_nl[:, :4] - ref_lin[:, :4])) > 1e-5


def piecewise_skyhook_reference(model_key, road_name, gain, n_steps):
    """Zero-order hold by hand: u_k = -c v_corner(t_k), held while solve_ivp integrates the
    step [t_k, t_k+1]. Returns the states at t_0 .. t_n."""
    build, options = MODELS[model_key]
    p = build(**options).default_params()
    linear = model_key == "fa_lin"
    if model_key == "qc":
        fn, _ = QC_ROADS[road_name]
        y = np.zeros(4)
    else:
        fn, _ = FA_ROADS[road_name]
        y = np.zeros(8)
    states = [y]
    for k in range(n_steps):
        if model_key == "qc":
            force = -gain * qc_corner_velocity(p, y)
            rhs = qc_rhs(p, fn, force)
        else:
            force = -gain * fa_corner_velocity(p, y, linear)
            rhs = fa_rhs(p, fn, force, linear)
        sol = solve_ivp(rhs, (k * DT, (k + 1) * DT), y, method="DOP853", rtol=RTOL, atol=ATOL)
        y = sol.y[:, -1]
        states.append(y)
    return np.stack(states)


@pytest.mark.parametrize(("model_key", "road_name"), [("qc", "bump"), ("fa", "one_sided")])
def test_skyhook_matches_piecewise_solve_ivp(model_key, road_name):
    """Closed loop with the zero-order hold: RK4 within each held step is still 4th order."""
    n_ref = 500  # 0.5 s: the outputs at t_k, k < 500, do not depend on later steps
    gain = 2000.0
    ref = piecewise_skyhook_reference(model_key, road_name, gain, n_ref)
    table = QC_ROADS if model_key == "qc" else FA_ROADS
    res = run(
        model_key,
        road_array(table[road_name][0], N_STEPS, DT),
        "skyhook",
        SkyhookParams(jnp.asarray(gain)),
    )
    got = physical_trajectory(model_key, res)[:n_ref]
    n_disp = got.shape[1] // 2
    err = np.max(np.abs(got[:, :n_disp] - ref[:n_ref, :n_disp]))
    assert err < 1e-8, err  # measured: 1.4e-9 m (qc), 2.3e-9 m (fa)
    vel_err = np.max(np.abs(got[:, n_disp:] - ref[:n_ref, n_disp:]))
    assert vel_err < 1e-6, vel_err
    # the force held over step k is the skyhook law at t_k
    v = res.outputs["body_velocity"]
    np.testing.assert_array_equal(res.outputs["force"], -gain * v)
    assert np.max(np.abs(res.outputs["force"])) > 50.0


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_rk4_is_fourth_order(model_key):
    """Error against solve_ivp at the common samples (every 4 ms) for dt = 4, 2, 1, 0.5 ms:
    the log-log slope is 4."""
    road_name = "sine"
    t_end = 0.5
    dts = (4e-3, 2e-3, 1e-3, 5e-4)
    ref, fn = reference_for(model_key, road_name, n_steps=125, dt=4e-3)
    ref = ref[:-1]
    errors = []
    for dt in dts:
        n = round(t_end / dt)
        res = run(model_key, road_array(fn, n, dt), dt=dt)
        stride = round(4e-3 / dt)
        got = physical_trajectory(model_key, res)[::stride]
        n_disp = 2 if model_key == "qc" else 4
        errors.append(np.max(np.abs(got[:, :n_disp] - ref[:, :n_disp])))
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 3.7 < slope < 4.3, (slope, errors)
    # the finest is still well above the reference's own error (~1e-12 m against rtol 1e-13)
    assert errors[-1] > 3e-11, errors


# ------------------------------------------------------------------- invariants


def test_invariant_point_relation_sample_by_sample():
    """SPEC §7: m_s z_s'' + m_u z_u'' = k_t (z_r - z_u) whatever the force between the masses,
    here a skyhook closed loop (its force jumps every step, the relation does not care)."""
    p = QuarterCarParams()
    model = quarter_car()
    fn, _ = QC_ROADS["bump"]
    res = run("qc", road_array(fn, N_STEPS, DT), "skyhook", SkyhookParams(jnp.asarray(3000.0)))
    out = res.outputs
    q = physical_trajectory("qc", res)
    derivative = jax.jit(jax.vmap(model.derivative, in_axes=(None, 0, 0, 0)))
    dq = np.asarray(derivative(p, jnp.asarray(q), out["force"], out["road"]))
    np.testing.assert_allclose(dq[:, 2], out["body_acc"][:, 0], rtol=1e-12, atol=1e-12)
    tire = p.tire_stiffness * (out["road"][:, 0] - out["wheel_displacement"][:, 0])
    np.testing.assert_allclose(out["tire_load"][:, 0], tire, rtol=1e-12, atol=1e-9)
    lhs = p.sprung_mass * out["body_acc"][:, 0] + p.unsprung_mass * dq[:, 3]
    scale = np.max(np.abs(tire))
    np.testing.assert_allclose(lhs, tire, atol=1e-10 * scale)
    assert np.max(np.abs(out["force"])) > 100.0  # a real force acted
    # The same from the trajectory alone: the total momentum m_s z_s' + m_u z_u' does not
    # see the force, so its central difference matches the tire force to O(dt^2).
    momentum = p.sprung_mass * q[:, 2] + p.unsprung_mass * q[:, 3]
    rate = (momentum[2:] - momentum[:-2]) / (2 * DT)
    np.testing.assert_allclose(rate, tire[1:-1], atol=1e-3 * scale)


# ------------------------------------------------------------------ vmap / batches


def three_roads(table, names, n_steps=N_STEPS):
    return jnp.stack([road_array(table[name][0], n_steps, DT) for name in names])


def assert_trees_close(a, b, atol=1e-12):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape and x.dtype == y.dtype
        if x.dtype == bool or np.issubdtype(x.dtype, np.integer):
            np.testing.assert_array_equal(x, y)
        else:
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=atol * max(np.max(np.abs(y)), 1.0))


@pytest.fixture(scope="module")
def batch_fns():
    """Jitted simulate_batch variants (built once for the module)."""
    qc, fa = quarter_car(), front_axle()

    def make(model, controller, **kw):
        return jax.jit(
            lambda vehicle, params, roads: simulate_batch(
                model, vehicle, controller, params, roads, DT, **kw
            )
        )

    return {
        "qc_passive": make(qc, passive()),
        "fa_passive": make(fa, passive()),
        "qc_skyhook_params": make(qc, skyhook(), batch_params=True),
        "fa_skyhook_params": make(fa, skyhook(), batch_params=True),
        "qc_vehicles": make(qc, passive(), batch_vehicles=True),
    }


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_batch_over_roads_equals_one_at_a_time(batch_fns, model_key):
    table = QC_ROADS if model_key == "qc" else FA_ROADS
    roads = three_roads(table, list(table))
    model, single = jitted_sim(model_key)
    vehicle = model.default_params()
    batch = jax.device_get(batch_fns[f"{model_key}_passive"](vehicle, (), roads))
    for i in range(3):
        one = jax.device_get(single(vehicle, (), roads[i]))
        assert_trees_close(jax.tree.map(lambda x, i=i: x[i], batch), one)


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_batch_params_equals_one_at_a_time(batch_fns, model_key):
    table = QC_ROADS if model_key == "qc" else FA_ROADS
    name = "bump" if model_key == "qc" else "one_sided"
    roads = three_roads(table, [name] * 3)
    if model_key == "qc":
        gains = jnp.array([500.0, 2000.0, 5000.0])
    else:  # per-corner gains, shape (3, n_corners)
        gains = jnp.array([[500.0, 800.0], [2000.0, 1000.0], [5000.0, 4000.0]])
    model, single = jitted_sim(model_key, "skyhook")
    vehicle = model.default_params()
    batch = jax.device_get(
        batch_fns[f"{model_key}_skyhook_params"](vehicle, SkyhookParams(gains), roads)
    )
    peaks = []
    for i in range(3):
        one = jax.device_get(single(vehicle, SkyhookParams(gains[i]), roads[i]))
        assert_trees_close(jax.tree.map(lambda x, i=i: x[i], batch), one)
        peaks.append(np.max(np.abs(one.outputs["force"])))
    assert len(set(peaks)) == 3  # the gains did act


def test_batch_vehicles_equals_one_at_a_time(batch_fns):
    vehicles = [QuarterCarParams(damping=c) for c in (500.0, 980.0, 2000.0)]
    stacked = jax.tree.map(lambda *xs: jnp.asarray(xs), *vehicles)
    roads = three_roads(QC_ROADS, ["bump"] * 3)
    batch = jax.device_get(batch_fns["qc_vehicles"](stacked, (), roads))
    _, single = jitted_sim("qc")
    for i, vehicle in enumerate(vehicles):
        one = jax.device_get(single(vehicle, (), roads[i]))
        assert_trees_close(jax.tree.map(lambda x, i=i: x[i], batch), one)


# --------------------------------------------------------------------- precision


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_float32_road_gives_float32_and_agrees_with_float64(model_key):
    n = 3000  # 3 s
    table = QC_ROADS if model_key == "qc" else FA_ROADS
    fn = table["step" if model_key == "qc" else "one_sided"][0]
    model = MODELS[model_key][0]()
    p = model.default_params()
    sim = jax.jit(lambda road: simulate(model, p, passive(), (), road, DT))
    r32 = jax.device_get(sim(road_array(fn, n, DT, jnp.float32)))
    r64 = jax.device_get(sim(road_array(fn, n, DT, jnp.float64)))
    for leaf in jax.tree.leaves((r32.time, r32.outputs, r32.final_state)):
        assert leaf.dtype == np.float32
    assert r64.final_state.dtype == np.float64
    for key in ("body_displacement", "wheel_displacement"):
        err = np.max(np.abs(r32.outputs[key].astype(np.float64) - r64.outputs[key]))
        assert err < 1e-6, (key, err)  # measured: 2.5e-8 m (qc), 2.6e-8 m (fa)
    assert not r32.diverged


# -------------------------------------------------------------------- divergence


def first_bad_sample(model_key, res, vehicle):
    """Index of the first t_k whose state (rebuilt from the outputs) is non-finite or beyond
    the threshold; n_steps if none and the final state is healthy."""
    sample = physical_trajectory(model_key, res, vehicle)
    with np.errstate(invalid="ignore"):
        bad = ~np.all(np.isfinite(sample) & (np.abs(sample) < DIVERGENCE_THRESHOLD), axis=1)
    if np.any(bad):
        return int(np.argmax(bad))
    assert np.all(np.isfinite(res.final_state))
    return bad.size


def test_unstable_controller_is_reported():
    fn, _ = QC_ROADS["bump"]
    res = run("qc", road_array(fn, N_STEPS, DT), "skyhook", SkyhookParams(jnp.asarray(-1e5)))
    assert bool(res.diverged)
    step = int(res.divergence_step)
    assert 0 < step < N_STEPS
    assert step == first_bad_sample("qc", res, QuarterCarParams())
    # healthy right up to it, and beyond the threshold from there on
    states = physical_trajectory("qc", res)
    assert np.max(np.abs(states[:step])) < DIVERGENCE_THRESHOLD
    with np.errstate(invalid="ignore"):
        assert not np.all(np.abs(states[step]) < DIVERGENCE_THRESHOLD)


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_huge_dt_is_reported(model_key):
    """dt = 50 ms with a 10^6 N/m tire puts the wheel hop (|lambda dt| ~ 7) far outside
    RK4's stability region."""
    dt, n = 0.05, 200
    table = QC_ROADS if model_key == "qc" else FA_ROADS
    fn = table["bump" if model_key == "qc" else "one_sided"][0]
    if model_key == "qc":
        vehicle = QuarterCarParams(tire_stiffness=1e6)
    else:
        vehicle = FrontAxleParams(tire_stiffness_left=1e6, tire_stiffness_right=1e6)
    res = run(model_key, road_array(fn, n, dt), vehicle=vehicle, dt=dt)
    assert bool(res.diverged)
    step = int(res.divergence_step)
    assert 0 < step < n
    assert step == first_bad_sample(model_key, res, vehicle)


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_healthy_run_is_not_diverged(model_key):
    table = QC_ROADS if model_key == "qc" else FA_ROADS
    res = run(model_key, road_array(next(iter(table.values()))[0], N_STEPS, DT))
    assert not bool(res.diverged)
    assert int(res.divergence_step) == N_STEPS
    vehicle = MODELS[model_key][0]().default_params()
    assert first_bad_sample(model_key, res, vehicle) == N_STEPS


# ----------------------------------------------------------------- compilation


def test_no_recompilation_on_second_call():
    model = quarter_car()
    traces = []

    @jax.jit
    def sim(vehicle, params, road):
        traces.append(1)
        return simulate(model, vehicle, skyhook(), params, road, DT)

    fn, _ = QC_ROADS["bump"]
    road = road_array(fn, 200, DT)
    first = sim(QuarterCarParams(), SkyhookParams(jnp.asarray(1000.0)), road)
    # new values, same shapes and dtypes: a new road, a new vehicle, a new gain
    second = sim(QuarterCarParams(damping=1500.0), SkyhookParams(jnp.asarray(3000.0)), 2 * road)
    jax.block_until_ready((first, second))
    assert len(traces) == 1
    assert sim._cache_size() == 1
    assert not np.allclose(first.outputs["body_displacement"], second.outputs["body_displacement"])


def test_no_recompilation_logged(caplog):
    """The same with ``jax.log_compiles``: the repeat call logs no compilation."""
    fn, _ = QC_ROADS["step"]
    model = quarter_car()
    sim = jax.jit(lambda vehicle, road: simulate_batch(model, vehicle, passive(), (), road, DT))
    roads = jnp.stack([road_array(fn, 100, DT)] * 2)
    jax.block_until_ready(sim(QuarterCarParams(), roads))
    caplog.clear()
    new_roads = jax.block_until_ready(0.5 * roads)  # (eager ops compile too: not in the log)
    with jax.log_compiles(), caplog.at_level("DEBUG"):
        jax.block_until_ready(sim(QuarterCarParams(spring_stiffness=2e4), new_roads))
    compiles = [r for r in caplog.records if "ompil" in r.getMessage()]
    assert not compiles, [r.getMessage() for r in compiles]


# ------------------------------------------------------------------- interface


def test_result_layout():
    fn, _ = FA_ROADS["same_bump"]
    res = run("fa", road_array(fn, N_STEPS, DT))
    np.testing.assert_allclose(res.time, np.arange(N_STEPS) * DT, rtol=0, atol=1e-15)
    for key in ("body_displacement", "body_acc", "force", "tire_load", "road"):
        assert res.outputs[key].shape == (N_STEPS, 2)
    assert res.outputs["roll"].shape == (N_STEPS,)
    assert res.final_state.shape == (8,)
    # road samples at t_k are the even entries of the road array
    np.testing.assert_array_equal(res.outputs["road"], road_array(fn, N_STEPS, DT)[0:-1:2])


def test_bad_road_shape_is_refused():
    model = front_axle()
    with pytest.raises(ValueError, match="road must have shape"):
        simulate(model, model.default_params(), passive(), (), jnp.zeros((200, 2)), DT)
    with pytest.raises(ValueError, match="road must have shape"):
        simulate(model, model.default_params(), passive(), (), jnp.zeros((201, 1)), DT)
