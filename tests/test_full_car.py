"""The full car (7 DOF) against formulations and solvers not taken from suspjax.models.full_car.

* the right-hand side against Lagrange's equations built here (potential energy, Rayleigh
  dissipation, the actuator's virtual work), nonlinear and small-angle;
* RK4 rollouts against ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10) at large angles;
* the exact reduction to :func:`suspjax.models.front_axle` (statement in
  :func:`test_reduces_to_front_axle`);
* ``linearise()`` against a float64 finite-difference Jacobian of ``derivative``; the
  natural frequencies of a symmetric car against closed forms; static tire loads;
* the rear wheels' road delay, LQR against ``scipy.linalg.solve_continuous_are``, every
  controller family per corner, fault names and the pitch metrics.

Roads are arrays of shape ``(2 * N_STEPS + 1, 4)`` sampled every ``dt / 2``, wheels front
left, front right, rear left, rear right.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from suspjax import roads
from suspjax.build import build_controller, build_scenario
from suspjax.config import load_config
from suspjax.controllers import faults, fuzzy, lqr
from suspjax.controllers.passive import passive
from suspjax.metrics import compute_metrics, metric_names, safe_rms
from suspjax.models import FULL_CAR_CORNERS, GRAVITY, FrontAxleParams, front_axle
from suspjax.models.full_car import FullCarParams, full_car, warp_weights
from suspjax.rollout import simulate
from suspjax.schema import ConfigError

DT = 1e-3
N_STEPS = 1000  # 1 s: one shape for every simulation in this file
T_GRID = np.arange(2 * N_STEPS + 1) * (DT / 2)
T_STEP = np.arange(N_STEPS) * DT

# Every corner different, so that a corner or sign swap cannot hide.
ASYM = FullCarParams(
    sprung_mass=1210.0,
    pitch_inertia=1750.0,
    roll_inertia=980.0,
    front_axle_distance=1.1,
    rear_axle_distance=1.5,
    half_track_front_left=0.74,
    half_track_front_right=0.79,
    half_track_rear_left=0.76,
    half_track_rear_right=0.72,
    unsprung_mass_front_left=55.0,
    unsprung_mass_front_right=62.0,
    unsprung_mass_rear_left=48.0,
    unsprung_mass_rear_right=51.0,
    spring_stiffness_front_left=17000.0,
    spring_stiffness_front_right=16000.0,
    spring_stiffness_rear_left=19000.0,
    spring_stiffness_rear_right=20000.0,
    damping_front_left=1100.0,
    damping_front_right=950.0,
    damping_rear_left=1200.0,
    damping_rear_right=1050.0,
    tire_stiffness_front_left=185000.0,
    tire_stiffness_front_right=195000.0,
    tire_stiffness_rear_left=200000.0,
    tire_stiffness_rear_right=180000.0,
)


def corner_array(p, name):
    return np.array([getattr(p, f"{name}_{c}") for c in FULL_CAR_CORNERS], dtype=np.float64)


def positions(p):
    lf, lr = p.front_axle_distance, p.rear_axle_distance
    x = np.array([lf, lf, -lr, -lr])
    y = np.array(
        [
            p.half_track_front_left,
            -p.half_track_front_right,
            p.half_track_rear_left,
            -p.half_track_rear_right,
        ]
    )
    return x, y


def lagrange_rhs(p, state, force, zr, linear):
    """``d state/dt`` from Lagrange's equations, written here.

    ``T = 1/2 (M z'^2 + J_pitch theta'^2 + J_roll phi'^2 + sum m_u z_u'^2)``,
    ``V = 1/2 sum k_s d_i^2 + 1/2 sum k_t (z_ui - z_ri)^2`` with the suspension deflections
    ``d_i = z + x_i sin(theta) + y_i sin(phi) - z_ui``, dissipation ``1/2 sum c_s d_i'^2``, and
    the actuators' virtual work ``u . delta d``.
    """
    x, y = (jnp.asarray(v) for v in positions(p))
    k_s, c_s = jnp.asarray(corner_array(p, "spring_stiffness")), corner_array(p, "damping")
    k_t, m_u = jnp.asarray(corner_array(p, "tire_stiffness")), corner_array(p, "unsprung_mass")
    q, qd = state[:7], state[7:]

    def deflection(q_):
        s_th, s_ph = (q_[1], q_[2]) if linear else (jnp.sin(q_[1]), jnp.sin(q_[2]))
        return q_[0] + x * s_th + y * s_ph - q_[3:7]

    def potential(q_):
        return 0.5 * jnp.sum(k_s * deflection(q_) ** 2) + 0.5 * jnp.sum(k_t * (q_[3:7] - zr) ** 2)

    jac = jax.jacfwd(deflection)(q)  # (4, 7)
    generalised = -jax.grad(potential)(q) - jac.T @ (jnp.asarray(c_s) * (jac @ qd)) + jac.T @ force
    masses = jnp.concatenate(
        [jnp.array([p.sprung_mass, p.pitch_inertia, p.roll_inertia]), jnp.asarray(m_u)]
    )
    return jnp.concatenate([qd, generalised / masses])


@functools.cache
def model(**options):
    return full_car(**options)


@functools.cache
def linearise():
    return jax.jit(model().linearise)


@functools.cache
def lqr_design():
    """``p -> (physical weights, gain, closed-loop poles)`` on the full car, jitted once."""
    m = model()

    def design(p):
        w = lqr.physical_weights(m, p)
        k = lqr.lqr_gain(m, p, *w)
        return w, k, lqr.closed_loop_eigenvalues(m, p, k)

    return jax.jit(design)


@functools.cache
def physical_jacobian():
    """``p -> d derivative / d state`` of the small-angle model at equilibrium, jitted."""

    def jac(p):
        def f(q):
            return model(linear=True).derivative(p, q, jnp.zeros(4), jnp.zeros(4))

        return jax.jacfwd(f)(jnp.zeros(14))

    return jax.jit(jac)


@functools.cache
def rollout(controller_key: str, **options):
    """A jitted ``(vehicle, controller_params, road, x0) -> SimResult`` on the full car."""
    m = model(**options)
    controller = CONTROLLERS[controller_key]()

    @jax.jit
    def run(vehicle, params, road_, x0):
        return simulate(m, vehicle, controller, params, road_, DT, initial_state=x0)

    return run


def rear_dead_fuzzy():
    return faults.dead_corner(faults.dead_corner(fuzzy.fuzzy_controller(), 2), 3)


CONTROLLERS = {"passive": passive, "fuzzy_rear_dead": rear_dead_fuzzy}


def ramp(t, height, t0, length):
    s = np.clip((t - t0) / length, 0.0, 1.0)
    return height * 0.5 * (1.0 - np.cos(np.pi * s))


def bump(t, height, t0, length):
    inside = (t >= t0) & (t <= t0 + length)
    return np.where(inside, height * 0.5 * (1.0 - np.cos(2.0 * np.pi * (t - t0) / length)), 0.0)


def test_road(t, delay):
    """Front left: an 8 cm bump; front right: a 5 cm ramp; the rear: the same, ``delay`` later."""

    def front(tt):
        return np.stack([bump(tt, 0.08, 0.1, 0.08), ramp(tt, 0.05, 0.2, 0.05)], axis=-1)

    return np.concatenate([front(t), front(t - delay)], axis=-1)


test_road.__test__ = False  # a helper, not a test


# ------------------------------------------------------------------ right-hand side


@pytest.mark.parametrize("linear", [False, True])
def test_rhs_matches_lagrange(linear):
    m = model(linear=linear)
    rng = np.random.default_rng(3)
    n = 40
    scale = [0.05, 0.2, 0.3, 0.02, 0.02, 0.02, 0.02, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    state = rng.normal(scale=scale, size=(n, 14))
    force, zr = rng.normal(scale=1000.0, size=(n, 4)), rng.normal(scale=0.05, size=(n, 4))
    args = (jnp.asarray(state), jnp.asarray(force), jnp.asarray(zr))
    got = jax.jit(jax.vmap(lambda *a: m.derivative(ASYM, *a)))(*args)
    want = jax.jit(jax.vmap(lambda *a: lagrange_rhs(ASYM, *a, linear)))(*args)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-11, atol=1e-9)


def test_force_sign_and_pitch_convention():
    """SPEC §2: +u pushes the body up and the wheel down; a front force pitches the nose up
    (positive pitch), a left force rolls the left side up (positive roll)."""
    p = FullCarParams()
    m = model()
    d = np.asarray(m.derivative(p, jnp.zeros(14), jnp.array([100.0, 0.0, 0.0, 0.0]), jnp.zeros(4)))
    want = [100.0 / 1150.0, 1.2 * 100.0 / 1932.0, 0.765 * 100.0 / 1062.0, -100.0 / 60.0]
    np.testing.assert_allclose(d[[7, 8, 9, 10]], want, rtol=1e-14)
    np.testing.assert_allclose(d[11:], 0.0, atol=1e-15)
    d = np.asarray(m.derivative(p, jnp.zeros(14), jnp.array([0.0, 0.0, 0.0, 100.0]), jnp.zeros(4)))
    assert d[8] < 0 and d[9] < 0  # the rear right pushed up: nose down, right side up


def test_static_tire_loads():
    for p in (FullCarParams(), ASYM):
        loads = np.asarray(model().static_tire_load(p))
        m_u = corner_array(p, "unsprung_mass")
        np.testing.assert_allclose(loads.sum(), GRAVITY * (p.sprung_mass + m_u.sum()), rtol=1e-14)
        body = loads - GRAVITY * m_u
        x, y = positions(p)
        # the body is in equilibrium: no net pitch or roll moment about the CG
        np.testing.assert_allclose([body @ x, body @ y], 0.0, atol=1e-9)
        # lever rule: each axle carries M g times the other axle's distance over the wheelbase
        lf, lr = p.front_axle_distance, p.rear_axle_distance
        np.testing.assert_allclose(
            body[:2].sum(), p.sprung_mass * GRAVITY * lr / (lf + lr), rtol=1e-14
        )


# ----------------------------------------------------------- integration vs solve_ivp


def test_rk4_matches_solve_ivp_at_large_angles():
    """The nonlinear model (passive) from a large-angle start over a bump and a step, RK4 at
    dt = 1 ms against DOP853 on the Lagrange right-hand side; the small-angle model is far off."""
    delay = 0.1
    road_grid = jnp.asarray(test_road(T_GRID, delay))
    x0 = np.zeros(14)
    x0[[1, 2, 8, 9]] = [0.15, -0.25, 0.5, 1.0]  # theta, phi (rad), their rates (rad/s)
    got = jax.device_get(rollout("passive")(ASYM, (), road_grid, jnp.asarray(x0)))

    rhs = jax.jit(lambda s, zr: lagrange_rhs(ASYM, s, jnp.zeros(4), zr, False))

    def f(t, s):
        return np.asarray(rhs(jnp.asarray(s), jnp.asarray(test_road(np.array(t), delay))))

    t_end = T_STEP[-1]
    sol = solve_ivp(f, (0.0, t_end), x0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=T_STEP)
    assert sol.success
    ref = sol.y.T  # (n_steps, 14)
    out = got.outputs
    rk4 = np.column_stack([out["heave"], out["pitch"], out["roll"], out["wheel_displacement"]])
    scale = np.max(np.abs(ref[:, :7]), axis=0)
    err = np.max(np.abs(rk4 - ref[:, :7]), axis=0) / scale
    assert np.all(err < 1e-6), err  # measured: <= 3.3e-7 (the wheels), RK4's O(dt^4)
    # The small-angle model on the same start differs by far more: the check sees sin/cos.
    lin = jax.device_get(rollout("passive", linear=True)(ASYM, (), road_grid, jnp.asarray(x0)))
    lin_err = np.max(np.abs(np.asarray(lin.outputs["roll"]) - ref[:, 2])) / scale[2]
    assert lin_err > 100 * err[2]


# --------------------------------------------------------------- front-axle reduction


def test_reduces_to_front_axle():
    """**Exact reduction.** Put the front axle under the centre of gravity
    (``front_axle_distance = 0``) and let the rear suspensions carry nothing (rear spring and
    damper rates 0, rear actuators dead). Then no corner force has a pitch moment, pitch
    stays exactly 0, the rear wheels are decoupled from the body, the lever rule puts the
    whole body weight on the front axle, and the front corners obey the front-axle
    equations (SPEC §3.2) with ``M_s = sprung_mass`` and ``J = roll_inertia`` — nonlinear
    (sin/cos of roll), with tire lift-off and the force limit (clip) on, under any
    controller. Checked here with the thesis fuzzy controller on a front-axle vehicle
    with different left/right parameters, on a road that lifts a tire off.
    """
    fa_p = FrontAxleParams(
        sprung_mass=575.0,
        roll_inertia=531.0,
        unsprung_mass_left=55.0,
        unsprung_mass_right=65.0,
        spring_stiffness_left=16000.0,
        spring_stiffness_right=18000.0,
        damping_left=900.0,
        damping_right=1100.0,
        tire_stiffness_left=180000.0,
        tire_stiffness_right=200000.0,
        half_track_left=0.70,
        half_track_right=0.80,
        force_limit=2000.0,
    )
    fc_p = dataclasses.replace(
        ASYM,
        sprung_mass=fa_p.sprung_mass,
        roll_inertia=fa_p.roll_inertia,
        front_axle_distance=0.0,
        half_track_front_left=fa_p.half_track_left,
        half_track_front_right=fa_p.half_track_right,
        unsprung_mass_front_left=fa_p.unsprung_mass_left,
        unsprung_mass_front_right=fa_p.unsprung_mass_right,
        spring_stiffness_front_left=fa_p.spring_stiffness_left,
        spring_stiffness_front_right=fa_p.spring_stiffness_right,
        damping_front_left=fa_p.damping_left,
        damping_front_right=fa_p.damping_right,
        tire_stiffness_front_left=fa_p.tire_stiffness_left,
        tire_stiffness_front_right=fa_p.tire_stiffness_right,
        spring_stiffness_rear_left=0.0,
        spring_stiffness_rear_right=0.0,
        damping_rear_left=0.0,
        damping_rear_right=0.0,
        force_limit=fa_p.force_limit,
    )
    options = dict(tire_liftoff=True, force_limit="clip")
    road4 = test_road(T_GRID, 0.13)
    flc = fuzzy.thesis_params("thesis")
    x0 = jnp.zeros(14)
    fc = jax.device_get(rollout("fuzzy_rear_dead", **options)(fc_p, flc, jnp.asarray(road4), x0))
    fa_model = front_axle(**options)
    run_fa = jax.jit(lambda v, r: simulate(fa_model, v, fuzzy.fuzzy_controller(), flc, r, DT))
    fa = jax.device_get(run_fa(fa_p, jnp.asarray(road4[:, :2])))

    assert not fc.diverged and not fa.diverged
    np.testing.assert_array_equal(fc.outputs["pitch"], 0.0)
    for key in ("heave", "roll"):
        scale = np.max(np.abs(fa.outputs[key]))
        np.testing.assert_allclose(fc.outputs[key], fa.outputs[key], rtol=0, atol=1e-10 * scale)
    for key in (
        "body_displacement",
        "body_acc",
        "wheel_displacement",
        "susp_deflection",
        "tire_load",
        "force",
    ):
        scale = np.max(np.abs(fa.outputs[key]))
        np.testing.assert_allclose(
            fc.outputs[key][:, :2], fa.outputs[key], rtol=0, atol=1e-10 * scale, err_msg=key
        )
    np.testing.assert_array_equal(fc.outputs["force"][:, 2:], 0.0)
    np.testing.assert_allclose(
        model().static_tire_load(fc_p)[:2], fa_model.static_tire_load(fa_p), rtol=1e-14
    )
    # The check is not vacuous: a tire lifts off and the force limit is reached.
    total = fa.outputs["tire_load"] + np.asarray(fa_model.static_tire_load(fa_p))
    assert np.min(total) < 10.0
    assert np.max(np.abs(fa.outputs["force"])) > 0.9 * fa_p.force_limit


# ---------------------------------------------------------------------- linearisation


def relative_maps(p):
    """``x = T q + S r`` built here: per corner [z_s - z_u, z_s', z_u - z_r, z_u']."""
    x, y = positions(p)
    t, s = np.zeros((16, 14)), np.zeros((16, 4))
    for i in range(4):
        t[4 * i, [0, 1, 2, 3 + i]] = [1.0, x[i], y[i], -1.0]
        t[4 * i + 1, [7, 8, 9]] = [1.0, x[i], y[i]]
        t[4 * i + 2, 3 + i] = 1.0
        t[4 * i + 3, 10 + i] = 1.0
        s[4 * i + 2, i] = -1.0
    return t, s


def fd_jacobians(p, h=1e-6):
    """Central finite differences of the nonlinear ``derivative`` at equilibrium."""
    f = jax.jit(lambda q, u, r: model().derivative(p, q, u, r))
    zero14, zero4 = np.zeros(14), np.zeros(4)

    def jac(which, n):
        cols = []
        for j in range(n):
            e = np.zeros(n)
            e[j] = h
            args_p = [zero14, zero4, zero4]
            args_m = [zero14, zero4, zero4]
            args_p[which] = e
            args_m[which] = -e
            diff = np.asarray(f(*map(jnp.asarray, args_p))) - np.asarray(
                f(*map(jnp.asarray, args_m))
            )
            cols.append(diff / (2 * h))
        return np.stack(cols, axis=1)

    return jac(0, 14), jac(1, 4), jac(2, 4)


@pytest.fixture(scope="module")
def asym_fd():
    return fd_jacobians(ASYM)


def test_linearise_matches_finite_differences(asym_fd):
    a_q, b_q, e_q = asym_fd
    a, b, e = (np.asarray(m) for m in linearise()(ASYM))
    t, s = relative_maps(ASYM)
    # dx/dt = T (A_q q + B_q u + E_q r) + S r' must equal A (T q + S r) + B u + E r'
    scale = np.max(np.abs(t @ a_q))
    np.testing.assert_allclose(a @ t, t @ a_q, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(a @ s, t @ e_q, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(b, t @ b_q, rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(e, s)
    np.testing.assert_allclose(model().relative_basis(ASYM), t, rtol=1e-15)


def test_warp_weights():
    w = np.asarray(warp_weights(ASYM))
    x, y = positions(ASYM)
    np.testing.assert_allclose([w.sum(), w @ x, w @ y], 0.0, atol=1e-14)
    assert np.linalg.norm(w) == pytest.approx(1.0)
    # symmetric car: the diagonal pattern (+, -, -, +)
    w_sym = np.asarray(
        warp_weights(FullCarParams(half_track_front_right=0.765, half_track_rear_right=0.765))
    )
    np.testing.assert_allclose(np.abs(w_sym), 0.5, rtol=1e-14)
    np.testing.assert_array_equal(np.sign(w_sym) * np.sign(w_sym[0]), [1.0, -1.0, -1.0, 1.0])


def by_frequency(poles):
    """Poles sorted by imaginary, then real part (robust to round-off in near-zero parts)."""
    poles = np.asarray(poles)
    return poles[np.lexsort((np.round(poles.real, 6), np.round(poles.imag, 6)))]


def quarter_car_poles(ms, mu, ks, cs, kt):
    """Roots of (ms s^2 + cs s + ks)(mu s^2 + cs s + ks + kt) - (cs s + ks)^2."""
    first = np.polymul([ms, cs, ks], [mu, cs, ks + kt])
    return np.roots(np.polysub(first, np.polymul([cs, ks], [cs, ks])))


@pytest.mark.parametrize("damping", [0.0, 1000.0])
def test_symmetric_car_modes_match_closed_forms(damping):
    """A car symmetric front/rear (l_f = l_r) and left/right with equal corners decouples
    into heave, pitch and roll quarter cars with sprung masses M/4, J_pitch/(4 l^2),
    J_roll/(4 a^2), and a warp mode in which the body stays still (wheel hop only)."""
    l, a = 1.3, 0.765
    ms, jp, jr, mu, ks, kt = 1150.0, 1900.0, 1050.0, 60.0, 16812.0, 190000.0
    corners = {}
    for c in FULL_CAR_CORNERS:
        corners |= {
            f"unsprung_mass_{c}": mu,
            f"spring_stiffness_{c}": ks,
            f"damping_{c}": damping,
            f"tire_stiffness_{c}": kt,
            f"half_track_{c}": a,
        }
    p = FullCarParams(
        sprung_mass=ms,
        pitch_inertia=jp,
        roll_inertia=jr,
        front_axle_distance=l,
        rear_axle_distance=l,
        **corners,
    )
    a_q = np.asarray(physical_jacobian()(p))
    got = by_frequency(np.linalg.eigvals(a_q))
    want = np.concatenate(
        [
            quarter_car_poles(ms / 4, mu, ks, damping, kt),
            quarter_car_poles(jp / (4 * l**2), mu, ks, damping, kt),
            quarter_car_poles(jr / (4 * a**2), mu, ks, damping, kt),
            np.roots([mu, damping, ks + kt]),
        ]
    )
    np.testing.assert_allclose(got, by_frequency(want), rtol=1e-9, atol=1e-9)
    # linearise(): the same 14 poles, plus the two warp directions at 0
    a16 = np.asarray(linearise()(p)[0])
    eig16 = np.linalg.eigvals(a16)
    assert np.sum(np.abs(eig16) < 1e-6) == 2
    np.testing.assert_allclose(
        by_frequency(eig16[np.abs(eig16) >= 1e-6]), got, rtol=1e-9, atol=1e-9
    )


# -------------------------------------------------------------------------------- roads


def test_rear_wheels_see_the_front_road_delayed():
    """wheelbase / speed = 2.6 m / 20 m/s = 0.13 s = 260 road samples (dt / 2 = 0.5 ms)."""
    model_ = model()
    k = 260
    t = roads.time_grid(1.0, DT)
    delay = 2.6 / 20.0
    cases = {
        "iso8608": roads.iso8608(
            jax.random.key(4), t, n_wheels=4, rear_delay=delay, tracks="correlated", correlation=0.3
        ),
        "bump": roads.bump(
            t, height=0.05, length=1.0, speed=20.0, start=0.1, n_wheels=4, rear_delay=delay
        ),
    }
    spec = {
        "name": "step",
        "road": {
            "type": "step",
            "height": 0.05,
            "start": 0.3,
            "rise_time": 0.02,
            "speed": 20.0,
            "side": "right",
        },
    }
    cases["config_step"] = build_scenario(spec, model_, 1.0, DT, jnp.float64).roads[0]
    for name, road in cases.items():
        road = np.asarray(road)
        assert road.shape == (t.shape[0], 4), name
        assert np.max(np.abs(road[:, :2])) > 0.01, name
        np.testing.assert_allclose(road[k:, 2:], road[:-k, :2], rtol=0, atol=1e-12, err_msg=name)
        np.testing.assert_array_equal(road[:k, 2:], 0.0, err_msg=name)
    # the front wheels of a 4-wheel road are the front-axle road
    front_axle_road = roads.iso8608(jax.random.key(4), t, tracks="correlated", correlation=0.3)
    np.testing.assert_array_equal(cases["iso8608"][:, :2], front_axle_road)
    # one-sided: "right" puts the step under both right wheels only
    assert np.all(np.asarray(cases["config_step"])[:, [0, 2]] == 0.0)
    with pytest.raises(ValueError, match="rear_delay=None.*n_wheels=4"):
        roads.step(t, height=0.1, n_wheels=4)
    with pytest.raises(ValueError, match="rear_delay=0.1.*only used with n_wheels=4"):
        roads.iso8608(jax.random.key(0), t, n_wheels=2, rear_delay=0.1)


# ---------------------------------------------------------------------------------- LQR


def test_lqr_on_full_linear_model_matches_scipy(asym_fd):
    """The gain on the 16 relative states acts on the vehicle's 14 states ``q`` as the scipy
    LQR of the physical model (``x = T q``: ``Q_q = Tᵀ Q T``, ``N_q = Tᵀ N``), and gives the
    two warp directions no feedback. (Physical weights: they have the cross term N.)"""
    w, k, got = jax.device_get(lqr_design()(ASYM))
    assert k.shape == (4, 16)
    a_q, b_q, _ = asym_fd
    t, _ = relative_maps(ASYM)
    q, r = np.asarray(w.Q), np.asarray(w.R)
    n = None if w.N is None else t.T @ np.asarray(w.N)
    x = scipy.linalg.solve_continuous_are(a_q, b_q, t.T @ q @ t, r, s=n)
    k_q = np.linalg.solve(r, b_q.T @ x + (0.0 if n is None else n.T))
    np.testing.assert_allclose(k @ t, k_q, rtol=1e-9, atol=1e-9 * np.max(np.abs(k_q)))
    warp = np.asarray(warp_weights(ASYM))
    y_d, y_v = np.zeros(16), np.zeros(16)
    y_d[0::4], y_d[2::4], y_v[1::4] = warp, warp, warp
    np.testing.assert_allclose(k @ np.stack([y_d, y_v], axis=1), 0.0, atol=1e-9 * np.max(np.abs(k)))
    closed = np.linalg.eigvals(a_q - b_q @ k_q)
    assert np.max(closed.real) < 0
    assert got.shape == (14,)
    np.testing.assert_allclose(by_frequency(got), by_frequency(closed), rtol=1e-8)


# ----------------------------------------------------------- controllers, faults, metrics


FAMILIES = {
    "passive": {"type": "passive"},
    "skyhook": {"type": "skyhook", "sky_damping": 2000.0, "fault": "single_rear_right"},
    "fuzzy": {"type": "fuzzy", "fault": "dead_front_left"},
    "fuzzy_pd": {"type": "fuzzy_pd"},
    "lqr": {"type": "lqr", "weights": "physical"},
}


@pytest.fixture(scope="module")
def family_runs():
    cfg = load_config(
        {
            "model": {"type": "full_car"},
            "simulation": {"duration": 1.0},
            "scenarios": [{"name": "s", "road": {"type": "step"}}],
            "controllers": [{"name": n, **spec} for n, spec in FAMILIES.items()],
        }
    )
    m = model()
    p = FullCarParams()
    road = jnp.asarray(test_road(T_GRID, 0.13))
    runs = {"passive": jax.device_get(rollout("passive")(p, (), road, jnp.zeros(14)))}
    for i, spec in enumerate(cfg["controllers"]):
        if spec["type"] == "passive":  # shares the compiled passive rollout above
            continue
        if spec["type"] == "lqr":  # the gain from the jitted design the LQR test compiled
            controller = lqr.state_feedback()
            params = lqr.LQRParams(lqr_design()(p)[1])
        else:
            built = build_controller(spec, m, p, DT, f"controllers[{i}]")
            controller, params = built.controller, built.params
        run = jax.jit(lambda cp, r, c=controller: simulate(m, p, c, cp, r, DT))
        runs[spec["name"]] = jax.device_get(run(params, road))
    return runs


@pytest.mark.parametrize("name", list(FAMILIES))
def test_every_controller_family_runs_per_corner(family_runs, name):
    res = family_runs[name]
    assert not res.diverged
    force = np.asarray(res.outputs["force"])
    assert force.shape == (N_STEPS, 4)
    for value in res.outputs.values():
        assert np.all(np.isfinite(value))
    if name != "passive":
        assert np.max(np.abs(force)) > 1.0
    if name == "fuzzy":  # dead_front_left
        np.testing.assert_array_equal(force[:, 0], 0.0)
        assert np.max(np.abs(force[:, 1:])) > 1.0
    if name == "skyhook":  # single_rear_right: every actuator gets the rear right's force
        np.testing.assert_array_equal(force, np.repeat(force[:, 3:], 4, axis=1))
    if name == "lqr":  # the ride-oriented LQR lowers the body acceleration below passive
        passive_acc = safe_rms(jnp.asarray(family_runs["passive"].outputs["body_acc"]))
        assert float(jnp.mean(safe_rms(jnp.asarray(res.outputs["body_acc"])))) < float(
            jnp.mean(passive_acc)
        )


def test_pitch_metrics(family_runs):
    m = model()
    names = metric_names(m)
    for base in ("rms_pitch", "rms_pitch_rate", "rms_pitch_acc", "rms_roll", "rms_roll_rate"):
        assert base in names
    assert "rms_body_acc_wk_rear_right" in names
    res = family_runs["passive"]
    got = jax.jit(lambda r: compute_metrics(r, model=m, vehicle=FullCarParams(), dt=DT))(res)
    out = res.outputs
    for metric, key in (
        ("rms_pitch", "pitch"),
        ("rms_pitch_rate", "pitch_rate"),
        ("rms_pitch_acc", "pitch_acc"),
    ):
        want = np.sqrt(np.mean(np.asarray(out[key]) ** 2))
        assert want > 0
        assert float(got[metric]) == pytest.approx(want, rel=1e-12)
    # pitch_acc is the derivative of pitch_rate (central differences on the output grid)
    rate, acc = np.asarray(out["pitch_rate"]), np.asarray(out["pitch_acc"])
    np.testing.assert_allclose(
        (rate[2:] - rate[:-2]) / (2 * DT), acc[1:-1], rtol=0, atol=2e-2 * np.max(np.abs(acc))
    )


def test_fault_names_and_config():
    assert faults.fault_names(FULL_CAR_CORNERS)[:2] == ("dead_front_left", "dead_front_right")
    base = {
        "model": {"type": "full_car"},
        "scenarios": [{"name": "s", "road": {"type": "step"}}],
    }
    with pytest.raises(ConfigError, match="dead_left.*dead_front_left"):
        load_config(
            {**base, "controllers": [{"name": "c", "type": "passive", "fault": "dead_left"}]}
        )
    with pytest.raises(ConfigError, match="printed thesis gain is for the front axle"):
        load_config(
            {**base, "controllers": [{"name": "c", "type": "lqr", "weights": "printed_gain"}]}
        )
    front = {**base, "model": {"type": "front_axle"}}
    with pytest.raises(ConfigError, match="dead_front_left"):
        load_config(
            {**front, "controllers": [{"name": "c", "type": "passive", "fault": "dead_front_left"}]}
        )
    with pytest.raises(ValueError, match="dead_middle"):
        faults.from_name(passive(), "dead_middle", FULL_CAR_CORNERS)


def test_shipped_config_validates():
    from pathlib import Path

    cfg = load_config(Path(__file__).parents[1] / "configs" / "full_car.yaml")
    assert cfg["model"]["type"] == "full_car"
    assert cfg["tuning"]["tune"]
