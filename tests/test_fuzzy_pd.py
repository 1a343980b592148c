"""The fuzzy PD controller (suspjax.controllers.fuzzy_pd, SPEC §5.3, paper 001).

Scenario (paper 001): quarter car of Table 1, obstacle h = 0.035 m met at t = 1 s at
72 km/h, here a raised-cosine ramp over 0.5 m (25 ms) ending at t = 1 s, dt = 1e-3.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from suspjax.controllers.fuzzy_pd import (
    FuzzyPDParams,
    fuzzy_pd,
    fuzzy_pd_force,
    fuzzy_pd_gains,
    mamdani_gain,
    tracking_error,
)
from suspjax.controllers.passive import passive
from suspjax.models import quarter_car
from suspjax.rollout import simulate

DT = 1e-3
H = 0.035
T_HIT = 1.0
RAMP = 0.5 / 20.0  # 0.5 m at 20 m/s = 25 ms


def obstacle(duration=3.0):
    """Road of shape (2 n + 1, 1) every dt/2: raised-cosine ramp reaching h at t = 1 s."""
    n = int(round(duration / DT))
    t = np.arange(2 * n + 1) * DT / 2
    ramp = np.clip((t - (T_HIT - RAMP)) / RAMP, 0.0, 1.0)
    return jnp.asarray((H * 0.5 * (1.0 - np.cos(np.pi * ramp)))[:, None])


@pytest.fixture(scope="module")
def runs():
    model = quarter_car()
    vehicle = model.default_params()
    road = obstacle()
    sim_pd = jax.jit(lambda p: simulate(model, vehicle, fuzzy_pd(dt=DT), p, road, DT))
    passive_run = simulate(model, vehicle, passive(), (), road, DT)
    return sim_pd, passive_run, road


_S = np.linspace(0.0, 1.0, 101)
C0 = np.sum(_S * np.maximum(0, 1 - 2 * _S)) / np.sum(np.maximum(0, 1 - 2 * _S))  # 0.1633


def _overshoot(result):
    return (float(jnp.max(result.outputs["body_displacement"])) - H) / H


def test_paper_qualitative_result(runs):
    """Passive overshoots h by ≈ 57 %; the fuzzy PD by < 1 % and settles on h; the force
    saturates at +500 N (on the ramp) and −500 N (just after)."""
    sim_pd, res_p, _ = runs
    res = sim_pd(FuzzyPDParams())
    assert not bool(res.diverged)
    over_p, over_pd = _overshoot(res_p), _overshoot(res)
    assert over_p > 0.5
    assert over_pd < 0.02
    assert over_pd < 0.1 * over_p
    force = np.asarray(res.outputs["force"][:, 0])
    assert np.abs(force).max() <= 500.0 + 1e-9
    np.testing.assert_allclose([force.max(), force.min()], [500.0, -500.0])
    zs = np.asarray(res.outputs["body_displacement"][:, 0])
    t = np.asarray(res.time)
    late = t > T_HIT + 1.0
    np.testing.assert_allclose(zs[late], H, atol=0.02 * H)  # within 2 % one second after
    np.testing.assert_allclose(force[-1], 0.0, atol=1e-3)  # the force vanishes when settled
    np.testing.assert_allclose(zs[-1], H, atol=1e-4)
    # There is no permanent suspension deflection (paper Fig. 6).
    np.testing.assert_allclose(res.outputs["susp_deflection"][-1], 0.0, atol=1e-4)


def test_error_is_road_minus_body(runs):
    sim_pd, _, road = runs
    res = sim_pd(FuzzyPDParams())
    obs = {k: res.outputs[k] for k in ("susp_deflection", "tire_deflection")}
    e = tracking_error(obs)
    np.testing.assert_allclose(e, road[0:-1:2] - res.outputs["body_displacement"], atol=1e-15)


def test_gains_stay_within_their_ranges(runs):
    p = FuzzyPDParams()
    e = jnp.concatenate([jnp.linspace(-1.0, 1.0, 401), jnp.array([1e30, -1e30, 0.0])])
    kp, kd = fuzzy_pd_gains(p, e, 100.0 * e)
    for k, lo, hi in ((kp, p.kp_min, p.kp_max), (kd, p.kd_min, p.kd_max)):
        assert bool(jnp.all(jnp.isfinite(k)))
        # Centroids of the half-triangle edge sets: c0 = 1/6 of the way in (grid: 0.1633).
        assert float(jnp.min(k)) >= lo + C0 * (hi - lo) - 1e-9
        assert float(jnp.max(k)) <= hi - C0 * (hi - lo) + 1e-9
    # Along the closed-loop run, with e and its backward difference from the outputs.
    sim_pd, _, road = runs
    res = sim_pd(p)
    e_run = road[0:-1:2, 0] - res.outputs["body_displacement"][:, 0]
    e_dot = jnp.concatenate([jnp.zeros((1,)), jnp.diff(e_run) / DT])
    kp, kd = fuzzy_pd_gains(p, e_run, e_dot)
    assert p.kp_min <= float(jnp.min(kp)) and float(jnp.max(kp)) <= p.kp_max
    assert p.kd_min <= float(jnp.min(kd)) and float(jnp.max(kd)) <= p.kd_max
    u = fuzzy_pd_force(p, e_run, e_dot)
    np.testing.assert_allclose(u, res.outputs["force"][:, 0], atol=1e-9)


def test_mamdani_unit_shape():
    a = jnp.linspace(0.0, 1.0, 201)
    k = mamdani_gain(a, 0.0, 3.0)
    np.testing.assert_allclose(C0, 0.16333333333333333)
    np.testing.assert_allclose([k[0], k[100], k[-1]], [3 * C0, 1.5, 3 - 3 * C0], atol=1e-12)
    assert bool(jnp.all(jnp.diff(k) >= -1e-12))  # monotone
    np.testing.assert_allclose(mamdani_gain(jnp.array([-3.0, 7.0]), 0.0, 3.0), [k[0], k[-1]])
    # Affine in the range ends.
    np.testing.assert_allclose(mamdani_gain(a, 2.0, 8.0), 2.0 + 2.0 * k, rtol=1e-12)
    with pytest.raises(ValueError, match="implication"):
        mamdani_gain(a, 0.0, 1.0, implication="max")
    assert bool(jnp.all(jnp.isfinite(mamdani_gain(a, 0.0, 1.0, implication="product"))))


def test_mamdani_unit_matches_simpful():
    """simpful's Mamdani (min cut, max aggregation, centroid on linspace(lo, hi, 101))."""
    simpful = pytest.importorskip("simpful")
    lo, hi = 1500.0, 4500.0
    mid = 0.5 * (lo + hi)
    fs = simpful.FuzzySystem(show_banner=False, verbose=False)
    fs.add_linguistic_variable(
        "a",
        simpful.LinguisticVariable(
            [
                simpful.TriangleFuzzySet(0.0, 0.0, 0.5, term="S"),
                simpful.TriangleFuzzySet(0.0, 0.5, 1.0, term="M"),
                simpful.TriangleFuzzySet(0.5, 1.0, 1.0, term="B"),
            ],
            universe_of_discourse=[0.0, 1.0],
        ),
    )
    fs.add_linguistic_variable(
        "k",
        simpful.LinguisticVariable(
            [
                simpful.TriangleFuzzySet(lo, lo, mid, term="SG"),
                simpful.TriangleFuzzySet(lo, mid, hi, term="MG"),
                simpful.TriangleFuzzySet(mid, hi, hi, term="BG"),
            ],
            universe_of_discourse=[lo, hi],
        ),
    )
    fs.add_rules(
        ["IF (a IS S) THEN (k IS SG)", "IF (a IS M) THEN (k IS MG)", "IF (a IS B) THEN (k IS BG)"],
        verbose=False,
    )
    a = np.random.default_rng(0).uniform(0.0, 1.0, 25)
    want = []
    for ai in a:
        fs.set_variable("a", float(ai), verbose=False)
        want.append(fs.Mamdani_inference(["k"], subdivisions=101, verbose=False)["k"])
    got = mamdani_gain(jnp.asarray(a), lo, hi, n_grid=101)
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_first_sample_and_state():
    ctrl = fuzzy_pd(dt=DT, n_corners=2)
    p = FuzzyPDParams()
    state = ctrl.init(p)
    obs = {"susp_deflection": jnp.array([0.01, 0.0]), "tire_deflection": jnp.array([0.0, 0.0])}
    u0, state = ctrl.apply(p, obs, state)
    kp, _ = fuzzy_pd_gains(p, -0.01, 0.0)
    np.testing.assert_allclose(u0, [kp * -0.01, 0.0])  # no derivative kick at start
    obs2 = {"susp_deflection": jnp.array([0.011, 0.0]), "tire_deflection": jnp.array([0.0, 0.0])}
    u1, _ = ctrl.apply(p, obs2, state)
    np.testing.assert_allclose(u1, [-500.0, 0.0])  # e_dot = -1 m/s: saturates
    with pytest.raises(ValueError, match="n_corners"):
        fuzzy_pd(n_corners=1).apply(p, obs, fuzzy_pd(n_corners=1).init(p))


def test_gradients_finite_and_match_finite_differences():
    """Closed-loop gradient (t = 0.8 … 2.0 s, over the obstacle) w.r.t. every param: finite
    and equal to central differences (piecewise smooth: the kinks of min/max/clip are
    crossed on a set of measure zero)."""
    model = quarter_car()
    vehicle = model.default_params()
    n = 1200
    road = obstacle()[2 * 800 : 2 * (800 + n) + 1]  # t in [0.8, 2.0] s
    ctrl = fuzzy_pd(dt=DT)

    @jax.jit
    def cost(p):
        res = simulate(model, vehicle, ctrl, p, road, DT)
        return jnp.mean(res.outputs["body_acc"] ** 2) + 1e-6 * jnp.mean(res.outputs["force"] ** 2)

    p = FuzzyPDParams()
    grads = jax.grad(cost)(p)
    for name, value in dataclasses.asdict(grads).items():
        assert np.isfinite(float(value)), name
    assert float(grads.kd_max) != 0.0 and float(grads.force_limit) != 0.0
    for name, value in dataclasses.asdict(p).items():
        h = 1e-5 * value if value else 0.1
        up = cost(dataclasses.replace(p, **{name: value + h}))
        down = cost(dataclasses.replace(p, **{name: value - h}))
        np.testing.assert_allclose(getattr(grads, name), (up - down) / (2 * h), rtol=1e-5)
