"""The Gaussian zero-order Sugeno controller (suspjax.controllers.fuzzy, SPEC §5.2).

Cross-checked against simpful (an independent library), to 1e-9 relative in float64.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from suspjax.controllers.fuzzy import (
    TABLE_5_1,
    FuzzyParams,
    firing_strengths,
    fuzzy_controller,
    fuzzy_inference,
    linguistic_labels,
    local_stiffness_damping,
    params_from_levels,
    thesis_params,
)
from suspjax.controllers.passive import passive
from suspjax.models import front_axle
from suspjax.rollout import simulate

simpful = pytest.importorskip("simpful")

RTOL = 1e-9  # relative agreement with simpful in float64
LABELS = ("NL", "NS", "Z", "PS", "PL")
LEVEL = dict(zip(LABELS, (-150.0, -75.0, 0.0, 75.0, 150.0), strict=True))


# ----------------------------------------------------------------------------- presets


def test_thesis_preset_sets_and_gain():
    p = thesis_params()
    np.testing.assert_allclose(p.centres[0], [-2.5, -1.25, 0.0, 1.25, 2.5])
    np.testing.assert_allclose(p.centres[1], [-5.0, -2.5, 0.0, 2.5, 5.0])
    for w in p.widths:
        np.testing.assert_allclose(w, np.ones(5))
    assert float(p.output_gain) == 100.0
    np.testing.assert_allclose(p.input_scaling, [1.0, 1.0])
    assert p.rule_outputs.shape == (5, 5)
    assert linguistic_labels(5) == LABELS


@pytest.mark.parametrize(
    ("vel", "defl", "label"),
    [
        ("NL", "NL", "NL"),
        ("NL", "PS", "NS"),
        ("NL", "PL", "PL"),  # the entry that breaks antisymmetry, as printed
        ("NS", "Z", "NS"),
        ("NS", "PL", "PS"),
        ("Z", "NS", "NS"),
        ("Z", "Z", "Z"),
        ("Z", "PL", "PL"),
        ("PS", "NL", "NS"),
        ("PS", "NS", "Z"),
        ("PL", "NL", "Z"),
        ("PL", "NS", "PS"),
    ],
)
def test_table_5_1_entries(vel, defl, label):
    """rule_outputs is indexed [deflection, velocity] (the input order); Table 5.1 prints
    rows = velocity, columns = deflection."""
    p = thesis_params()
    assert float(p.rule_outputs[LABELS.index(defl), LABELS.index(vel)]) == LEVEL[label]


def test_whole_table_and_antisymmetric_variant():
    printed = np.array([[LEVEL[v] for v in row] for row in TABLE_5_1])  # [vel, defl]
    p = thesis_params()
    np.testing.assert_array_equal(np.asarray(p.rule_outputs), printed.T)
    anti = np.asarray(thesis_params("thesis_antisymmetric").rule_outputs)
    assert anti[4, 0] == 0.0  # defl PL, vel NL = Z
    np.testing.assert_array_equal(anti, -anti[::-1, ::-1])
    # The printed table differs from the antisymmetric one at that single entry.
    diff = np.argwhere(np.asarray(p.rule_outputs) != anti)
    np.testing.assert_array_equal(diff, [[4, 0]])
    with pytest.raises(ValueError, match="variant"):
        thesis_params("nope")


def test_antisymmetric_variant_is_odd():
    p = thesis_params("thesis_antisymmetric")
    x = jnp.asarray(np.random.default_rng(3).uniform(-6, 6, size=(50, 2)))
    np.testing.assert_allclose(fuzzy_inference(p, -x), -fuzzy_inference(p, x), atol=1e-12)
    assert abs(float(fuzzy_inference(p, jnp.zeros((2,))))) < 1e-12


def test_params_from_levels_rebuilds_the_preset():
    table = np.asarray(TABLE_5_1, dtype=object).T
    p = params_from_levels(
        [(-2.5, 2.5), (-5.0, 5.0)],
        table,
        output_universe=(-150, 150),
        widths=1.0,
        output_gain=100.0,
    )
    ref = thesis_params()
    for a, b in zip(jax.tree.leaves(p), jax.tree.leaves(ref), strict=True):
        np.testing.assert_allclose(a, b)


def test_params_from_levels_indices_and_default_widths():
    p = params_from_levels(
        [(-1.0, 1.0), (0.0, 4.0)], [[0, 1], [1, 2], [2, 2]], output_levels=[-1.0, 0.0, 2.0]
    )
    np.testing.assert_allclose(p.centres[0], [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(p.centres[1], [0.0, 4.0])
    # Neighbouring sets cross at mu = 0.5.
    for c, w in zip(p.centres, p.widths, strict=True):
        mid = 0.5 * (c[0] + c[1])
        np.testing.assert_allclose(np.exp(-((mid - c[0]) ** 2) / (2 * w[0] ** 2)), 0.5)
    np.testing.assert_allclose(p.rule_outputs, [[-1.0, 0.0], [0.0, 2.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match="rule indices"):
        params_from_levels([(-1.0, 1.0)], [0, 3], output_levels=[0.0, 1.0])
    with pytest.raises(ValueError, match="labels"):
        params_from_levels([(-1.0, 1.0)], ["NL", "XX"], output_levels=[0.0, 1.0, 2.0, 3.0, 4.0])


def test_linguistic_labels():
    assert linguistic_labels(1) == ("Z",)
    assert linguistic_labels(3) == ("N", "Z", "P")
    assert linguistic_labels(4) == ("NL", "NS", "PS", "PL")
    assert linguistic_labels(7) == ("NL", "NM", "NS", "Z", "PS", "PM", "PL")
    for n in range(1, 15):
        labels = linguistic_labels(n)
        assert len(labels) == n == len(set(labels))


# ------------------------------------------------------------------- simpful cross-checks


def _simpful_system(params: FuzzyParams):
    """simpful model with the same Gaussian sets and the full grid of singleton rules."""
    fs = simpful.FuzzySystem(operators=["AND_PRODUCT"], show_banner=False, verbose=False)
    n_sets = params.n_sets
    for i, (c, w) in enumerate(zip(params.centres, params.widths, strict=True)):
        sets = [
            simpful.GaussianFuzzySet(float(c[j]), float(w[j]), term=f"x{i}s{j}")
            for j in range(n_sets[i])
        ]
        fs.add_linguistic_variable(f"x{i}", simpful.LinguisticVariable(sets))
    rules = []
    for idx in np.ndindex(*n_sets):
        name = "o" + "_".join(map(str, idx))
        fs.set_crisp_output_value(name, float(params.rule_outputs[idx]))
        ante = " AND ".join(f"(x{i} IS x{i}s{j})" for i, j in enumerate(idx))
        rules.append(f"IF {ante} THEN (y IS {name})")
    fs.add_rules(rules, verbose=False)
    return fs


def _simpful_eval(params, fs, raw, saturate):
    out = []
    for x in np.asarray(raw):
        for i in range(params.n_inputs):
            xi = float(x[i]) * float(params.input_scaling[i])
            if saturate:
                c = np.asarray(params.centres[i])
                xi = float(np.clip(xi, c.min(), c.max()))
            fs.set_variable(f"x{i}", xi, verbose=False)
        out.append(fs.Sugeno_inference(["y"], verbose=False)["y"])
    return np.asarray(out)


def _random_params(rng, n_sets, scale=2.0):
    centres = tuple(jnp.asarray(np.sort(rng.uniform(-scale, scale, n))) for n in n_sets)
    widths = tuple(jnp.asarray(rng.uniform(0.3, 1.5, n)) for n in n_sets)
    return FuzzyParams(
        centres=centres,
        widths=widths,
        rule_outputs=jnp.asarray(rng.uniform(-100, 100, n_sets)),
        output_gain=jnp.asarray(3.0),
        input_scaling=jnp.asarray(rng.uniform(0.5, 2.0, len(n_sets))),
    )


def _assert_close(got, want, scale):
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * scale)


@pytest.mark.parametrize("saturate", [True, False])
def test_thesis_preset_matches_simpful(saturate):
    p = thesis_params()
    rng = np.random.default_rng(0)
    inside = rng.uniform([-2.5, -5.0], [2.5, 5.0], size=(60, 2))
    outside = rng.uniform([-4.5, -8.0], [4.5, 8.0], size=(60, 2))  # ~half outside
    x = np.concatenate([inside, outside])
    want = _simpful_eval(p, _simpful_system(p), x, saturate)
    got = np.asarray(fuzzy_inference(p, jnp.asarray(x), saturate_inputs=saturate))
    _assert_close(got, want, 150.0)


@pytest.mark.parametrize("n_sets", [(4,), (3, 5), (2, 3, 4)])
@pytest.mark.parametrize("saturate", [True, False])
def test_random_systems_match_simpful(n_sets, saturate):
    rng = np.random.default_rng(sum(n_sets) + 10 * saturate)
    p = _random_params(rng, n_sets)
    x = rng.uniform(-2.5, 2.5, size=(40, len(n_sets)))
    want = _simpful_eval(p, _simpful_system(p), x, saturate)
    got = np.asarray(fuzzy_inference(p, jnp.asarray(x), saturate_inputs=saturate))
    _assert_close(got, want, 100.0)


def test_saturation_holds_the_outermost_centre():
    p = thesis_params()
    far = jnp.array([[7.0, -30.0], [-3.0, 12.0]])
    edge = jnp.array([[2.5, -5.0], [-2.5, 5.0]])
    np.testing.assert_array_equal(fuzzy_inference(p, far), fuzzy_inference(p, edge))
    raw = fuzzy_inference(p, far, saturate_inputs=False)
    assert not np.allclose(raw, fuzzy_inference(p, edge))
    # Far away, the nearest sets win: the corner rules' singletons (defl PL, vel NL = PL).
    huge = jnp.array([[1e30, -1e30], [-1e30, 1e30], [1e30, 1e30]])
    np.testing.assert_allclose(fuzzy_inference(p, huge, saturate_inputs=False), [150, 0, 150])


def test_firing_strengths_normalised_and_batched():
    p = thesis_params()
    x = jnp.asarray(np.random.default_rng(1).normal(size=(3, 4, 2)))
    w = firing_strengths(p, x)
    assert w.shape == (3, 4, 5, 5)
    np.testing.assert_allclose(jnp.sum(w, axis=(-2, -1)), np.ones((3, 4)), rtol=1e-14)
    assert fuzzy_inference(p, x).shape == (3, 4)
    with pytest.raises(ValueError, match="shape"):
        fuzzy_inference(p, jnp.zeros((4, 3)))


# --------------------------------------------------------------------- numerical safety


def _extreme(dtype):
    fi = np.finfo(dtype)
    sub = float(fi.smallest_subnormal)
    return np.asarray([1e30, -1e30, 0.0, sub, -sub, fi.max, -fi.max, 2.5, -5.0], dtype=dtype)


def _finite_tree(tree):
    return all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree.leaves(tree))


@functools.cache
def _value_and_grads(saturate):
    def total(params, inputs):
        y = fuzzy_inference(params, inputs, saturate_inputs=saturate)
        return jnp.sum(y), y

    grad = jax.grad(total, argnums=(0, 1), has_aux=True)

    def both(params, inputs):
        grads, y = grad(params, inputs)
        return y, grads

    return jax.jit(both)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("saturate", [True, False])
@pytest.mark.parametrize("width", [1.0, 1e-6, 1e-30, 1e-300, 0.0, 1e30])
def test_finite_outputs_and_gradients_for_extreme_inputs(dtype, saturate, width):
    p = thesis_params(dtype=dtype)
    p = dataclasses.replace(p, widths=tuple(jnp.full_like(w, width) for w in p.widths))
    values = _extreme(dtype)
    x = jnp.asarray(np.stack(np.meshgrid(values, values), axis=-1).reshape(-1, 2))
    y, (g_params, g_inputs) = _value_and_grads(saturate)(p, x)
    assert y.dtype == dtype
    assert bool(jnp.all(jnp.isfinite(y)))
    assert bool(jnp.all(jnp.abs(y) <= 150.0 * (1 + 1e-6)))
    assert _finite_tree(g_params)
    assert _finite_tree(g_inputs)


def test_all_memberships_underflow_is_not_nan():
    """Between two sets of tiny width every membership underflows to 0 in direct
    arithmetic (0/0); the log-space softmax gives the nearer set."""
    p = dataclasses.replace(thesis_params(), widths=(jnp.full((5,), 1e-3), jnp.full((5,), 1e-3)))
    x = jnp.array([0.5, 0.0])  # defl between Z (0) and PS (1.25), nearer Z
    direct = np.exp(-((0.5 - np.asarray(p.centres[0])) ** 2) / (2 * 1e-6))
    assert np.all(direct == 0.0)
    np.testing.assert_allclose(fuzzy_inference(p, x), 0.0, atol=1e-12)
    np.testing.assert_allclose(fuzzy_inference(p, jnp.array([0.7, 0.0])), 75.0)


# ---------------------------------------------------------------------------- gradients


def _fd_check(fun, theta, eps_rel=1e-6, rtol=1e-6, atol=1e-8):
    grad = np.asarray(jax.grad(fun)(theta))
    fd = np.zeros_like(grad)
    for i in range(theta.shape[0]):
        h = eps_rel * max(1.0, abs(float(theta[i])))
        e = jnp.zeros_like(theta).at[i].set(h)
        fd[i] = (float(fun(theta + e)) - float(fun(theta - e))) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=rtol, atol=atol)


@pytest.mark.parametrize("saturate", [True, False])
def test_gradients_wrt_every_parameter_match_finite_differences(saturate):
    """Gradient of the controller force (−G·y) w.r.t. centres, widths, rule outputs, gain
    and input scaling, at inputs inside and outside the universes."""
    rng = np.random.default_rng(7)
    p = thesis_params()
    p = dataclasses.replace(
        p,
        widths=tuple(w * jnp.asarray(rng.uniform(0.8, 1.2, 5)) for w in p.widths),
        input_scaling=jnp.array([1.3, 0.7]),
    )
    x = jnp.asarray(rng.uniform([-3.0, -7.0], [3.0, 7.0], size=(12, 2)))
    flat, unravel = ravel_pytree(p)
    controller = fuzzy_controller(saturate_inputs=saturate)

    @jax.jit
    def fun(theta):
        obs = {"susp_deflection": x[:, 0], "susp_velocity": x[:, 1]}
        force, _ = controller.apply(unravel(theta), obs, ())
        return jnp.sum(force * jnp.linspace(0.5, 1.5, 12))

    assert flat.shape == (10 + 10 + 25 + 1 + 2,)
    _fd_check(fun, flat)


# ---------------------------------------------------------------------------- controller


def test_controller_sign_and_gain():
    p = thesis_params()
    obs = {"susp_deflection": jnp.array([0.02, -0.01]), "susp_velocity": jnp.array([0.3, 0.1])}
    y = fuzzy_inference(p, jnp.stack([obs["susp_deflection"], obs["susp_velocity"]], -1))
    u_thesis, state = fuzzy_controller().apply(p, obs, fuzzy_controller().init(p))
    u_spec, _ = fuzzy_controller(sign="spec").apply(p, obs, ())
    assert state == ()
    np.testing.assert_allclose(u_thesis, -100.0 * y)
    np.testing.assert_allclose(u_spec, 100.0 * y)
    # Thesis convention: extending (positive deflection and velocity) gives a force that
    # pulls the body down, i.e. u < 0 here.
    assert float(u_thesis[0]) < 0.0


def test_local_stiffness_and_damping_of_the_preset():
    """SPEC §5.2: the preset adds about 5.9 kN/m and 1.5 kN·s/m near zero."""
    p = thesis_params()
    k, c = local_stiffness_damping(p)
    np.testing.assert_allclose(float(k), 5896.1, rtol=1e-4)
    np.testing.assert_allclose(float(c), 1481.8, rtol=1e-4)
    # Central finite difference of the controller force at zero.
    ctrl = fuzzy_controller()
    h = 1e-6
    defl = jnp.array([h, -h, 0.0, 0.0])
    vel = jnp.array([0.0, 0.0, h, -h])
    u = np.asarray(jax.jit(ctrl.apply)(p, {"susp_deflection": defl, "susp_velocity": vel}, ())[0])
    np.testing.assert_allclose(-(u[0] - u[1]) / (2 * h), float(k), rtol=1e-6)
    np.testing.assert_allclose(-(u[2] - u[3]) / (2 * h), float(c), rtol=1e-6)
    k2, c2 = local_stiffness_damping(p, sign="spec")
    np.testing.assert_allclose([k2, c2], [-k, -c])


def test_controller_input_validation():
    with pytest.raises(ValueError, match="allowed") as info:
        fuzzy_controller(("susp_deflection", "body_speed"))
    assert "body_velocity" in str(info.value)
    with pytest.raises(ValueError, match="sign"):
        fuzzy_controller(sign="up")
    obs = {"body_velocity": jnp.zeros((2,))}
    with pytest.raises(ValueError, match="inputs"):
        fuzzy_controller(("body_velocity",)).apply(thesis_params(), obs, ())


def test_one_input_controller_on_body_velocity():
    """Any observation can feed the controller; a 1-input skyhook-like table."""
    p = params_from_levels(
        [(-1.0, 1.0)], ["NL", "NS", "Z", "PS", "PL"], output_universe=(-1000.0, 1000.0), widths=0.3
    )
    ctrl = fuzzy_controller(("body_velocity",), sign="spec")
    obs = {"body_velocity": jnp.array([0.2, -0.2])}
    u, _ = ctrl.apply(dataclasses.replace(p, rule_outputs=-p.rule_outputs), obs, ())
    assert float(u[0]) < 0.0 < float(u[1])
    np.testing.assert_allclose(u[0], -u[1])


# --------------------------------------------------------------------------- closed loop

DT = 1e-3


def _smooth_step(height, t_start, rise, duration, n_corners=2):
    """Raised-cosine step on every wheel, sampled every dt/2: shape (2 n + 1, n_corners)."""
    n = int(round(duration / DT))
    t = np.arange(2 * n + 1) * DT / 2
    ramp = np.clip((t - t_start) / rise, 0.0, 1.0)
    r = height * 0.5 * (1.0 - np.cos(np.pi * ramp))
    return jnp.asarray(np.repeat(r[:, None], n_corners, axis=1))


H = 0.05
T_STEP = 0.1


@pytest.fixture(scope="module")
def axle():
    model = front_axle()
    road = _smooth_step(H, T_STEP, 0.05, 2.5)
    sims = {}

    def run(name, controller, params, vehicle=None):
        if name not in sims:
            sims[name] = jax.jit(lambda p, v, r: simulate(model, v, controller, p, r, DT))
        return sims[name](params, vehicle or model.default_params(), road)

    return model, run


def _step_metrics(result):
    zs = np.asarray(result.outputs["body_displacement"])
    t = np.asarray(result.time)
    outside = np.nonzero(np.any(np.abs(zs - H) > 0.02 * H, axis=1))[0]
    settle = t[outside[-1] + 1] - T_STEP if outside[-1] + 1 < t.size else np.inf
    return {"overshoot": (zs.max() - H) / H, "settle": settle, "final": zs[-1]}


def test_thesis_flc_damps_the_step(axle):
    """The FLC (a spring-damper of about +5.9 kN/m, +1.5 kN·s/m near zero) cuts the body
    overshoot (passive ≈ 59 %, FLC ≈ 41 %) and the 2 % settling time (passive ≈ 2.6 s,
    FLC ≈ 1.1 s), at the price of a larger peak body acceleration (≈ 14 vs 8 m/s²)."""
    _, run = axle
    res_p = run("passive", passive(), ())
    res_f = run("flc", fuzzy_controller(), thesis_params())
    assert not bool(res_p.diverged) and not bool(res_f.diverged)
    assert all(bool(jnp.all(jnp.isfinite(v))) for v in jax.tree.leaves(res_f.outputs))
    m_p, m_f = _step_metrics(res_p), _step_metrics(res_f)
    assert m_f["overshoot"] < 0.8 * m_p["overshoot"]
    assert m_f["settle"] < 1.5 < m_p["settle"]
    np.testing.assert_allclose(m_f["final"], [H, H], atol=0.02 * H)
    force = np.asarray(res_f.outputs["force"])
    assert np.abs(force).max() > 1000.0  # the actuator works
    np.testing.assert_allclose(force[-1], 0.0, atol=5.0)  # and rests when settled


def test_wrong_sign_does_not_settle(axle):
    """A sign error (spec instead of thesis) gives negative added damping, larger than the
    passive damper: the body does not settle — the sign is really tested by the step."""
    _, run = axle
    res = run("flc_spec", fuzzy_controller(sign="spec"), thesis_params())
    m_bad, m_p = _step_metrics(res), _step_metrics(run("passive", passive(), ()))
    assert m_bad["overshoot"] > m_p["overshoot"]
    assert m_bad["settle"] == np.inf


def test_symmetric_step_gives_no_roll(axle):
    """With the CG centred (a = b) a step on both wheels gives no roll. (With the thesis's
    a = 0.765, b = 0.77 it rolls slightly, ≈ 1e-4 rad, even when passive.)"""
    model, run = axle
    centred = dataclasses.replace(
        model.default_params(), half_track_left=0.7675, half_track_right=0.7675
    )
    res = run("flc", fuzzy_controller(), thesis_params(), centred)
    assert float(jnp.max(jnp.abs(res.outputs["roll"]))) < 1e-12
    force = np.asarray(res.outputs["force"])
    np.testing.assert_allclose(force[:, 0], force[:, 1], atol=1e-9)


def test_closed_loop_gradient_matches_finite_differences():
    """d/dθ mean(body acceleration²) over a 0.5 s step run, θ = (G, a deflection centre,
    a velocity width, a rule output, the deflection input scaling), float64."""
    model = front_axle()
    vehicle = model.default_params()
    road = _smooth_step(H, 0.05, 0.05, 0.5)
    ctrl = fuzzy_controller()
    base = thesis_params()

    def params_of(theta):
        c_d = base.centres[0].at[3].set(theta[1])
        w_v = base.widths[1].at[2].set(theta[2])
        rules = base.rule_outputs.at[3, 2].set(theta[3])
        scaling = base.input_scaling.at[0].set(theta[4])
        return dataclasses.replace(
            base,
            output_gain=theta[0],
            centres=(c_d, base.centres[1]),
            widths=(base.widths[0], w_v),
            rule_outputs=rules,
            input_scaling=scaling,
        )

    @jax.jit
    def cost(theta):
        res = simulate(model, vehicle, ctrl, params_of(theta), road, DT)
        return jnp.mean(res.outputs["body_acc"] ** 2)

    theta = jnp.array([100.0, 1.25, 1.0, 75.0, 1.0])
    _fd_check(cost, theta, eps_rel=1e-5, rtol=1e-5, atol=1e-10)
    assert float(jnp.linalg.norm(jax.grad(cost)(theta))) > 0.0
