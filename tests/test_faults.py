"""Fault wrappers (suspjax.controllers.faults, thesis §6.4–6.5)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from suspjax.controllers.faults import dead_corner, single_controller
from suspjax.controllers.fuzzy import fuzzy_controller, thesis_params
from suspjax.controllers.fuzzy_pd import FuzzyPDParams, fuzzy_pd
from suspjax.controllers.passive import passive
from suspjax.controllers.skyhook import SkyhookParams, skyhook
from suspjax.models import front_axle
from suspjax.rollout import simulate

DT = 1e-3
H = 0.05
T_STEP = 0.1

OBS = {
    "susp_deflection": jnp.array([0.03, -0.02]),
    "susp_velocity": jnp.array([0.4, 0.1]),
    "body_displacement": jnp.array([0.01, 0.02]),
    "body_velocity": jnp.array([0.2, -0.3]),
    "body_acc": jnp.array([1.0, -2.0]),
    "wheel_velocity": jnp.array([-0.2, -0.4]),
    "tire_deflection": jnp.array([-0.01, 0.005]),
    "roll": jnp.array([0.001, 0.001]),
    "roll_rate": jnp.array([0.01, 0.01]),
}


@pytest.mark.parametrize("corner", [0, 1])
def test_dead_corner_force_is_exactly_zero(corner):
    ctrl = fuzzy_controller()
    p = thesis_params()
    full, _ = ctrl.apply(p, OBS, ())
    dead, state = dead_corner(ctrl, corner).apply(p, OBS, dead_corner(ctrl, corner).init(p))
    assert state == ()
    assert float(dead[corner]) == 0.0
    other = 1 - corner
    assert float(dead[other]) == float(full[other]) != 0.0
    # Gradients pass through the live corner only.
    g = jax.jit(jax.grad(lambda q: dead_corner(ctrl, corner).apply(q, OBS, ())[0][corner]))(p)
    assert all(float(jnp.max(jnp.abs(leaf))) == 0.0 for leaf in jax.tree.leaves(g))


@pytest.mark.parametrize("source", [0, 1])
def test_single_controller_drives_every_corner_from_one_wheel(source):
    ctrl = fuzzy_controller()
    p = thesis_params()
    force, _ = single_controller(ctrl, source).apply(p, OBS, ())
    obs_one = {k: v[source : source + 1] for k, v in OBS.items()}
    expected, _ = ctrl.apply(p, obs_one, ())
    assert float(force[0]) == float(force[1])
    np.testing.assert_allclose(force, [expected[0], expected[0]], rtol=1e-12)
    # Only the source corner's observation matters.
    other = 1 - source
    perturbed = {k: v.at[other].add(0.7) for k, v in OBS.items()}
    np.testing.assert_array_equal(single_controller(ctrl, source).apply(p, perturbed, ())[0], force)


def test_single_controller_with_per_corner_params_and_state():
    """Per-corner params use the source corner's; a stateful controller keeps its state."""
    params = SkyhookParams(sky_damping=jnp.array([1000.0, 3000.0]))
    force, _ = single_controller(skyhook(), 1).apply(params, OBS, ())
    np.testing.assert_allclose(force, [-3000.0 * -0.3, -3000.0 * -0.3])
    ctrl = single_controller(fuzzy_pd(n_corners=2), 0)
    p = FuzzyPDParams()
    state = ctrl.init(p)
    f0, state = ctrl.apply(p, OBS, state)
    f1, state = ctrl.apply(p, OBS, state)
    assert f0.shape == f1.shape == (2,)
    assert float(f0[0]) == float(f0[1]) and float(f1[0]) == float(f1[1])
    assert bool(state[1])


def test_bad_corner_index():
    with pytest.raises(ValueError, match="corner"):
        dead_corner(passive(), 2).apply((), OBS, ())
    with pytest.raises(ValueError, match="source_corner"):
        single_controller(passive(), -1).apply((), OBS, ())


def _step_road(duration=3.0):
    n = int(round(duration / DT))
    t = np.arange(2 * n + 1) * DT / 2
    r = H * 0.5 * (1.0 - np.cos(np.pi * np.clip((t - T_STEP) / 0.05, 0.0, 1.0)))
    return jnp.asarray(np.stack([r, r], axis=1))


@pytest.fixture(scope="module")
def axle_runs():
    model = front_axle()
    vehicle = model.default_params()
    road = _step_road()
    p = thesis_params()

    def run(controller, params):
        return jax.jit(lambda q: simulate(model, vehicle, controller, q, road, DT))(params)

    return {
        "passive": run(passive(), ()),
        "dead_left": run(dead_corner(fuzzy_controller(), 0), p),
        "single_left": run(single_controller(fuzzy_controller(), 0), p),
    }


def _settle_time(result):
    zs = np.asarray(result.outputs["body_displacement"])
    outside = np.nonzero(np.any(np.abs(zs - H) > 0.02 * H, axis=1))[0]
    t = np.asarray(result.time)
    return t[outside[-1] + 1] - T_STEP if outside[-1] + 1 < t.size else np.inf


def test_dead_controller_on_one_side_is_stable_and_settles(axle_runs):
    """Left FLC dead, right alive, step on both wheels: stable, settles (≈ 2.6 s, passive
    ≈ 2.7 s; overshoot ≈ 48 % vs 59 %), and rolls (≈ 1e-2 rad) since one side is stiffer."""
    res = axle_runs["dead_left"]
    assert not bool(res.diverged)
    force = np.asarray(res.outputs["force"])
    np.testing.assert_array_equal(force[:, 0], 0.0)
    assert np.abs(force[:, 1]).max() > 1000.0
    assert _settle_time(res) < 2.9
    zs = np.asarray(res.outputs["body_displacement"])
    zs_p = np.asarray(axle_runs["passive"].outputs["body_displacement"])
    assert zs.max() < zs_p.max()
    np.testing.assert_allclose(zs[-1], [H, H], atol=0.02 * H)
    assert float(jnp.max(jnp.abs(res.outputs["roll"]))) < 0.05


def test_single_controller_on_the_axle(axle_runs):
    res = axle_runs["single_left"]
    assert not bool(res.diverged)
    force = np.asarray(res.outputs["force"])
    np.testing.assert_array_equal(force[:, 0], force[:, 1])
    assert _settle_time(res) < _settle_time(axle_runs["passive"])
