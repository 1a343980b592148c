"""Physics checks of the vehicle models against formulations written here, not taken from suspjax.

* the quarter car's right-hand side against the matrix form ``M q'' = -K q - C q' + ...``;
* the front axle's (nonlinear and small-angle) against Lagrange's equations built from the
  potential energy, a Rayleigh dissipation function and the actuator's virtual work;
* the linearisation against the thesis's relative-basis equations (SPEC §3.2, ``alpha``,
  ``beta``, ``gamma``), a finite-difference Jacobian and the undamped natural frequencies;
* the invariant points of the quarter car (SPEC §7) for several linear controllers;
* energy conservation, static equilibria, roll symmetry and sign, and the model options
  (tire lift-off, force limits, actuator lag) in closed-loop simulations.

Roads are built here by hand (raised-cosine ramps, half-cosine bumps): arrays of shape
``(2 * n_steps + 1, n_corners)`` sampled every ``dt / 2``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from suspjax.controllers.base import Controller
from suspjax.controllers.passive import passive
from suspjax.controllers.skyhook import SkyhookParams, skyhook
from suspjax.models.base import GRAVITY
from suspjax.models.front_axle import FrontAxleParams, front_axle
from suspjax.models.quarter_car import QuarterCarParams, quarter_car
from suspjax.rollout import simulate

DT = 1e-3
N_STEPS = 3000  # 3 s: one shape for every simulation in this file (one compile per model)
T_GRID = np.arange(2 * N_STEPS + 1) * (DT / 2)  # road sample times
T_STEP = np.arange(N_STEPS) * DT  # output sample times

# A deliberately asymmetric front axle, so that a left/right or a/b swap cannot hide.
ASYMMETRIC = FrontAxleParams(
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
)


# ----------------------------------------------------------------------------- helpers


def ramp(t, height, t0, length):
    """Raised-cosine step from 0 to ``height`` over ``[t0, t0 + length]``."""
    s = np.clip((t - t0) / length, 0.0, 1.0)
    return height * 0.5 * (1.0 - np.cos(np.pi * s))


def bump(t, height, t0, length):
    """Half-cosine (1 - cos) bump of ``height`` over ``[t0, t0 + length]``, 0 elsewhere."""
    inside = (t >= t0) & (t <= t0 + length)
    return np.where(inside, height * 0.5 * (1.0 - np.cos(2.0 * np.pi * (t - t0) / length)), 0.0)


def road(*columns):
    """Stack per-wheel road columns (each sampled on ``T_GRID``) into ``(2n+1, n_corners)``."""
    return jnp.asarray(np.stack(columns, axis=1), dtype=jnp.float64)


def constant_force() -> Controller:
    """A test controller commanding the constant force ``params`` (N) on every corner."""

    def apply(params, observation, state):
        return jnp.full_like(observation["susp_deflection"], params), state

    return Controller(lambda params: (), apply)


MODELS = {
    "qc": quarter_car,
    "fa": front_axle,
    "fa_lin": functools.partial(front_axle, linear=True),
}
CONTROLLERS = {"passive": passive, "skyhook": skyhook, "constant": constant_force}


@functools.cache
def sim(model_key: str, controller_key: str = "passive", **options):
    """A jitted ``(vehicle, controller_params, road, x0) -> SimResult``, shared by the tests."""
    model = MODELS[model_key](**options)
    controller = CONTROLLERS[controller_key]()

    @jax.jit
    def run(vehicle, controller_params, road_, x0):
        return simulate(model, vehicle, controller, controller_params, road_, DT, initial_state=x0)

    return model, run


@functools.cache
def jitted(model_key: str, function: str):
    """``jax.jit`` of one of the model's functions (``linearise``, ``derivative``), shared."""
    return jax.jit(getattr(MODELS[model_key](), function))


def run_sim(
    model_key, vehicle, road_, controller_key="passive", controller_params=(), x0=None, **options
):
    model, run = sim(model_key, controller_key, **options)
    if x0 is None:
        x0 = jnp.zeros((model.n_state,), jnp.float64)
    return jax.device_get(run(vehicle, controller_params, road_, jnp.asarray(x0, jnp.float64)))


def fa_arrays(p):
    """Per-side front-axle parameters as float64 numpy arrays ``[left, right]``."""
    return {
        "m_u": np.array([p.unsprung_mass_left, p.unsprung_mass_right]),
        "k_s": np.array([p.spring_stiffness_left, p.spring_stiffness_right]),
        "c_s": np.array([p.damping_left, p.damping_right]),
        "k_t": np.array([p.tire_stiffness_left, p.tire_stiffness_right]),
    }


# ----------------------------------------------------------------- right-hand sides


def test_quarter_car_rhs_matches_matrix_form():
    """SPEC §3.1 as ``M q'' = -K q - C q' + [1, -1] u + [0, k_t] z_r``, at random states."""
    p = QuarterCarParams()
    model = quarter_car()
    ms, mu, ks, cs, kt = 240.0, 36.0, 16000.0, 980.0, 160000.0  # paper 001, Table 1
    defaults = (p.sprung_mass, p.unsprung_mass, p.spring_stiffness, p.damping, p.tire_stiffness)
    assert defaults == (ms, mu, ks, cs, kt)
    mass = np.diag([ms, mu])
    stiff = np.array([[ks, -ks], [-ks, ks + kt]])
    damp = np.array([[cs, -cs], [-cs, cs]])
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, qd = rng.normal(scale=0.05, size=2), rng.normal(scale=0.5, size=2)
        u, zr = rng.normal(scale=500.0, size=1), rng.normal(scale=0.05, size=1)
        qdd = np.linalg.solve(
            mass,
            -stiff @ q - damp @ qd + np.array([1.0, -1.0]) * u[0] + np.array([0.0, kt * zr[0]]),
        )
        got = model.derivative(p, jnp.asarray(np.concatenate([q, qd])), jnp.asarray(u), zr)
        np.testing.assert_allclose(
            np.asarray(got), np.concatenate([qd, qdd]), rtol=1e-12, atol=1e-9
        )


def lagrange_rhs(p, state, force, zr, linear):
    """Front-axle ``d state/dt`` from Lagrange's equations (written here, independent of the model).

    ``T = 1/2 (M z'^2 + J phi'^2 + sum m_u z_u'^2)`` (constant mass matrix),
    ``V = 1/2 sum k_s (z_s - z_u)^2 + 1/2 sum k_t (z_u - z_r)^2``, dissipation
    ``R = 1/2 sum c_s (d/dt (z_s - z_u))^2``; the actuator does virtual work ``u . d(z_s - z_u)``.
    """
    arr = {k: jnp.asarray(v) for k, v in fa_arrays(p).items()}
    a, b = p.half_track_left, p.half_track_right
    q, qd = state[:4], state[4:]

    def deflection(q_):
        s = q_[1] if linear else jnp.sin(q_[1])
        return jnp.stack([q_[0] + a * s, q_[0] - b * s]) - q_[2:4]

    def potential(q_):
        return 0.5 * jnp.sum(arr["k_s"] * deflection(q_) ** 2) + 0.5 * jnp.sum(
            arr["k_t"] * (q_[2:4] - zr) ** 2
        )

    jac = jax.jacfwd(deflection)(q)  # (2, 4): virtual displacements of the suspensions
    rel_velocity = jac @ qd
    generalised = -jax.grad(potential)(q) - jac.T @ (arr["c_s"] * rel_velocity) + jac.T @ force
    masses = jnp.stack(
        [
            jnp.asarray(p.sprung_mass),
            jnp.asarray(p.roll_inertia),
            arr["m_u"][0],
            arr["m_u"][1],
        ]
    )
    return jnp.concatenate([qd, generalised / masses])


@pytest.mark.parametrize("linear", [False, True])
@pytest.mark.parametrize("params", [FrontAxleParams(), ASYMMETRIC], ids=["thesis", "asym"])
def test_front_axle_rhs_matches_lagrange(linear, params):
    derivative = jitted("fa_lin" if linear else "fa", "derivative")
    rng = np.random.default_rng(1)
    n = 50
    state = rng.normal(scale=[0.05, 0.3, 0.02, 0.02, 0.5, 1.0, 1.0, 1.0], size=(n, 8))
    force, zr = rng.normal(scale=1000.0, size=(n, 2)), rng.normal(scale=0.05, size=(n, 2))
    args = (jnp.asarray(state), jnp.asarray(force), jnp.asarray(zr))
    got = jax.vmap(lambda *a: derivative(params, *a))(*args)
    want = jax.jit(jax.vmap(lambda *a: lagrange_rhs(params, *a, linear)))(*args)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-11, atol=1e-9)


def test_thesis_defaults():
    p = FrontAxleParams()
    got = (p.sprung_mass, p.roll_inertia, p.unsprung_mass_left, p.unsprung_mass_right)
    assert got == (575.0, 531.0, 60.0, 60.0)
    assert (p.spring_stiffness_left, p.spring_stiffness_right) == (16812.0, 16812.0)
    assert (p.damping_left, p.damping_right) == (1000.0, 1000.0)
    assert (p.tire_stiffness_left, p.tire_stiffness_right) == (190000.0, 190000.0)
    assert (p.half_track_left, p.half_track_right) == (0.765, 0.77)


@pytest.mark.parametrize("model_key", ["qc", "fa", "fa_lin"])
def test_force_sign_convention(model_key):
    """SPEC §2: a positive force pushes the sprung mass up and the unsprung mass down."""
    model = MODELS[model_key]()
    p = model.default_params()
    x0 = jnp.zeros((model.n_state,))
    zero_road = jnp.zeros((model.n_corners,))
    if model_key == "qc":
        d = np.asarray(model.derivative(p, x0, jnp.array([100.0]), zero_road))
        np.testing.assert_allclose(d[2:], [100.0 / 240.0, -100.0 / 36.0], rtol=1e-14)
        return
    d = np.asarray(model.derivative(p, x0, jnp.array([100.0, 0.0]), zero_road))
    # heave up, roll positive (left side up), left wheel down, right wheel untouched
    np.testing.assert_allclose(
        d[4:], [100.0 / 575.0, 0.765 * 100.0 / 531.0, -100.0 / 60.0, 0.0], rtol=1e-14, atol=1e-15
    )
    out = model.outputs(p, x0, jnp.array([100.0, 0.0]), zero_road)
    alpha, beta = 0.765**2 / 531.0 + 1 / 575.0, 1 / 575.0 - 0.765 * 0.77 / 531.0
    np.testing.assert_allclose(out["body_acc"], [100.0 * alpha, 100.0 * beta], rtol=1e-13)


@pytest.mark.parametrize("model_key", ["qc", "fa", "fa_lin"])
def test_static_equilibria(model_key):
    """Road raised by h under every wheel: everything up by h; a constant force F: the
    suspension extends by F/k_s, the wheel stays put (the tire carries no extra load)."""
    model = MODELS[model_key]()
    p = ASYMMETRIC if model_key != "qc" else QuarterCarParams()
    h = 0.035
    nc = model.n_corners
    if model_key == "qc":
        raised = jnp.array([h, h, 0.0, 0.0])
        f = 300.0
        extended = jnp.array([f / p.spring_stiffness, 0.0, 0.0, 0.0])
    else:
        raised = jnp.array([h, 0.0, h, h, 0.0, 0.0, 0.0, 0.0])
        f = 300.0
        # equal corner forces on unequal springs: corners up by F/k_si, so the body rolls
        dl, dr = f / p.spring_stiffness_left, f / p.spring_stiffness_right
        a, b = p.half_track_left, p.half_track_right
        sin_phi = (dl - dr) / (a + b)
        phi = sin_phi if model_key == "fa_lin" else np.arcsin(sin_phi)
        z = dl - a * sin_phi
        extended = jnp.array([z, phi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    zero, force = jnp.zeros((nc,)), jnp.full((nc,), f)
    np.testing.assert_allclose(
        model.derivative(p, raised, zero, jnp.full((nc,), h)), 0.0, atol=1e-10
    )
    np.testing.assert_allclose(model.derivative(p, extended, force, zero), 0.0, atol=1e-10)


def test_static_tire_loads():
    qc = quarter_car()
    np.testing.assert_allclose(qc.static_tire_load(QuarterCarParams()), [276.0 * GRAVITY])
    fa = front_axle()
    p = ASYMMETRIC
    loads = np.asarray(fa.static_tire_load(p))
    # moments about the CG balance, and the total carries everything
    body = loads - GRAVITY * fa_arrays(p)["m_u"]
    np.testing.assert_allclose(body[0] * 0.70, body[1] * 0.80, rtol=1e-14)
    np.testing.assert_allclose(loads.sum(), GRAVITY * (575.0 + 55.0 + 65.0), rtol=1e-14)


# --------------------------------------------------------------------- linearisation


def undamped(p):
    return dataclasses.replace(p, **{f: 0.0 for f in dir(p) if f.startswith("damping")})


def quarter_car_exact_frequencies(ms, mu, ks, kt):
    """Roots of det(K - w^2 M) = ms mu w^4 - (ks mu + (ks + kt) ms) w^2 + ks kt, rad/s."""
    w2 = np.roots([ms * mu, -(ks * mu + (ks + kt) * ms), ks * kt])
    return np.sort(np.sqrt(w2.real))


def test_quarter_car_natural_frequencies():
    p = undamped(QuarterCarParams())
    a, _, _ = jitted("qc", "linearise")(p)
    eig = np.linalg.eigvals(np.asarray(a))
    assert np.max(np.abs(eig.real)) < 1e-9  # undamped: purely imaginary
    w = np.sort(np.abs(eig))
    np.testing.assert_allclose(w[0::2], w[1::2], rtol=1e-12)  # conjugate pairs
    exact = quarter_car_exact_frequencies(240.0, 36.0, 16000.0, 160000.0)
    np.testing.assert_allclose(w[0::2], exact, rtol=1e-10)
    # SPEC §3.1's decoupled approximations (exact only as m_u/m_s, k_s/k_t -> 0): here
    # 0.1 % off for the body and 0.06 % off for the wheel, so a 1 % tolerance.
    rr = 16000.0 * 160000.0 / (16000.0 + 160000.0)
    approx = np.array([np.sqrt(rr / 240.0), np.sqrt((16000.0 + 160000.0) / 36.0)])
    np.testing.assert_allclose(w[0::2], approx, rtol=1e-2)
    assert not np.allclose(w[0::2], approx, rtol=1e-5)  # they are approximations


@pytest.mark.parametrize("params", [FrontAxleParams(), ASYMMETRIC], ids=["thesis", "asym"])
def test_front_axle_natural_frequencies(params):
    """|eig(A)| with no damping against sqrt(eig(M^-1 K)), K the Hessian of the potential."""
    p = undamped(params)
    a, _, _ = jitted("fa", "linearise")(p)
    eig = np.linalg.eigvals(np.asarray(a))
    assert np.max(np.abs(eig.real)) < 1e-8
    w = np.sort(np.abs(eig))[0::2]
    arr = fa_arrays(p)
    ah, bh = p.half_track_left, p.half_track_right
    # small-angle potential in q = [z, phi, z_ul, z_ur]: corners z + a phi, z - b phi
    g = np.array([[1.0, ah, -1.0, 0.0], [1.0, -bh, 0.0, -1.0]])  # suspension deflections
    h = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])  # tire deflections
    stiff = g.T @ np.diag(arr["k_s"]) @ g + h.T @ np.diag(arr["k_t"]) @ h
    mass = np.diag([p.sprung_mass, p.roll_inertia, *arr["m_u"]])
    w2 = np.linalg.eigvals(np.linalg.solve(mass, stiff))
    np.testing.assert_allclose(w, np.sort(np.sqrt(w2.real)), rtol=1e-10)


def thesis_relative_basis(p):
    """(A, B, E) of SPEC §3.2 written directly in x = [x1..x8] with alpha, beta, gamma."""
    arr = fa_arrays(p)
    ah, bh, ms, j = p.half_track_left, p.half_track_right, p.sprung_mass, p.roll_inertia
    alpha, beta, gamma = ah**2 / j + 1 / ms, 1 / ms - ah * bh / j, bh**2 / j + 1 / ms
    e = np.eye(8)
    (ksl, ksr), (csl, csr) = arr["k_s"], arr["c_s"]
    (ktl, ktr), (mul, mur) = arr["k_t"], arr["m_u"]
    fl = -ksl * e[0] - csl * (e[1] - e[3])  # F_l = fl . x + u_l
    fr = -ksr * e[4] - csr * (e[5] - e[7])
    a = np.stack(
        [
            e[1] - e[3],
            alpha * fl + beta * fr,
            e[3],
            (-fl - ktl * e[2]) / mul,
            e[5] - e[7],
            beta * fl + gamma * fr,
            e[7],
            (-fr - ktr * e[6]) / mur,
        ]
    )
    b = np.zeros((8, 2))
    b[1], b[3], b[5], b[7] = [alpha, beta], [-1 / mul, 0.0], [beta, gamma], [0.0, -1 / mur]
    road = np.zeros((8, 2))
    road[2, 0] = road[6, 1] = -1.0  # x3 = z_ul - z_rl, x7 = z_ur - z_rr
    return a, b, road, (alpha, beta, gamma)


@pytest.mark.parametrize("linear", [False, True])
@pytest.mark.parametrize("params", [FrontAxleParams(), ASYMMETRIC], ids=["thesis", "asym"])
def test_front_axle_linearisation_matches_thesis(linear, params):
    lin = jitted("fa_lin" if linear else "fa", "linearise")
    a, b, e = (np.asarray(m) for m in lin(params))
    a_ref, b_ref, e_ref, (alpha, beta, gamma) = thesis_relative_basis(params)
    scale = np.max(np.abs(a_ref))
    np.testing.assert_allclose(a, a_ref, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-16)
    np.testing.assert_array_equal(e, e_ref)
    # the corner-acceleration structure of SPEC §3.2, rows of body corner velocity
    np.testing.assert_allclose(b[1], [alpha, beta], rtol=1e-12)
    np.testing.assert_allclose(b[5], [beta, gamma], rtol=1e-12)
    if params is not ASYMMETRIC:  # thesis numbers
        np.testing.assert_allclose(
            [alpha, beta, gamma],
            [0.765**2 / 531 + 1 / 575, 1 / 575 - 0.765 * 0.77 / 531, 0.77**2 / 531 + 1 / 575],
            rtol=1e-15,
        )


def central_jacobian(f, x, eps):
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((np.asarray(f(x + d)) - np.asarray(f(x - d))) / (2 * eps))
    return np.stack(cols, axis=1)


LINEARISE_CASES = {
    "qc": (
        QuarterCarParams(),
        # x = [z_s - z_u, z_s', z_u - z_r, z_u'] = T q + S z_r
        np.array([[1, -1, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float),
        np.array([[0.0], [0.0], [-1.0], [0.0]]),
    ),
    "fa": (
        ASYMMETRIC,
        np.array(
            [
                [1, 0.70, -1, 0, 0, 0, 0, 0],
                [0, 0, 0, 0, 1, 0.70, 0, 0],
                [0, 0, 1, 0, 0, 0, 0, 0],
                [0, 0, 0, 0, 0, 0, 1, 0],
                [1, -0.80, 0, -1, 0, 0, 0, 0],
                [0, 0, 0, 0, 1, -0.80, 0, 0],
                [0, 0, 0, 1, 0, 0, 0, 0],
                [0, 0, 0, 0, 0, 0, 0, 1],
            ],
            float,
        ),
        np.array([[0, 0], [0, 0], [-1, 0], [0, 0], [0, 0], [0, 0], [0, -1], [0, 0]], float),
    ),
}


@pytest.mark.parametrize("case", ["qc", "fa"])
def test_linearisation_matches_finite_differences(case):
    """A = T J_q T^-1, B = T J_u, and the road-displacement residual T J_r - A S vanishes,
    with J the central-difference Jacobians of the (nonlinear) model's derivative at rest."""
    p, t, s = LINEARISE_CASES[case]
    derivative = jitted(case, "derivative")
    nq, nc = t.shape[0], s.shape[1]
    q0, u0, r0 = np.zeros(nq), np.zeros(nc), np.zeros(nc)

    def deriv(q, u, r):
        return derivative(p, jnp.asarray(q), jnp.asarray(u), jnp.asarray(r))

    jq = central_jacobian(lambda q: deriv(q, u0, r0), q0, 1e-6)
    ju = central_jacobian(lambda u: deriv(q0, u, r0), u0, 1.0)
    jr = central_jacobian(lambda r: deriv(q0, u0, r), r0, 1e-6)
    a, b, e = (np.asarray(m) for m in jitted(case, "linearise")(p))
    a_fd = t @ jq @ np.linalg.inv(t)
    np.testing.assert_allclose(a, a_fd, rtol=1e-7, atol=1e-7 * np.max(np.abs(a)))
    np.testing.assert_allclose(b, t @ ju, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(e, s)
    residual = t @ jr - a @ s
    assert np.max(np.abs(residual)) < 1e-7 * np.max(np.abs(a))


def frequency_response(a_cl, e_col, w):
    """Complex state amplitude for the road z_r = exp(i w t) (its velocity i w z_r enters via E)."""
    return np.linalg.solve(1j * w * np.eye(a_cl.shape[0]) - a_cl, e_col * 1j * w)


def test_quarter_car_invariant_points_in_frequency():
    """SPEC §7 (Hedrick & Butsuen): for any linear force between the masses, |a_s / z_r| = k_t/m_s
    at sqrt(k_t/m_u) and |(z_s - z_u) / z_r| = (m_s + m_u)/m_s at sqrt(k_t/(m_s + m_u))."""
    ms, mu, kt = 240.0, 36.0, 160000.0
    w_hop, w_defl = np.sqrt(kt / mu), np.sqrt(kt / (ms + mu))
    # state feedbacks u = -K x in x = [defl, z_s', z_u - z_r, z_u']: none, skyhook,
    # extra stiffness and damping, groundhook, and an arbitrary full-state gain
    gains = [
        [0, 0, 0, 0],
        [0, 2000, 0, 0],
        [5000, 1500, 0, -1500],
        [0, 0, 0, -1000],
        [3000, 2500, -2000, -1000],
    ]
    acc_gain, defl_gain = [], []
    for damping in (300.0, 980.0, 3000.0):
        a, b, e = (
            np.asarray(m) for m in jitted("qc", "linearise")(QuarterCarParams(damping=damping))
        )
        for k in gains:
            a_cl = a - b @ np.array([k], float)
            assert np.all(np.linalg.eigvals(a_cl).real < 0)

            x_hop = frequency_response(a_cl, e[:, 0], w_hop)
            acc_gain.append(abs(a_cl[1] @ x_hop))  # z_s'' = row of z_s' in A_cl (E row is 0)
            defl_gain.append(abs(frequency_response(a_cl, e[:, 0], w_defl)[0]))
    np.testing.assert_allclose(acc_gain, kt / ms, rtol=1e-10)
    np.testing.assert_allclose(defl_gain, (ms + mu) / ms, rtol=1e-10)


# ------------------------------------------------------------------- simulations


def total_energy(model_key, p, out):
    """Kinetic + spring + tire potential energy (J) from the simulation outputs."""
    if model_key == "qc":
        vs = out["body_velocity"][:, 0]
        vu = vs - out["susp_velocity"][:, 0]
        return (
            0.5 * p.sprung_mass * vs**2
            + 0.5 * p.unsprung_mass * vu**2
            + 0.5 * p.spring_stiffness * out["susp_deflection"][:, 0] ** 2
            + 0.5 * p.tire_stiffness * out["tire_deflection"][:, 0] ** 2
        )
    arr = fa_arrays(p)
    a, b = p.half_track_left, p.half_track_right
    v_corner = out["body_velocity"]
    v_heave = (b * v_corner[:, 0] + a * v_corner[:, 1]) / (a + b)  # z' +- a cos(phi) phi'
    v_wheel = v_corner - out["susp_velocity"]
    kinetic = (
        0.5 * p.sprung_mass * v_heave**2
        + 0.5 * p.roll_inertia * out["roll_rate"] ** 2
        + 0.5 * np.sum(arr["m_u"][None, :] * v_wheel**2, axis=1)
    )
    potential = 0.5 * np.sum(arr["k_s"][None, :] * out["susp_deflection"] ** 2, axis=1)
    potential += 0.5 * np.sum(arr["k_t"][None, :] * out["tire_deflection"] ** 2, axis=1)
    return kinetic + potential


ENERGY_CASES = {
    "qc": (QuarterCarParams(), [0.02, -0.005, 0.1, -0.3]),
    "fa": (ASYMMETRIC, [0.02, 0.15, -0.005, 0.004, 0.1, -0.4, 0.3, -0.1]),
    "fa_lin": (ASYMMETRIC, [0.02, 0.15, -0.005, 0.004, 0.1, -0.4, 0.3, -0.1]),
}


@pytest.mark.parametrize("model_key", ["qc", "fa", "fa_lin"])
def test_energy_conserved_without_damping(model_key):
    params, x0 = ENERGY_CASES[model_key]
    p = undamped(params)
    nc = 1 if model_key == "qc" else 2
    res = run_sim(model_key, p, jnp.zeros((2 * N_STEPS + 1, nc)), x0=x0)
    energy = total_energy(model_key, p, res.outputs)
    drift = np.max(np.abs(energy / energy[0] - 1.0))
    # RK4 loses ~ (w dt)^6 / 72 of a mode's energy per step: ~1e-6 over 3 s for the wheel hop
    assert drift < 1e-5, drift
    assert np.ptp(res.outputs["susp_deflection"]) > 1e-3  # it did move


def test_energy_balance_with_damping():
    """With damping, E(0) - E(t) = integral of c (z_s' - z_u')^2 dt (Simpson's rule)."""
    p = QuarterCarParams()
    res = run_sim("qc", p, jnp.zeros((2 * N_STEPS + 1, 1)), x0=[0.02, -0.005, 0.1, -0.3])
    energy = total_energy("qc", p, res.outputs)
    power = p.damping * res.outputs["susp_velocity"][:, 0] ** 2
    dissipated = cumulative_simpson(power, dx=DT, initial=0.0)
    assert energy[-1] < 1e-3 * energy[0]
    np.testing.assert_allclose(energy[0] - energy, dissipated, atol=1e-5 * energy[0])


def settle_params(model_key, **changes):
    # damping raised to about critical (the equilibrium does not depend on it) so that 3 s
    # settle to ~1e-7 m
    if model_key == "qc":
        return QuarterCarParams(damping=2500.0, **changes)
    return FrontAxleParams(damping_left=4500.0, damping_right=4500.0, **changes)


@pytest.mark.parametrize("model_key", ["qc", "fa", "fa_lin"])
def test_step_settles_at_step_height(model_key):
    h = 0.035
    nc = 1 if model_key == "qc" else 2
    r = ramp(T_GRID, h, 0.2, 0.1)
    res = run_sim(model_key, settle_params(model_key), road(*([r] * nc)))
    out = res.outputs
    # measured: body 5.9e-8 m (qc), 5.0e-9 m (fa); wheel and tire 1.2e-9 m
    np.testing.assert_allclose(out["body_displacement"][-1], h, atol=2e-7)
    np.testing.assert_allclose(out["wheel_displacement"][-1], h, atol=1e-7)
    np.testing.assert_allclose(out["tire_deflection"][-1], 0.0, atol=1e-8)
    np.testing.assert_allclose(out["susp_deflection"][-1], 0.0, atol=2e-7)
    if model_key == "qc":
        assert np.max(out["body_displacement"]) > h  # zeta = 0.67 still overshoots
    else:
        assert abs(out["roll"][-1]) < 1e-7


def test_front_axle_roll_symmetry_and_sign():
    h = 0.05
    r = ramp(T_GRID, h, 0.2, 0.1)
    zero = np.zeros_like(r)
    sym = dataclasses.replace(FrontAxleParams(), half_track_right=0.765)
    # same step under both wheels of a symmetric axle: no roll at all
    both = run_sim("fa", sym, road(r, r)).outputs
    assert np.max(np.abs(both["roll"])) < 1e-12
    np.testing.assert_allclose(both["body_displacement"][:, 0], both["body_displacement"][:, 1])
    # one-sided steps: left up => phi > 0, mirrored exactly by a right step
    left = run_sim("fa", sym, road(r, zero)).outputs
    right = run_sim("fa", sym, road(zero, r)).outputs
    k_peak = np.argmax(np.abs(left["roll"]))
    assert left["roll"][k_peak] > 0.01
    np.testing.assert_allclose(right["roll"], -left["roll"], atol=1e-14)
    # ... and it settles with the body corners on the road: sin(phi) = h / (a + b)
    s = settle_params("fa")
    for model_key, expected in (("fa", np.arcsin(h / 1.535)), ("fa_lin", h / 1.535)):
        settled = run_sim(model_key, s, road(r, zero)).outputs
        np.testing.assert_allclose(settled["roll"][-1], expected, rtol=1e-5)  # measured 7.6e-7
        np.testing.assert_allclose(settled["body_displacement"][-1], [h, 0.0], atol=1e-7)
    # the thesis's axle is not symmetric (a = 0.765, b = 0.77): the same step rolls it a little
    thesis_both = run_sim("fa", FrontAxleParams(), road(r, r)).outputs
    thesis_left = run_sim("fa", FrontAxleParams(), road(r, zero)).outputs
    assert 0.0 < np.max(np.abs(thesis_both["roll"])) < 0.01 * np.max(thesis_left["roll"])


# ----------------------------------------------------------------------- options


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_liftoff_identical_while_tire_loaded(model_key):
    nc = 1 if model_key == "qc" else 2
    model = MODELS[model_key]()
    p = model.default_params()
    cols = [bump(T_GRID, 0.01, 0.2, 0.2)] + [bump(T_GRID, 0.005, 0.3, 0.3)] * (nc - 1)
    off = run_sim(model_key, p, road(*cols), "skyhook", SkyhookParams())
    on = run_sim(model_key, p, road(*cols), "skyhook", SkyhookParams(), tire_liftoff=True)
    static = np.asarray(model.static_tire_load(p))
    assert np.min(off.outputs["tire_load"] + static[None, :]) > 0.2 * np.min(static)
    for key in ("body_displacement", "wheel_displacement", "tire_load", "force"):
        scale = np.max(np.abs(off.outputs[key]))
        np.testing.assert_allclose(on.outputs[key], off.outputs[key], rtol=0, atol=1e-10 * scale)


@pytest.mark.parametrize("model_key", ["qc", "fa"])
def test_liftoff_on_a_big_bump(model_key):
    """A 10 cm, 0.1 s bump throws the wheel: with lift-off the tire load stays >= 0 and the
    wheel leaves the ground (tire extended past its free length, z_u - z_r > F_static / k_t)."""
    nc = 1 if model_key == "qc" else 2
    model = MODELS[model_key]()
    p = model.default_params()
    cols = [bump(T_GRID, 0.10, 0.2, 0.1)] * nc
    static = np.asarray(model.static_tire_load(p))
    k_t = np.array([p.tire_stiffness] if model_key == "qc" else fa_arrays(p)["k_t"])
    off = run_sim(model_key, p, road(*cols)).outputs
    on = run_sim(model_key, p, road(*cols), tire_liftoff=True).outputs
    # the linear tire would pull the wheel down (negative total load) ...
    assert np.min(off["tire_load"] + static[None, :]) < -0.5 * np.min(static)
    # ... the lift-off tire never does (softplus width 10 N)
    total = on["tire_load"] + static[None, :]
    assert np.min(total) >= -1e-9
    airborne = on["tire_deflection"] > (static / k_t)[None, :]
    assert np.all(np.sum(airborne, axis=0) > 10)  # > 10 ms in the air
    assert np.max(total[airborne]) < 10.0 * p.liftoff_smoothing
    # free flight: no tire force, so the wheel goes higher than with the tire pulling it down
    assert np.max(on["wheel_displacement"]) > np.max(off["wheel_displacement"])
    assert np.all(np.isfinite(on["body_acc"]))


@pytest.mark.parametrize("model_key", ["qc", "fa"])
@pytest.mark.parametrize("mode", ["clip", "smooth"])
def test_force_limit(model_key, mode):
    nc = 1 if model_key == "qc" else 2
    model = MODELS[model_key]()
    limit = 500.0
    p = dataclasses.replace(model.default_params(), force_limit=limit)
    gain = SkyhookParams(jnp.asarray(2.0e4))  # commands well beyond the limit on this bump
    cols = [bump(T_GRID, 0.05, 0.2, 0.3)] + [bump(T_GRID, 0.03, 0.25, 0.3)] * (nc - 1)
    out = run_sim(model_key, p, road(*cols), "skyhook", gain, force_limit=mode).outputs
    force = out["force"]
    command = -2.0e4 * out["body_velocity"]  # the skyhook command at each t_k
    assert np.max(np.abs(command)) > 2.0 * limit
    if mode == "clip":
        np.testing.assert_allclose(force, np.clip(command, -limit, limit), rtol=1e-12, atol=1e-9)
        assert np.max(np.abs(force)) == pytest.approx(limit, rel=1e-15)
    else:
        assert np.max(np.abs(force)) <= limit * (1.0 + 1e-14)  # bounded up to round-off
        assert np.max(np.abs(force)) > 0.99 * limit
        inside = np.abs(command) < 0.7 * limit
        np.testing.assert_allclose(force[inside], command[inside], atol=1e-3)
        big = np.abs(command) > 1e-6
        assert np.all(np.sign(force[big]) == np.sign(command[big]))


@pytest.mark.parametrize("model_key", ["qc", "fa"])
@pytest.mark.parametrize("tau", [0.01, 0.05])
def test_actuator_lag_is_first_order(model_key, tau):
    nc = 1 if model_key == "qc" else 2
    p = settle_params(model_key, actuator_time_constant=tau)
    f0 = 400.0
    out = run_sim(
        model_key, p, jnp.zeros((2 * N_STEPS + 1, nc)), "constant", f0, actuator_lag=True
    ).outputs
    expected = f0 * (1.0 - np.exp(-T_STEP / tau))
    np.testing.assert_allclose(out["force"], np.stack([expected] * nc, axis=1), atol=1e-6 * f0)
    # the lagged force drives the body: after 3 s the suspension sits extended by F/k_s
    k_s = p.spring_stiffness if model_key == "qc" else fa_arrays(p)["k_s"]
    np.testing.assert_allclose(out["susp_deflection"][-1], f0 / k_s, rtol=1e-5)


def test_actuator_lag_with_clip_saturates():
    p = QuarterCarParams()
    zero_road = jnp.zeros((2 * N_STEPS + 1, 1))
    out = run_sim("qc", p, zero_road, "constant", 2000.0, actuator_lag=True, force_limit="clip")
    out = out.outputs
    expected = p.force_limit * (1.0 - np.exp(-T_STEP / p.actuator_time_constant))
    np.testing.assert_allclose(out["force"][:, 0], expected, atol=1e-6 * p.force_limit)
