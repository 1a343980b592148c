"""suspjax.tune_setup: the training roads the tuner samples, and which loss it builds.

The fast road generator must give the per-road generator's roads (float64 here), and the
batched core is chosen only where it has twins of the model and controller.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from suspjax import roads
from suspjax.tune_setup import fast_twins, road_sampler

DT = 1e-3


def test_sampler_gives_the_per_road_roads():
    options = dict(road_class="C", speed=20.0, n_wheels=2, tracks="correlated", correlation=0.5)
    options["fade_in"] = 0.1
    key = jax.random.PRNGKey(11)
    got = road_sampler(0.3, DT, 3, options, np.float64)(key)
    want = roads.iso8608_batch(key, roads.time_grid(0.3, DT), 3, **options)
    assert got.shape == want.shape == (3, 601, 2)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_sampler_falls_back_for_four_wheels():
    options = dict(road_class="C", speed=20.0, n_wheels=4, tracks="identical", rear_delay=0.13)
    key = jax.random.PRNGKey(2)
    got = road_sampler(0.2, DT, 2, options, np.float64)(key)
    want = roads.iso8608_batch(key, roads.time_grid(0.2, DT), 2, **options)
    np.testing.assert_array_equal(got, want)


def test_fast_twins_only_where_the_core_has_them():
    model = dict(type="front_axle", linear=False, tire_liftoff=False, force_limit=None)
    model["actuator_lag"] = False
    fuzzy = dict(type="fuzzy", inputs=["susp_deflection", "susp_velocity"])
    fuzzy["saturate_inputs"] = True
    assert fast_twins(model, fuzzy) is not None
    assert fast_twins(model, dict(type="lqr")) is not None
    assert fast_twins(model, dict(fuzzy, fault="dead_right")) is None
    assert fast_twins(model, dict(type="fuzzy_pd")) is None
    assert fast_twins(dict(model, type="full_car"), fuzzy) is None


def _tuning_setup(**cost):
    """``(tuning_setup, cfg, model, vehicle)`` of configs/front_axle.yaml with 2 training
    roads × 0.7 s and ``cost`` in its ``tuning.cost``."""
    import yaml

    from suspjax.build import build_model
    from suspjax.config import load_config
    from suspjax.tune_setup import tuning_setup

    root = Path(__file__).resolve().parents[1]
    raw = yaml.safe_load((root / "configs" / "front_axle.yaml").read_text())
    raw["tuning"]["train_roads"].update(duration=0.7, batch=2)
    raw["tuning"]["cost"].update(cost)
    cfg = load_config(raw)
    model, vehicle = build_model(cfg["model"])
    return tuning_setup(cfg, model, vehicle), cfg, model, vehicle


def test_reference_roads_set_the_references_batch_apart_from_the_training_batch():
    from suspjax.controllers.passive import passive
    from suspjax.cost import references_from
    from suspjax.rollout import simulate_batch

    default, cfg, model, vehicle = _tuning_setup(reference_roads=None)  # max(2, 8) roads
    eight, _, _, _ = _tuning_setup(reference_roads=8)
    three, _, _, _ = _tuning_setup(reference_roads=3)
    assert default.cost.references == eight.cost.references
    assert three.cost.references != eight.cost.references
    # three roads drawn as tuning_setup documents (the reference key), simulated here
    roads3 = road_sampler(0.7, DT, 3, default.road_options, default.dtype)(
        jax.random.fold_in(default.key, 2**30)
    )
    run = simulate_batch(model, vehicle, passive(), (), roads3, DT)
    want = references_from(
        run.outputs, model.static_tire_load(vehicle), DT, skip=cfg["tuning"]["cost"]["skip"]
    )
    for name in ("ride", "handling", "travel"):
        np.testing.assert_allclose(
            getattr(three.cost.references, name), getattr(want, name), rtol=1e-6
        )
