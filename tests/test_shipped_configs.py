"""Every config the repository ships loads, builds, and — shortened — tunes end to end.

The full configs take minutes (their documented commands: README.md, docs/TUNING.md,
docs/PREVIEW_ROBUST.md); here the same files run with short roads, a batch of two and two
optimiser steps, which exercises every code path they select (model, roads, controllers,
preview, robust tuning, held-out vehicles, report) without the cost of the real run.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest

from suspjax.build import PARAMETER_ENTRIES, build_all, construction
from suspjax.config import CONTROLLER, load_config, read_yaml

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "configs").glob("*.yaml")) + sorted(
    (ROOT / "configs" / "reproduce").glob("*.yaml")
)


def test_controllers_built_alike_share_their_functions():
    """The front axle's entries: the thesis FLC and its antisymmetric preset differ only in
    parameters, as do the three LQRs; a fault or other inputs make another controller."""
    cfg = load_config(ROOT / "configs" / "front_axle.yaml")
    by_name = {c.name: c.controller for c in build_all(cfg)[3]}
    assert by_name["flc"] is by_name["flc_antisym"]
    assert by_name["lqr_thesis"] is by_name["lqr_printed"] is by_name["lqr_physical"]
    assert by_name["flc"] is not by_name["flc_dead_right"]
    assert by_name["flc_left_only"] is not by_name["flc_right_only"]
    assert by_name["passive"] is not by_name["skyhook"]
    flc = next(c for c in cfg["controllers"] if c["name"] == "flc")
    other = {**flc, "inputs": ("susp_velocity", "susp_deflection")}
    assert construction(other) != construction(flc)
    assert construction({**flc, "name": "x", "preset": "thesis_antisymmetric"}) == (
        construction(flc)
    )
    assert construction({**flc, "preview": {"horizon": 0.2, "step": 0.01}}) != construction(flc)
    # Every parameter entry is a key of its type's section (a typo would share nothing, or
    # worse, hide a structural key), and every type has its list.
    assert set(PARAMETER_ENTRIES) == set(CONTROLLER.variants)
    for kind, names in PARAMETER_ENTRIES.items():
        assert set(names) <= set(CONTROLLER.variants[kind].names()), kind


def test_every_shipped_config_loads():
    for path in SHIPPED:
        load_config(path)


# (configs/reproduce/*.yaml are built and run by tests/test_reproduce.py.)
TOP = sorted((ROOT / "configs").glob("*.yaml"))


@pytest.mark.parametrize("path", TOP, ids=[p.name for p in TOP])
def test_shipped_config_builds(path):
    cfg = load_config(path)
    model, vehicle, scenarios, controllers = build_all(cfg)
    assert scenarios and controllers
    for scenario in scenarios:
        assert scenario.roads.shape[-1] == model.n_corners
    names = [c.name for c in controllers]
    assert len(set(names)) == len(names)
    # build_all shares one Controller object between the entries built alike (one compile
    # in evaluate), and only between those.
    for a, spec_a in zip(controllers, cfg["controllers"], strict=True):
        for b, spec_b in zip(controllers, cfg["controllers"], strict=True):
            same = construction(spec_a) == construction(spec_b)
            assert (a.controller is b.controller) == same, (a.name, b.name)


def _shortened(path: Path) -> dict:
    """The config with short roads, two steps, and only the controllers it tunes (and the
    passive reference) on one step-like and one random scenario: every path it selects,
    a fraction of the compile time."""
    data = copy.deepcopy(read_yaml(path))
    items = data["tuning"]["tune"]
    # The one tune item that shows what the config is for: a robust one, else one with a
    # preview, else the first.
    previewed = {c["name"] for c in data["controllers"] if c.get("preview")}
    item = next(
        (i for i in items if i.get("robust")),
        next((i for i in items if i["controller"] in previewed), items[0]),
    )
    data["tuning"]["tune"] = [item]
    tuned = {item["controller"]}
    data["controllers"] = [
        c for c in data["controllers"] if c["name"] in tuned or c["type"] == "passive"
    ][: len(tuned) + 1]
    random = [s for s in data["scenarios"] if s["road"]["type"] == "iso8608"][:1]
    other = [s for s in data["scenarios"] if s["road"]["type"] != "iso8608"][:1]
    data["scenarios"] = other + random
    data["simulation"]["duration"] = 0.6
    for scenario in data["scenarios"]:
        road = scenario["road"]
        if road["type"] == "iso8608":
            road["n_roads"] = 2
        for key in ("start", "second_start"):
            if key in road:
                road[key] = {"start": 0.1, "second_start": 0.3}[key]
    tuning = data["tuning"]
    tuning["train_roads"] = {**tuning["train_roads"], "duration": 0.6, "batch": 2}
    tuning["optimiser"] = {**tuning["optimiser"], "steps": 2}
    if tuning["optimiser"].get("warmup_steps"):  # one step of each phase
        tuning["optimiser"]["warmup_steps"] = 1
    tuning["cost"] = {**tuning.get("cost", {}), "skip": 0.1}
    tuning["checkpoint_every"] = 1
    if "vehicle_distribution" in tuning:
        tuning["vehicle_distribution"]["held_out"] = min(
            2, tuning["vehicle_distribution"].get("held_out", 0)
        )
    return data


@pytest.mark.parametrize("name", ["full_car", "preview", "robust", "front_axle_lbfgs"])
def test_new_configs_tune_end_to_end_shortened(name, tmp_path):
    """In this process x64 is on and front_axle_lbfgs.yaml is float32: its adam warm-up
    step, on the batched core, is where float64 seed values once met float32 roads (tune
    now builds the seed in the simulation's dtype)."""
    from suspjax.tune import run

    cfg = load_config(_shortened(ROOT / "configs" / f"{name}.yaml"))
    code = run(cfg, tmp_path)
    assert code == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    params = json.loads((tmp_path / "params.json").read_text())
    tuned = [item["name"] or f"{item['controller']}_tuned" for item in cfg["tuning"]["tune"]]
    for controller in tuned:
        assert params[controller]["steps"] == 2
        assert controller in metrics
    for per in metrics.values():
        for scenario, row in per.items():
            if scenario == "held_out_vehicles":
                assert row["n_vehicles"] == 2
            values = [v for v in row.values() if isinstance(v, float)]
            assert values and all(math.isfinite(v) for v in values), (scenario, row)
    assert (tmp_path / "report.md").stat().st_size > 0
    record = json.loads((tmp_path / "run.json").read_text())
    assert record["config"] == json.loads((tmp_path / "config.json").read_text())
    assert record["config"]["model"]["type"] == cfg["model"]["type"]
