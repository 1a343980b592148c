"""LQR: the Riccati solver against scipy and closed forms, its derivatives, the presets."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from suspjax.controllers import lqr
from suspjax.controllers.passive import passive
from suspjax.controllers.riccati import care_residual, solve_care, solve_continuous_lyapunov
from suspjax.models import front_axle, quarter_car
from suspjax.rollout import simulate

MODELS = {"quarter_car": quarter_car, "front_axle": front_axle}
DT = 1e-3
N_STEPS = 1000
STEP_HEIGHT = 0.05


def _rel(x, ref):
    return float(np.linalg.norm(np.asarray(x) - ref) / np.linalg.norm(ref))


def _random_spd(rng, n, scale=1.0):
    m = rng.normal(size=(n, n))
    return scale * (m @ m.T + 0.1 * np.eye(n))


@pytest.fixture(scope="module", params=list(MODELS))
def design(request):
    """Model, vehicle and the linearisation as numpy arrays."""
    model = MODELS[request.param]()
    vehicle = model.default_params()
    a, b, e = (np.asarray(m) for m in model.linearise(vehicle))
    return model, vehicle, a, b, e


@pytest.fixture(scope="module")
def jit_care():
    return jax.jit(solve_care)


def _weights(kind, model, vehicle, seed=0):
    nx, nu = 4 * model.n_corners, model.n_corners
    if kind == "thesis":
        return lqr.thesis_weights(model)
    if kind == "physical":
        return lqr.physical_weights(model, vehicle)
    if kind == "random":
        rng = np.random.default_rng(seed)
        return lqr.LQRWeights(_random_spd(rng, nx), _random_spd(rng, nu, 1e-6), None)
    raise ValueError(kind)


# --------------------------------------------------------------------------- forward solve


@pytest.mark.parametrize("kind", ["thesis", "physical", "random"])
def test_solve_care_matches_scipy(design, jit_care, kind):
    model, vehicle, a, b, _ = design
    q, r, n = (None if w is None else np.asarray(w) for w in _weights(kind, model, vehicle))
    ref = scipy.linalg.solve_continuous_are(a, b, q, r, s=n)
    x = jit_care(a, b, q, r, n)
    assert x.dtype == jnp.float64
    assert _rel(x, ref) < 1e-9
    np.testing.assert_allclose(
        np.asarray(x), np.asarray(x).T, rtol=0, atol=1e-12 * np.abs(ref).max()
    )
    # Residual no worse than scipy's own.
    res = np.abs(np.asarray(care_residual(a, b, q, r, x, n))).max()
    res_ref = np.abs(np.asarray(care_residual(a, b, q, r, ref, n))).max()
    assert res <= max(10.0 * res_ref, 1e-10 * np.abs(ref).max())


def test_solve_care_random_systems_match_scipy(jit_care):
    """Unstable, badly scaled random systems with random SPD weights and cross terms."""
    rng = np.random.default_rng(1)
    for nx, nu in [(2, 1), (4, 2), (8, 2), (6, 3)]:
        scale = np.exp2(rng.integers(-6, 7, size=nx))
        a = rng.normal(size=(nx, nx)) * scale[:, None] / scale[None, :]
        b = rng.normal(size=(nx, nu)) * scale[:, None]
        q = _random_spd(rng, nx)
        r = _random_spd(rng, nu)
        # A cross term that keeps [[Q, N], [Nᵀ, R]] positive definite.
        n = 0.3 * np.linalg.cholesky(q) @ rng.normal(size=(nx, nu)) @ np.linalg.cholesky(r).T / nx
        ref = scipy.linalg.solve_continuous_are(a, b, q, r, s=n)
        assert _rel(jit_care(a, b, q, r, n), ref) < 1e-9
        assert (
            _rel(jit_care(a, b, q, r, None), scipy.linalg.solve_continuous_are(a, b, q, r)) < 1e-9
        )


@pytest.mark.parametrize(
    "a, b, q, r", [(-3.0, 2.0, 5.0, 0.5), (1.5, 0.1, 2.0, 1.0), (0.0, 1.0, 1.0, 1e-4)]
)
def test_scalar_closed_form(a, b, q, r):
    x = solve_care(
        jnp.full((1, 1), a), jnp.full((1, 1), b), jnp.full((1, 1), q), jnp.full((1, 1), r)
    )
    expected = (a + np.sqrt(a**2 + b**2 * q / r)) * r / b**2
    np.testing.assert_allclose(float(x[0, 0]), expected, rtol=1e-12)


def test_cross_term_matches_scipy(design, jit_care):
    model, vehicle, a, b, _ = design
    weights = lqr.physical_weights(model, vehicle)
    q, r, n = (np.asarray(w) for w in weights)
    assert np.abs(n).max() > 0
    ref = scipy.linalg.solve_continuous_are(a, b, q, r, s=n)
    assert _rel(jit_care(a, b, q, r, n), ref) < 1e-9
    # The cross term matters: dropping it gives a different answer.
    assert _rel(scipy.linalg.solve_continuous_are(a, b, q, r), ref) > 1e-3


def test_float32_solve_is_accurate_to_single_precision(design):
    model, vehicle, a, b, _ = design
    q, r, _ = (None if w is None else np.asarray(w) for w in lqr.thesis_weights(model))
    ref = scipy.linalg.solve_continuous_are(a, b, q, r)
    x = solve_care(*(jnp.asarray(m, jnp.float32) for m in (a, b, q, r)))
    assert x.dtype == jnp.float32
    assert _rel(x, ref) < 1e-3


def test_lyapunov_matches_scipy(design):
    _, _, a, _, e = design
    rng = np.random.default_rng(2)
    q = _random_spd(rng, a.shape[0])
    np.testing.assert_allclose(
        np.asarray(solve_continuous_lyapunov(a, q)),
        scipy.linalg.solve_continuous_lyapunov(a, q),
        rtol=1e-9,
        atol=1e-12 * np.abs(scipy.linalg.solve_continuous_lyapunov(a, q)).max(),
    )


def test_bad_shapes_raise():
    eye = jnp.eye(2)
    with pytest.raises(ValueError):
        solve_care(eye, jnp.ones((3, 1)), eye, jnp.eye(1))
    with pytest.raises(ValueError):
        solve_care(eye, jnp.ones((2, 1)), eye, jnp.eye(1), jnp.ones((2, 2)))


# --------------------------------------------------------------------------- derivatives


def _central_difference(f, x, direction, h):
    return (f(x + h * direction) - f(x - h * direction)) / (2.0 * h)


@pytest.fixture(scope="module")
def care_problem():
    """Front-axle problem with a cross term; a smooth scalar of X and one of K, jitted.

    Returns, per scalar, ``(value, gradients, jvp)``: the jitted function, its reverse-mode
    gradients with respect to all five arguments, and a jitted forward-mode ``jvp``.
    """
    model = front_axle()
    vehicle = model.default_params()
    a, b, _ = model.linearise(vehicle)
    q, r, n = lqr.physical_weights(model, vehicle)
    args = (a, b, q, r, n)
    rng = np.random.default_rng(3)
    weight_x = jnp.asarray(rng.normal(size=(8, 8)))
    weight_k = jnp.asarray(rng.normal(size=(2, 8)))

    def of_x(a, b, q, r, n):
        x = solve_care(a, b, q, r, n)
        return jnp.sum(weight_x * x) / jnp.sum(jnp.abs(weight_x))

    def of_k(a, b, q, r, n):
        x = solve_care(a, b, q, r, n)
        k = jnp.linalg.solve(r, b.T @ x + n.T)
        return jnp.sum(weight_k * k) + jnp.sum(k**2) * 1e-6

    scalars = {}
    for name, f in (("of_x", of_x), ("of_k", of_k)):
        grads = jax.jit(jax.grad(f, argnums=(0, 1, 2, 3, 4)))(*args)
        jvp = jax.jit(lambda primals, tangents, f=f: jax.jvp(f, primals, tangents)[1])
        scalars[name] = (jax.jit(f), grads, jvp)
    return args, scalars, rng


@pytest.mark.parametrize("which", ["of_x", "of_k"])
@pytest.mark.parametrize("argnum, name", [(0, "A"), (1, "B"), (2, "Q"), (3, "R"), (4, "N")])
def test_gradients_against_finite_differences(care_problem, which, argnum, name):
    args, scalars, rng = care_problem
    f, grads, jvp = scalars[which]
    arg = args[argnum]
    # Relative perturbation of every entry (structural zeros get a small absolute one).
    direction = jnp.asarray(rng.normal(size=arg.shape)) * (jnp.abs(arg) + 1e-3 * jnp.abs(arg).max())
    if name in ("Q", "R"):
        direction = 0.5 * (direction + direction.T)

    def along(v):
        return f(*(v if i == argnum else w for i, w in enumerate(args)))

    fd = _central_difference(along, arg, direction, 1e-6)
    analytic = jnp.sum(grads[argnum] * direction)
    np.testing.assert_allclose(float(analytic), float(fd), rtol=2e-6, atol=1e-9 * abs(float(fd)))
    # Forward mode agrees with reverse mode.
    tangents = tuple(direction if i == argnum else jnp.zeros_like(w) for i, w in enumerate(args))
    np.testing.assert_allclose(float(jvp(args, tangents)), float(analytic), rtol=1e-9)


def test_gradient_of_gain_wrt_weights_through_lqr_gain():
    """The tuning use: d(gain)/d(physical scales) via ``lqr_gain``, against finite differences."""
    model = quarter_car()
    vehicle = model.default_params()

    def objective(log_scales):
        scales = jnp.exp(log_scales)
        weights = lqr.physical_weights(
            model, vehicle, body_acc=scales[0], susp_travel=scales[1], tire_deflection=scales[2]
        )
        k = lqr.lqr_gain(model, vehicle, *weights)
        return jnp.sum(k * jnp.array([[1e-3, 1e-3, 1e-4, 1e-3]]))

    x0 = jnp.log(jnp.array([1.0, 0.03, 0.006]))
    grad = jax.jit(jax.grad(objective))(x0)
    objective = jax.jit(objective)
    for i in range(3):
        e = jnp.zeros(3).at[i].set(1.0)
        fd = _central_difference(objective, x0, e, 1e-5)
        np.testing.assert_allclose(float(grad[i]), float(fd), rtol=1e-6, atol=1e-10)


def test_second_derivative_is_finite():
    model = quarter_car()
    vehicle = model.default_params()
    q, r, _ = lqr.thesis_weights(model)

    def f(log_r):
        return jnp.sum(lqr.lqr_gain(model, vehicle, q, jnp.exp(log_r) * r) ** 2)

    hess = jax.jit(jax.hessian(f))(jnp.asarray(0.0))
    assert np.isfinite(float(hess))


# --------------------------------------------------------------------------- the presets


def _max_real(model, vehicle, k):
    return float(jnp.max(jnp.real(lqr.closed_loop_eigenvalues(model, vehicle, k))))


@pytest.mark.parametrize("kind", ["thesis", "physical", "random"])
def test_designed_gains_stabilise(design, kind):
    model, vehicle, a, b, _ = design
    weights = _weights(kind, model, vehicle, seed=4)
    k = lqr.lqr_gain(model, vehicle, *weights)
    assert k.shape == (model.n_corners, 4 * model.n_corners)
    assert _max_real(model, vehicle, k) < 0.0
    # Same gain as scipy's design.
    q, r, n = (None if w is None else np.asarray(w) for w in weights)
    x = scipy.linalg.solve_continuous_are(a, b, q, r, s=n)
    k_ref = np.linalg.solve(r, b.T @ x + (0.0 if n is None else n.T))
    assert _rel(k, k_ref) < 1e-9


def test_thesis_weights_are_nearly_passive(design):
    """Q = 2 I, R = I in SI units: gains below 1e-2 and passive eigenvalues within 1e-4."""
    model, vehicle, a, _, _ = design
    k = lqr.lqr_gain(model, vehicle, *lqr.thesis_weights(model))
    assert float(jnp.abs(k).max()) < 1e-2
    passive_eig = np.sort_complex(np.linalg.eigvals(a))
    closed = np.sort_complex(np.asarray(lqr.closed_loop_eigenvalues(model, vehicle, k)))
    assert np.abs(closed - passive_eig).max() < 1e-4


@pytest.mark.parametrize("convention", ["thesis", "spec"])
def test_thesis_printed_gain_stabilises_and_is_nearly_passive(convention):
    model = front_axle()
    vehicle = model.default_params()
    k = lqr.thesis_printed_gain(convention=convention)
    assert k.shape == (2, 8)
    assert _max_real(model, vehicle, k) < 0.0
    a, _, _ = model.linearise(vehicle)
    passive_eig = np.sort_complex(np.linalg.eigvals(np.asarray(a)))
    closed = np.sort_complex(np.asarray(lqr.closed_loop_eigenvalues(model, vehicle, k)))
    assert np.abs(closed - passive_eig).max() < 1e-3


def test_thesis_printed_gain_sign_conversion():
    """Thesis convention: u_thesis = −K x, a downward force, so u = +K x here (SPEC §2)."""
    row = np.asarray(lqr.THESIS_PRINTED_GAIN_ROW)
    rng = np.random.default_rng(5)
    x = rng.normal(size=8)
    observation = {key: jnp.asarray([x[j], x[4 + j]]) for j, key in enumerate(lqr.LQR_STATE_KEYS)}
    controller = lqr.state_feedback()
    for convention, expected in (("thesis", row @ x), ("spec", -(row @ x))):
        params = lqr.LQRParams(lqr.thesis_printed_gain(convention=convention))
        u, _ = controller.apply(params, observation, controller.init(params))
        np.testing.assert_allclose(np.asarray(u), [expected, expected], rtol=1e-12)
    u_thesis = -controller.apply(lqr.LQRParams(lqr.thesis_printed_gain()), observation, ())[0]
    np.testing.assert_allclose(np.asarray(u_thesis), -(row @ x) * np.ones(2), rtol=1e-12)
    with pytest.raises(ValueError):
        lqr.thesis_printed_gain(convention="up")


def test_state_order_is_thesis_order():
    observation = {
        "susp_deflection": jnp.array([1.0, 5.0]),
        "body_velocity": jnp.array([2.0, 6.0]),
        "tire_deflection": jnp.array([3.0, 7.0]),
        "wheel_velocity": jnp.array([4.0, 8.0]),
        "susp_velocity": jnp.array([-1.0, -1.0]),
    }
    np.testing.assert_array_equal(np.asarray(lqr.lqr_state(observation)), np.arange(1.0, 9.0))
    gain = jnp.zeros((2, 8)).at[1, 6].set(2.0)
    u, state = lqr.state_feedback().apply(lqr.LQRParams(gain), observation, ())
    np.testing.assert_array_equal(np.asarray(u), [0.0, -14.0])
    assert state == ()


def _h2(a, b, e, k, n_corners):
    """Stationary RMS under unit white road velocity: body acc, travel, tire deflection."""
    a_cl = a - b @ k
    cov = scipy.linalg.solve_continuous_lyapunov(a_cl, -e @ e.T)
    rows = [4 * i + 1 for i in range(n_corners)]
    c_acc = a[rows] - b[rows] @ k
    acc = np.sqrt(np.diag(c_acc @ cov @ c_acc.T))
    travel = np.sqrt(np.diag(cov)[0::4])
    tire = np.sqrt(np.diag(cov)[2::4])
    return acc.mean(), travel.mean(), tire.mean()


def test_physical_weights_improve_ride_at_comparable_travel(design):
    model, vehicle, a, b, e = design
    weights = lqr.physical_weights(model, vehicle)
    nx, nu = 4 * model.n_corners, model.n_corners
    assert weights.Q.shape == (nx, nx) and weights.R.shape == (nu, nu)
    assert weights.N.shape == (nx, nu)
    # [[Q, N], [Nᵀ, R]] is a Gram matrix plus a force weight: positive semidefinite.
    full = np.block([[weights.Q, weights.N], [weights.N.T, weights.R]])
    assert np.linalg.eigvalsh(full).min() > -1e-9 * np.abs(full).max()
    k = np.asarray(lqr.lqr_gain(model, vehicle, *weights))
    acc0, travel0, tire0 = _h2(a, b, e, np.zeros_like(k), model.n_corners)
    acc, travel, tire = _h2(a, b, e, k, model.n_corners)
    assert acc < 0.85 * acc0
    assert travel < 1.02 * travel0
    assert tire < 1.25 * tire0


def test_physical_weights_options(design):
    model, vehicle, _, _, _ = design
    nc = model.n_corners
    per_corner = lqr.physical_weights(model, vehicle, susp_travel=jnp.full((nc,), 0.03))
    default = lqr.physical_weights(model, vehicle)
    np.testing.assert_allclose(np.asarray(per_corner.Q), np.asarray(default.Q))
    # Scaling every scale by the same factor scales the cost: same gain.
    scaled = lqr.physical_weights(
        model, vehicle, body_acc=3.0, susp_travel=0.09, tire_deflection=0.018, force=3000.0
    )
    k0 = lqr.lqr_gain(model, vehicle, *default)
    assert _rel(lqr.lqr_gain(model, vehicle, *scaled), np.asarray(k0)) < 1e-9
    no_acc = lqr.physical_weights(model, vehicle, body_acc=None)
    assert no_acc.N is None
    assert _max_real(model, vehicle, lqr.lqr_gain(model, vehicle, *no_acc)) < 0.0
    with pytest.raises(ValueError):
        lqr.physical_weights(model, vehicle, body_acc=None, force=None)
    with pytest.raises(ValueError):
        lqr.physical_weights(model, vehicle, susp_travel=jnp.ones((nc + 1,)))


# --------------------------------------------------------------------------- closed loop


def _ramp_road(n_corners, dtype=jnp.float64):
    """A 5 cm raised-cosine ramp from t = 0.1 s to 0.2 s, every dt/2."""
    t = jnp.arange(2 * N_STEPS + 1, dtype=dtype) * (DT / 2)
    s = jnp.clip((t - 0.1) / 0.1, 0.0, 1.0)
    height = STEP_HEIGHT * 0.5 * (1.0 - jnp.cos(jnp.pi * s))
    return jnp.broadcast_to(height[:, None], (t.shape[0], n_corners))


@pytest.fixture(scope="module")
def closed_loop_runs():
    """Every preset (plus passive) on both models, jitted once per controller."""
    runs = {}
    sim = jax.jit(simulate, static_argnames=("model", "controller", "dt"))
    for model_name, make in MODELS.items():
        model = make()
        vehicle = model.default_params()
        road = _ramp_road(model.n_corners)
        gains = {
            "thesis": lqr.lqr_gain(model, vehicle, *lqr.thesis_weights(model)),
            "physical": lqr.lqr_gain(model, vehicle, *lqr.physical_weights(model, vehicle)),
        }
        if model.n_corners == 2:
            gains["printed"] = lqr.thesis_printed_gain()
        runs[model_name, "passive"] = sim(
            model=model,
            vehicle=vehicle,
            controller=passive(),
            controller_params=(),
            road=road,
            dt=DT,
        )
        for name, gain in gains.items():
            runs[model_name, name] = sim(
                model=model,
                vehicle=vehicle,
                controller=lqr.state_feedback(),
                controller_params=lqr.LQRParams(gain),
                road=road,
                dt=DT,
            )
    return runs


def test_closed_loop_finite_and_damped(closed_loop_runs):
    for key, result in closed_loop_runs.items():
        assert not bool(result.diverged), key
        for name, signal in result.outputs.items():
            assert bool(jnp.all(jnp.isfinite(signal))), (key, name)
        velocity = jnp.abs(result.outputs["body_velocity"])
        # The step's transient decays: the last 0.2 s is well below the peak.
        assert float(velocity[-200:].max()) < 0.5 * float(velocity.max()), key


def test_physical_lqr_damps_the_step_better_than_passive(closed_loop_runs):
    for model_name in MODELS:
        passive_run = closed_loop_runs[model_name, "passive"]
        run = closed_loop_runs[model_name, "physical"]
        z, z0 = run.outputs["body_displacement"], passive_run.outputs["body_displacement"]
        v, v0 = run.outputs["body_velocity"], passive_run.outputs["body_velocity"]
        assert float(z.max()) < 1.15 * STEP_HEIGHT < float(z0.max())
        assert float(jnp.abs(z[-1] - STEP_HEIGHT).max()) < 0.1 * STEP_HEIGHT
        assert float(jnp.abs(v[-200:]).max()) < 0.2 * float(jnp.abs(v0[-200:]).max())
        assert float(jnp.abs(run.outputs["body_acc"]).max()) < float(
            jnp.abs(passive_run.outputs["body_acc"]).max()
        )
        assert float(jnp.abs(run.outputs["force"]).max()) < 2000.0


def test_nearly_passive_presets_track_passive(closed_loop_runs):
    for key in [("quarter_car", "thesis"), ("front_axle", "thesis"), ("front_axle", "printed")]:
        z = closed_loop_runs[key].outputs["body_displacement"]
        z0 = closed_loop_runs[key[0], "passive"].outputs["body_displacement"]
        assert float(jnp.abs(z - z0).max()) < 1e-5, key
        assert float(jnp.abs(closed_loop_runs[key].outputs["force"]).max()) < 0.1, key


def test_float32_closed_loop_and_vmap_over_weights():
    model = quarter_car()
    vehicle = model.default_params()
    q, r, _ = lqr.thesis_weights(model)
    design = jax.jit(jax.vmap(lambda s: lqr.lqr_gain(model, vehicle, q, s * r)))
    gains = design(jnp.array([1.0, 1e-6, 1e-8]))
    for gain in gains:
        assert _max_real(model, vehicle, gain) < 0.0
    road = _ramp_road(1, jnp.float32)
    result = simulate(model, vehicle, lqr.state_feedback(), lqr.LQRParams(gains[-1]), road, DT)
    assert result.outputs["force"].dtype == jnp.float32
    assert not bool(result.diverged)


def test_jit_compiles_once():
    model = front_axle()
    vehicle = model.default_params()

    @jax.jit
    def design_gain(q_scale, r):
        return lqr.lqr_gain(model, vehicle, q_scale * jnp.eye(8), r)

    k1 = design_gain(2.0, jnp.eye(2))
    k2 = design_gain(3.0, 2.0 * jnp.eye(2))
    assert design_gain._cache_size() == 1
    assert bool(jnp.all(jnp.isfinite(k1))) and bool(jnp.all(jnp.isfinite(k2)))
    assert not np.allclose(np.asarray(k1), np.asarray(k2))


def test_eager_designs_compile_once_per_shape():
    """Called eagerly (as ``suspjax.build`` does), a model's linearisation is one program per
    model object, and the designs' array part one per shape, whichever model object and
    whether or not a cross weight is given; a design without one is scipy's."""
    model = front_axle()
    vehicle = model.default_params()
    a1, b1, _ = model.linearise(vehicle)
    a2, _, _ = model.linearise(dataclasses.replace(vehicle, sprung_mass=400.0))
    assert model.linearise._cache_size() == 1
    assert not np.allclose(np.asarray(a1), np.asarray(a2))
    q, r, _ = lqr.thesis_weights(model)
    k_thesis = lqr.lqr_gain(model, vehicle, q, r)
    designs = lqr._gain._cache_size()
    k_physical = lqr.lqr_gain(model, vehicle, *lqr.physical_weights(model, vehicle))
    assert lqr._gain._cache_size() == designs  # with a cross weight: the same program
    sizes = lqr._gain._cache_size(), lqr._physical_weights._cache_size()
    other = front_axle()  # a new model object with the same shapes: no new design program
    k_other = lqr.lqr_gain(other, vehicle, *lqr.physical_weights(other, vehicle))
    assert (lqr._gain._cache_size(), lqr._physical_weights._cache_size()) == sizes
    assert other.linearise._cache_size() == 1
    np.testing.assert_array_equal(np.asarray(k_other), np.asarray(k_physical))
    a, b = np.asarray(a1, np.float64), np.asarray(b1, np.float64)
    x = scipy.linalg.solve_continuous_are(a, b, np.asarray(q, np.float64), np.eye(2))
    assert _rel(k_thesis, b.T @ x) < 1e-4  # float32
    assert not np.allclose(np.asarray(k_thesis), np.asarray(k_physical))
    for bad in ((jnp.eye(7), r, None, "Q"), (q, r, jnp.zeros((8, 3)), "N")):
        with pytest.raises(ValueError, match=f"{bad[3]} must have shape"):
            lqr.lqr_gain(model, vehicle, *bad[:3])
