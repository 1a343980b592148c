"""An independent reference for the full car (7 DOF), written from first principles.

The reference here was built from the conventions in docs/MODELS.md ("Full car") and the
field names of ``FullCarParams`` only, not from the equations in ``suspjax/models/full_car.py``.

Coordinates ``q = [z, θ, φ, z_u1, z_u2, z_u3, z_u4]`` (m, rad, rad, m), displacements
positive up from static equilibrium, pitch ``θ`` positive nose up, roll ``φ`` positive left
side up, corners 1..4 = front left, front right, rear left, rear right. Corner ``i`` is
``x_i`` ahead of the CG (``l_f``, ``l_f``, ``−l_r``, ``−l_r``) and ``y_i`` to its left
(``+a_f``, ``−b_f``, ``+a_r``, ``−b_r``, the per-corner half tracks). Small angles: the body
corner heights are ``z_si = z + x_i θ + y_i φ = g_iᵀ [z, θ, φ]`` with ``g_i = [1, x_i, y_i]``.

Energies (gravity cancels against the static preloads about equilibrium):

    T = ½ (M ż² + J_θ θ̇² + J_φ φ̇²) + ½ Σ m_ui ż_ui²
    V = ½ Σ k_si (z_si − z_ui)² + ½ Σ k_ti (z_ui − z_ri)²
    D = ½ Σ c_si (ż_si − ż_ui)²                         (Rayleigh dissipation)
    δW = Σ u_i (δz_si − δz_ui)    (actuator: pushes the body up, the wheel down)

Lagrange's equations give ``M q̈ + C q̇ + K q = F_road z_r + B_u u`` with

    M = diag(M, J_θ, J_φ, m_u1..m_u4)
    K = [[Σ k_si g_i g_iᵀ,  −[k_s1 g_1 … k_s4 g_4]],
         [−[k_si g_iᵀ]ᵢ,     diag(k_si + k_ti)     ]]
    C = the same with c_si in place of k_si and no tire term
    F_road = [0₃ₓ₄; diag(k_ti)],   B_u = [g_1 … g_4; −I₄]

i.e. with ``F_i = −k_si (z_si − z_ui) − c_si (ż_si − ż_ui) + u_i``:
``M z̈ = Σ F_i``, ``J_θ θ̈ = Σ x_i F_i``, ``J_φ φ̈ = Σ y_i F_i``,
``m_ui z̈_ui = −F_i − k_ti (z_ui − z_ri)``.

Checked here against the model: the ``linear=True`` right-hand side (1e-10 relative), the
nonlinear one at small angles (error ∝ angle²) and, at large angles, against the nonlinear
equations as documented; ``linearise()`` exactly (``A T = T A_q``, ``B = T B_q``, ...);
undamped and damped eigenvalues; the symmetric car's closed-form frequencies; the static
tire loads against statics (weight, pitch and per-axle roll moment balance).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from suspjax.models import GRAVITY
from suspjax.models.full_car import FULL_CAR_CORNERS, FullCarParams, full_car

CORNERS = ("front_left", "front_right", "rear_left", "rear_right")
SEEDS = (0, 1, 2, 3, 4)
N_SAMPLES = 8  # random states per parameter set; one fixed batch shape for every jit


# ----------------------------------------------------------------------------- reference


def corner(p, name):
    """Per-corner values of field ``name_<corner>`` in corner order, float64."""
    return np.array([float(getattr(p, f"{name}_{c}")) for c in CORNERS])


def geometry(p):
    """``(x, y)``: corner positions ahead of / left of the CG, m."""
    lf, lr = float(p.front_axle_distance), float(p.rear_axle_distance)
    x = np.array([lf, lf, -lr, -lr])
    y = np.array(
        [
            p.half_track_front_left,
            -p.half_track_front_right,
            p.half_track_rear_left,
            -p.half_track_rear_right,
        ],
        dtype=float,
    )
    return x, y


def reference_matrices(p):
    """``(M, C, K, F_road, B_u)`` of the small-angle 7-DOF model (module docstring)."""
    x, y = geometry(p)
    g = np.stack([np.ones(4), x, y])  # (3, 4): column i = d z_si / d (z, θ, φ)
    k_s, c_s, k_t = corner(p, "spring_stiffness"), corner(p, "damping"), corner(p, "tire_stiffness")

    def assemble(k, k_tire):
        out = np.zeros((7, 7))
        out[:3, :3] = g @ np.diag(k) @ g.T
        out[:3, 3:] = -g @ np.diag(k)
        out[3:, :3] = out[:3, 3:].T
        out[3:, 3:] = np.diag(k + k_tire)
        return out

    mass = np.diag(
        [p.sprung_mass, p.pitch_inertia, p.roll_inertia, *corner(p, "unsprung_mass")]
    ).astype(float)
    f_road = np.vstack([np.zeros((3, 4)), np.diag(k_t)])
    b_u = np.vstack([g, -np.eye(4)])
    return mass, assemble(c_s, 0.0), assemble(k_s, k_t), f_road, b_u


def reference_state_space(p):
    """Physical first-order form ``q̇ = A_q q + B_q u + E_q z_r``, ``q = [pos(7), vel(7)]``."""
    mass, damp, stiff, f_road, b_u = reference_matrices(p)
    m_inv = np.linalg.inv(mass)
    a_q = np.block([[np.zeros((7, 7)), np.eye(7)], [-m_inv @ stiff, -m_inv @ damp]])
    b_q = np.vstack([np.zeros((7, 4)), m_inv @ b_u])
    e_q = np.vstack([np.zeros((7, 4)), m_inv @ f_road])
    return a_q, b_q, e_q


def reference_derivative(p, state, command, road):
    """``d state/dt`` of the linear reference, batched over the leading axis."""
    a_q, b_q, e_q = reference_state_space(p)
    return state @ a_q.T + command @ b_q.T + road @ e_q.T


def documented_nonlinear_derivative(p, state, command, road):
    """The nonlinear equations exactly as docs/MODELS.md states them (sin/cos per angle)."""
    x, y = geometry(p)
    k_s, c_s, k_t = corner(p, "spring_stiffness"), corner(p, "damping"), corner(p, "tire_stiffness")
    m_u = corner(p, "unsprung_mass")
    z, th, ph, z_u = state[:, 0:1], state[:, 1:2], state[:, 2:3], state[:, 3:7]
    vz, vth, vph, v_u = state[:, 7:8], state[:, 8:9], state[:, 9:10], state[:, 10:14]
    z_s = z + x * np.sin(th) + y * np.sin(ph)
    v_s = vz + x * np.cos(th) * vth + y * np.cos(ph) * vph
    force = -k_s * (z_s - z_u) - c_s * (v_s - v_u) + command
    acc = np.concatenate(
        [
            force.sum(1, keepdims=True) / p.sprung_mass,
            np.cos(th) * (force * x).sum(1, keepdims=True) / p.pitch_inertia,
            np.cos(ph) * (force * y).sum(1, keepdims=True) / p.roll_inertia,
            (-force - k_t * (z_u - road)) / m_u,
        ],
        axis=1,
    )
    return np.concatenate([state[:, 7:], acc], axis=1)


def relative_maps(p):
    """``(T, S)``: the thesis's relative state ``x = T q + S z_r``, per corner
    ``[z_si − z_ui, ż_si, z_ui − z_ri, ż_ui]`` (docs/MODELS.md, "Linearisation")."""
    x, y = geometry(p)
    t = np.zeros((16, 14))
    s = np.zeros((16, 4))
    for i in range(4):
        g = np.array([1.0, x[i], y[i]])
        t[4 * i, :3], t[4 * i, 3 + i] = g, -1.0
        t[4 * i + 1, 7:10] = g
        t[4 * i + 2, 3 + i], s[4 * i + 2, i] = 1.0, -1.0
        t[4 * i + 3, 10 + i] = 1.0
    return t, s


def lever_rule_statics(p):
    """Static tire loads (N) from statics: the body's weight on the four suspensions with
    zero net force error, zero pitch moment about the CG and zero roll moment on each axle
    (no diagonal preload), plus each unsprung weight."""
    x, y = geometry(p)
    rows = np.array(
        [
            np.ones(4),  # Σ P_i = M g
            x,  # Σ x_i P_i = 0
            [y[0], y[1], 0.0, 0.0],  # front axle: y_FL P_FL + y_FR P_FR = 0
            [0.0, 0.0, y[2], y[3]],  # rear axle
        ]
    )
    body = np.linalg.solve(rows, np.array([p.sprung_mass * GRAVITY, 0.0, 0.0, 0.0]))
    return body + corner(p, "unsprung_mass") * GRAVITY


def zero_damping(p):
    return dataclasses.replace(p, **{f"damping_{c}": 0.0 for c in CORNERS})


# ----------------------------------------------------------------------------- inputs


def random_params(seed):
    """A car with every corner different (±25 % about the defaults), seeded."""
    rng = np.random.default_rng(seed)
    base = FullCarParams()
    scaled = {}
    for f in dataclasses.fields(base):
        if f.name in ("force_limit", "actuator_time_constant", "liftoff_smoothing"):
            continue
        scaled[f.name] = float(getattr(base, f.name)) * rng.uniform(0.75, 1.25)
    return FullCarParams(**scaled)


def random_inputs(seed, angle_scale=0.05):
    """``(state, command, road)``, batch ``N_SAMPLES``: m, rad, m/s, rad/s, N, m."""
    rng = np.random.default_rng(1000 + seed)
    pos = rng.normal(0.0, 0.02, (N_SAMPLES, 7))
    pos[:, 1:3] = rng.normal(0.0, angle_scale, (N_SAMPLES, 2))
    vel = rng.normal(0.0, 0.2, (N_SAMPLES, 7))
    command = rng.normal(0.0, 1000.0, (N_SAMPLES, 4))
    road = rng.normal(0.0, 0.03, (N_SAMPLES, 4))
    return np.concatenate([pos, vel], axis=1), command, road


@pytest.fixture(scope="module")
def models():
    """Jitted, batched right-hand sides and the jitted linearisation (one shape each)."""
    lin, nonlin = full_car(linear=True), full_car()
    assert lin.corner_names == FULL_CAR_CORNERS == CORNERS
    assert lin.n_state == nonlin.n_state == 14

    def batched(m):
        return jax.jit(jax.vmap(m.derivative, in_axes=(None, 0, 0, 0)))

    return {
        "linear": batched(lin),
        "nonlinear": batched(nonlin),
        "linearise": jax.jit(lin.linearise),
        "linearise_nonlinear": jax.jit(nonlin.linearise),
        "static_tire_load": jax.jit(lin.static_tire_load),
    }


def run(fn, p, state, command, road):
    return np.asarray(fn(p, jnp.asarray(state), jnp.asarray(command), jnp.asarray(road)))


# ----------------------------------------------------------------------------- right-hand side


@pytest.mark.parametrize("seed", SEEDS)
def test_linear_derivative_matches_reference(models, seed):
    p = FullCarParams() if seed == 0 else random_params(seed)
    state, command, road = random_inputs(seed, angle_scale=0.2)
    got = run(models["linear"], p, state, command, road)
    want = reference_derivative(p, state, command, road)
    np.testing.assert_array_equal(got[:, :7], state[:, 7:])  # d(pos)/dt = velocity, exactly
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


def test_linear_derivative_signs(models):
    """Spot signs a symmetric matrix cannot hide: a nose-up pitch lifts the front corners,
    a left-up roll the left ones, and an actuator pushes its body corner up."""
    p = FullCarParams()
    x, y = geometry(p)
    k_s = corner(p, "spring_stiffness")
    state = np.zeros((N_SAMPLES, 14))
    state[0, 1] = 0.01  # θ: front up → front springs extend, pull the front wheels up
    state[1, 2] = 0.01  # φ: left up
    command = np.zeros((N_SAMPLES, 4))
    command[2, 0] = 500.0  # front-left actuator
    got = run(models["linear"], p, state, command, np.zeros((N_SAMPLES, 4)))
    wheel_acc = got[:, 10:]
    np.testing.assert_allclose(wheel_acc[0], k_s * x * 0.01 / corner(p, "unsprung_mass"))
    np.testing.assert_allclose(wheel_acc[1], k_s * y * 0.01 / corner(p, "unsprung_mass"))
    assert got[2, 7] > 0 and got[2, 8] > 0 and got[2, 9] > 0  # up, nose up, left up
    assert wheel_acc[2, 0] < 0 and np.all(wheel_acc[2, 1:] == 0)


@pytest.mark.parametrize("seed", SEEDS)
def test_nonlinear_matches_documented_equations_at_large_angles(models, seed):
    p = FullCarParams() if seed == 0 else random_params(seed)
    state, command, road = random_inputs(seed, angle_scale=0.3)
    got = run(models["nonlinear"], p, state, command, road)
    want = documented_nonlinear_derivative(p, state, command, road)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
    # and it is far from the linear reference there, so the comparison can fail
    lin = reference_derivative(p, state, command, road)
    assert np.abs(got - lin).max() > 1e-3 * np.abs(lin).max()


@pytest.mark.parametrize("seed", SEEDS)
def test_nonlinear_tends_to_reference_as_angle_squared(models, seed):
    """With heave, wheels, rates, commands and roads fixed, the leading nonlinear terms
    (``x (cos θ − 1) θ̇`` in the corner velocity, ``(cos θ − 1) Σ x F`` in the moment, the
    same in φ) shrink like θ²: halving the angles divides the error by ≈ 4."""
    p = FullCarParams() if seed == 0 else random_params(seed)
    state, command, road = random_inputs(seed, angle_scale=1.0)
    angles = state[:, 1:3] / np.abs(state[:, 1:3]).max()  # unit-scale directions

    def error(scale):
        s = state.copy()
        s[:, 1:3] = scale * angles
        got = run(models["nonlinear"], p, s, command, road)
        want = reference_derivative(p, s, command, road)
        return np.abs(got - want).max(axis=1) / np.abs(want).max(axis=1)

    # the next terms are ∝ θ³ (x sin θ − x θ, and cos θ times the angle's own spring
    # force): 8 per halving, so the ratio tends to 4 like 4 (1 + O(θ)); at 2e-4 rad they
    # move it by < 2.5 %
    scales = (2e-4, 1e-4, 5e-5)
    errs = np.stack([error(a) for a in scales])
    ratios = errs[:-1] / errs[1:]
    np.testing.assert_allclose(ratios, 4.0, rtol=0.025)
    assert np.all(errs[0] < scales[0] ** 2)  # relative error of order θ²/2
    # tiny angles: the nonlinear model is the reference to rounding
    assert np.all(error(1e-7) < 1e-12)


# ----------------------------------------------------------------------------- linearise()


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("which", ["linearise", "linearise_nonlinear"])
def test_linearise_is_the_reference_in_relative_coordinates(models, seed, which):
    """``x = T q + S z_r``, so ``ẋ = T (A_q q + B_q u + E_q z_r) + S ż_r`` must equal
    ``A x + B u + E ż_r`` for every ``q, z_r, u, ż_r``: ``A T = T A_q``, ``A S = T E_q``,
    ``B = T B_q``, ``E = S``."""
    p = FullCarParams() if seed == 0 else random_params(seed)
    a, b, e = (np.asarray(m) for m in models[which](p))
    a_q, b_q, e_q = reference_state_space(p)
    t, s = relative_maps(p)
    scale = np.abs(t @ a_q).max()
    np.testing.assert_allclose(a @ t, t @ a_q, rtol=1e-10, atol=1e-11 * scale)
    np.testing.assert_allclose(a @ s, t @ e_q, rtol=1e-10, atol=1e-11 * scale)
    np.testing.assert_allclose(b, t @ b_q, rtol=1e-10, atol=1e-14 * np.abs(b).max())
    np.testing.assert_array_equal(e, s)


def match_eigenvalues(ref, got, rtol):
    """Assert that every reference eigenvalue has its own model eigenvalue within ``rtol``
    (relative to the largest); return the unmatched model eigenvalues."""
    got = list(got)
    tol = rtol * np.abs(ref).max()
    for lam in ref:
        j = int(np.argmin(np.abs(np.asarray(got) - lam)))
        assert abs(got[j] - lam) <= tol, (lam, got[j])
        got.pop(j)
    return np.asarray(got)


def undamped_frequencies(p):
    """Natural frequencies (rad/s) and mode shapes from ``K φ = ω² M φ``."""
    mass, _, stiff, _, _ = reference_matrices(p)
    w2, modes = scipy.linalg.eigh(stiff, mass)
    return np.sqrt(w2), modes


@pytest.mark.parametrize("seed", SEEDS)
def test_undamped_frequencies_match_linearise(models, seed):
    p = zero_damping(FullCarParams() if seed == 0 else random_params(seed))
    omega, _ = undamped_frequencies(p)
    lam = np.linalg.eigvals(np.asarray(models["linearise"](p)[0]))
    ref = np.concatenate([1j * omega, -1j * omega])
    extra = match_eigenvalues(ref, lam, rtol=1e-9)
    # the 16 relative states hold two directions the body cannot move in: eigenvalue 0
    assert extra.shape == (2,)
    assert np.all(np.abs(extra) < 1e-9 * omega.max())
    assert np.all(np.abs(lam.real) < 1e-9 * omega.max())  # undamped: on the imaginary axis


@pytest.mark.parametrize("seed", SEEDS)
def test_damped_eigenvalues_match_linearise(models, seed):
    p = FullCarParams() if seed == 0 else random_params(seed)
    a_q, _, _ = reference_state_space(p)
    ref = np.linalg.eigvals(a_q)
    lam = np.linalg.eigvals(np.asarray(models["linearise"](p)[0]))
    extra = match_eigenvalues(ref, lam, rtol=1e-9)
    assert extra.shape == (2,) and np.all(np.abs(extra) < 1e-9 * np.abs(ref).max())
    assert np.all(ref.real < 0)


def two_dof_frequencies(inertia, spring, wheel_inertia, tire):
    """Undamped ω (rad/s) of body–spring–wheel–tire: roots of
    ``I m ω⁴ − (I (K + K_t) + m K) ω² + K K_t = 0``."""
    b = inertia * (spring + tire) + wheel_inertia * spring
    disc = np.sqrt(b**2 - 4 * inertia * wheel_inertia * spring * tire)
    return np.sqrt(np.array([(b - disc), (b + disc)]) / (2 * inertia * wheel_inertia))


# Left/right symmetric, k_f l_f = k_r l_r (no heave–pitch spring coupling) and the wheels
# scaled with the springs (m_u/k_s and k_t/k_s the same front and rear): then heave, pitch,
# roll and wheel warp are exactly uncoupled modes, each a 2-DOF "quarter car".
SYM = FullCarParams(
    sprung_mass=1200.0,
    pitch_inertia=1700.0,
    roll_inertia=1000.0,
    front_axle_distance=1.25,
    rear_axle_distance=1.5,
    half_track_front_left=0.75,
    half_track_front_right=0.75,
    half_track_rear_left=0.8,
    half_track_rear_right=0.8,
    unsprung_mass_front_left=60.0,
    unsprung_mass_front_right=60.0,
    unsprung_mass_rear_left=50.0,
    unsprung_mass_rear_right=50.0,
    spring_stiffness_front_left=21000.0,  # 21000 · 1.25 = 17500 · 1.5
    spring_stiffness_front_right=21000.0,
    spring_stiffness_rear_left=17500.0,
    spring_stiffness_rear_right=17500.0,
    damping_front_left=0.0,
    damping_front_right=0.0,
    damping_rear_left=0.0,
    damping_rear_right=0.0,
    tire_stiffness_front_left=210000.0,
    tire_stiffness_front_right=210000.0,
    tire_stiffness_rear_left=175000.0,
    tire_stiffness_rear_right=175000.0,
)


def symmetric_closed_forms(p):
    """The symmetric car's seven frequencies (rad/s), by mode: each axle's two corners act
    as one (factor 2), the generalised wheel coordinate has the body mode's lever arms."""
    kf, kr = p.spring_stiffness_front_left, p.spring_stiffness_rear_left
    tf, tr = p.tire_stiffness_front_left, p.tire_stiffness_rear_left
    mf, mr = p.unsprung_mass_front_left, p.unsprung_mass_rear_left
    lf, lr = p.front_axle_distance, p.rear_axle_distance
    af, ar = p.half_track_front_left, p.half_track_rear_left

    def arms(lever_f, lever_r):
        sq_f, sq_r = 2 * lever_f**2, 2 * lever_r**2
        return kf * sq_f + kr * sq_r, mf * sq_f + mr * sq_r, tf * sq_f + tr * sq_r

    k, m, t = arms(1.0, 1.0)
    heave = two_dof_frequencies(p.sprung_mass, k, m, t)
    k, m, t = arms(lf, lr)
    pitch = two_dof_frequencies(p.pitch_inertia, k, m, t)
    k, m, t = arms(af, ar)
    roll = two_dof_frequencies(p.roll_inertia, k, m, t)
    warp = np.sqrt((kf + tf) / mf)  # body still, wheels in the k-weighted warp pattern
    return {"heave": heave, "pitch": pitch, "roll": roll, "warp": np.array([warp])}


def test_symmetric_car_closed_forms(models):
    p = SYM
    assert p.spring_stiffness_front_left * p.front_axle_distance == (
        p.spring_stiffness_rear_left * p.rear_axle_distance
    )
    forms = symmetric_closed_forms(p)
    closed = np.sort(np.concatenate(list(forms.values())))
    omega, modes = undamped_frequencies(p)
    np.testing.assert_allclose(omega, closed, rtol=1e-10)
    lam = np.linalg.eigvals(np.asarray(models["linearise"](p)[0]))
    match_eigenvalues(np.concatenate([1j * closed, -1j * closed]), lam, rtol=1e-9)

    # mode shapes: the heave modes have no pitch or roll, the pitch modes no heave
    for w in forms["heave"]:
        v = modes[:, np.argmin(np.abs(omega - w))]
        assert abs(v[1]) < 1e-9 * np.abs(v).max() and abs(v[2]) < 1e-9 * np.abs(v).max()
    for w in forms["pitch"]:
        v = modes[:, np.argmin(np.abs(omega - w))]
        assert abs(v[0]) < 1e-9 * np.abs(v).max() and abs(v[2]) < 1e-9 * np.abs(v).max()

    # the body-mode estimate from the series (ride) rates sqrt(K_series / I) neglects the
    # unsprung mass; the exact lower root lies just below it
    kf, tf = p.spring_stiffness_front_left, p.tire_stiffness_front_left
    kr, tr = p.spring_stiffness_rear_left, p.tire_stiffness_rear_left
    ride_f, ride_r = kf * tf / (kf + tf), kr * tr / (kr + tr)
    lf, lr = p.front_axle_distance, p.rear_axle_distance
    pitch_estimate = np.sqrt(2 * (ride_f * lf**2 + ride_r * lr**2) / p.pitch_inertia)
    assert 0.97 * pitch_estimate < forms["pitch"][0] < pitch_estimate


def test_symmetric_car_model_does_not_couple_heave_and_pitch(models):
    """On the model itself: a heave displacement of body and wheels makes no pitch
    acceleration, a pitch one (wheels at the same lever arms) no heave acceleration."""
    p = SYM
    x, _ = geometry(p)
    state = np.zeros((N_SAMPLES, 14))
    state[0, 0], state[0, 3:7] = 0.01, 0.004  # heave z, wheels ζ
    state[1, 1], state[1, 3:7] = 0.01, 0.004 * x  # pitch θ, wheels ψ x_i
    zeros = np.zeros((N_SAMPLES, 4))
    got = run(models["linear"], p, state, zeros, zeros)
    assert abs(got[0, 8]) < 1e-12 * abs(got[0, 7]) and abs(got[0, 7]) > 0
    assert abs(got[1, 7]) < 1e-12 * abs(got[1, 8]) and abs(got[1, 8]) > 0
    assert np.all(np.abs(got[:2, 9]) < 1e-12 * np.abs(got[:2, 7:9]).max())  # no roll


def test_default_car_documented_body_modes():
    """docs/MODELS.md: "roll 0.92 Hz, front bounce 1.11 Hz, rear bounce 1.20 Hz, wheel hop
    about 9.2 Hz". Those are the damped frequencies (imaginary parts of the poles, default
    damping); undamped they are 0.93, 1.12, 1.21 Hz."""
    p = FullCarParams()
    a_q, _, _ = reference_state_space(p)
    lam = np.linalg.eigvals(a_q)
    damped_hz = np.sort(lam.imag[lam.imag > 0]) / (2 * np.pi)
    np.testing.assert_allclose(damped_hz[:3], [0.92, 1.11, 1.20], atol=0.005)
    assert np.all(np.abs(damped_hz[3:] - 9.2) < 0.06)

    omega, modes = undamped_frequencies(p)
    np.testing.assert_allclose(omega[:3] / (2 * np.pi), [0.93, 1.12, 1.21], atol=0.005)
    # which mode is which: body corner heights g_iᵀ [z, θ, φ] of each mode shape
    x, y = geometry(p)
    corners = modes[:3].T @ np.stack([np.ones(4), x, y])  # (mode, corner)
    roll, front, rear = (np.abs(corners[k]) for k in range(3))
    c_roll = corners[0]
    assert np.sign(c_roll[0]) == -np.sign(c_roll[1])  # left and right opposite
    assert front[:2].min() > 10 * front[2:].max()  # dynamic index 1: front alone
    assert rear[2:].min() > 10 * rear[:2].max()
    assert roll.min() > 0


# ----------------------------------------------------------------------------- static loads


@pytest.mark.parametrize("seed", SEEDS)
def test_static_tire_loads_statics(models, seed):
    p = FullCarParams() if seed == 0 else random_params(seed)
    loads = np.asarray(models["static_tire_load"](p))
    x, y = geometry(p)
    m_u = corner(p, "unsprung_mass")
    body = loads - m_u * GRAVITY  # what the suspensions carry
    total = (p.sprung_mass + m_u.sum()) * GRAVITY
    np.testing.assert_allclose(loads.sum(), total, rtol=1e-13)
    np.testing.assert_allclose(body @ x, 0.0, atol=1e-12 * total)  # pitch about the CG
    np.testing.assert_allclose(body @ y, 0.0, atol=1e-12 * total)  # roll about the CG
    np.testing.assert_allclose(loads, lever_rule_statics(p), rtol=1e-13)
    # the lever rule in words: front axle M g l_r / L, split by the opposite half track
    wheelbase = p.front_axle_distance + p.rear_axle_distance
    front = p.sprung_mass * GRAVITY * p.rear_axle_distance / wheelbase
    fl = front * p.half_track_front_right / (p.half_track_front_left + p.half_track_front_right)
    np.testing.assert_allclose(body[0], fl, rtol=1e-13)
