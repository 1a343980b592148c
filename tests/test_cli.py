"""The entry points ``python -m suspjax.simulate`` and ``python -m suspjax.tune`` (SPEC §9),
run as subprocesses on tiny configs, and how a divergent run is reported.

The subprocesses are started once, by a module fixture, two or three at a time: a tune that
is SIGKILLed as soon as its first checkpoint appears, beside a simulate; then the
uninterrupted tune, a divergent simulate and one with a time step that is too large; last the
killed tune resumed with ``--resume``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml
from _fuzzy_tools import fuzzylab_eval, fuzzylab_patched, fuzzylite_eval, fuzzylite_exe

from suspjax.build import RK4_STABILITY_LIMIT, BuiltController, build_scenario
from suspjax.controllers import FuzzyParams, SkyhookParams, fuzzy_inference, passive, skyhook
from suspjax.evaluate import evaluate
from suspjax.models import front_axle, quarter_car
from suspjax.report import REPORT_METRICS, corner_mean
from suspjax.rollout import simulate_batch

CORNERS = front_axle().corner_names
SCENARIOS = ("right_step", "iso")
CONTROLLERS = ("passive", "flc", "lqr")
TUNED = ("flc_tuned", "passive_tuned")
STEPS = 4
TIMEOUT = 600  # s, for any one subprocess

BASE = {
    "model": {"type": "front_axle"},
    "simulation": {"dt": 0.001, "duration": 1.0},
    "scenarios": [
        {
            "name": "right_step",
            "road": {"type": "step", "height": 0.05, "start": 0.2, "side": "right"},
        },
        {
            "name": "iso",
            "road": {
                "type": "iso8608",
                "road_class": "C",
                "speed": 20.0,
                "seed": 101,
                "n_roads": 2,
            },
        },
    ],
    "controllers": [
        {"name": "passive", "type": "passive"},
        {"name": "flc", "type": "fuzzy", "preset": "thesis"},
        {"name": "lqr", "type": "lqr", "weights": "physical"},
    ],
    "tuning": {
        "seed": 0,
        "tune": [{"controller": "flc"}, {"controller": "passive"}],
        "train_roads": {"duration": 1.0, "batch": 2},
        "optimiser": {"steps": STEPS},
        "cost": {"skip": 0.2},
        "checkpoint_every": 2,
    },
}

#: The ZOH skyhook loop is unstable once c_sky dt / m_s > 2 (c_sky > 4.8e5 N·s/m on the
#: quarter car): 1e7 blows up within a few steps of the bump. The schema allows it (only
#: c_sky >= 0 is required), and the passive-model dt check cannot see it.
DIVERGENT = {
    "model": {"type": "quarter_car"},
    "simulation": {"dt": 0.001, "duration": 0.5},
    "scenarios": [
        {"name": "bump", "road": {"type": "bump", "height": 0.05, "length": 1.0, "start": 0.1}}
    ],
    "controllers": [
        {"name": "passive", "type": "passive"},
        {"name": "skyhook", "type": "skyhook", "sky_damping": 1.0e7},
    ],
}

TOO_LARGE_DT = 0.05  # s: the front axle's wheel hop needs dt <= ~0.04 s for RK4

#: The uninterrupted tune's two tuned controllers loaded from its params.json (a path
#: relative to the config file), scored again, and the passive one tuned one step further.
RETUNE = {
    **BASE,
    "controllers": [
        *BASE["controllers"],
        {"name": "flc_tuned", "type": "fuzzy", "params_from": {"file": "tune/params.json"}},
        {"name": "passive_tuned", "type": "passive", "params_from": {"file": "tune/params.json"}},
    ],
    "tuning": {
        **BASE["tuning"],
        "tune": [{"controller": "passive_tuned", "name": "passive_more"}],
        "optimiser": {"steps": 1},
    },
}


class Job:
    """One ``python -m`` run, its output in files (no pipe can fill up and block it)."""

    def __init__(self, base: Path, name: str, module: str, config: Path, out: Path, *extra, env):
        self.name, self.out = name, out
        self.stdout_path, self.stderr_path = base / f"{name}.stdout", base / f"{name}.stderr"
        self._stdout = self.stdout_path.open("w")
        self._stderr = self.stderr_path.open("w")
        cmd = [sys.executable, "-m", module, str(config), "--out", str(out), *extra]
        self.started = time.monotonic()
        self.proc = subprocess.Popen(cmd, stdout=self._stdout, stderr=self._stderr, env=env)
        self.rc: int | None = None
        self.wall = math.nan

    def wait(self) -> Job:
        if self.rc is None:
            try:
                self.rc = self.proc.wait(timeout=TIMEOUT)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.rc = self.proc.wait()
            self.wall = time.monotonic() - self.started
            self._stdout.close()
            self._stderr.close()
        return self

    @property
    def stdout(self) -> str:
        return self.stdout_path.read_text()

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def describe(self) -> str:
        return f"{self.name}: rc={self.rc}\nstdout:\n{self.stdout}\nstderr:\n{self.stderr}"


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every subprocess, scheduled so that the later ones reuse the earlier ones' compiled
    XLA executables through the suite's persistent compilation cache (tests/conftest.py;
    same code, same inputs: the numbers do not change; a resumed run is then as cheap as
    the steps it has left)."""
    base = tmp_path_factory.mktemp("cli")
    env = dict(os.environ)
    uncached = {k: v for k, v in env.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    config = _write(base / "front.yaml", BASE)
    divergent = _write(base / "divergent.yaml", DIVERGENT)
    too_large = _write(
        base / "too_large.yaml", {**BASE, "simulation": {"dt": TOO_LARGE_DT, "duration": 1.0}}
    )
    retune = _write(base / "retune.yaml", RETUNE)

    def start(name, module, cfg, out, *extra, cache=True):
        jobs[name] = Job(base, name, module, cfg, out, *extra, env=env if cache else uncached)
        return jobs[name]

    jobs: dict[str, Job] = {}
    killed = start("killed", "suspjax.tune", config, base / "resumed")
    start("simulate", "suspjax.simulate", config, base / "simulate")
    # Kill the first tune as soon as a checkpoint exists (written by an atomic rename:
    # "*.ckpt" never matches a half-written temporary file); then run the uninterrupted
    # tune, and after it resume the killed one with --resume.
    checkpoints = base / "resumed" / "checkpoints"
    killed.checkpoints_at_kill, killed.finished_before_kill = [], None
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        if "tune" not in jobs:
            found = sorted(p.name for p in checkpoints.glob("*.ckpt"))
            if found or killed.proc.poll() is not None:
                if killed.proc.poll() is None:
                    killed.proc.send_signal(signal.SIGKILL)
                killed.wait()
                killed.checkpoints_at_kill = found
                killed.finished_before_kill = (base / "resumed" / "params.json").exists()
                start("tune", "suspjax.tune", config, base / "tune")
        elif "resumed" not in jobs and jobs["tune"].proc.poll() is not None:
            start("resumed", "suspjax.tune", config, base / "resumed", "--resume")
            # The same config and seed again, from scratch: determinism.
            start("again", "suspjax.tune", config, base / "again")
            start("retune", "suspjax.tune", retune, base / "retune")
        if "divergent" not in jobs and jobs["simulate"].proc.poll() is not None:
            # (Nothing to share with the others: no cache, no stray cache warnings.)
            start("divergent", "suspjax.simulate", divergent, base / "divergent", cache=False)
            start("too_large", "suspjax.simulate", too_large, base / "too_large", cache=False)
        if len(jobs) == 8 and all(j.proc.poll() is not None for j in jobs.values()):
            break
        time.sleep(0.02)
    for job in jobs.values():
        job.wait()
    jobs["config"] = config
    jobs["env"] = env
    return jobs


# ----------------------------------------------------------------------------- simulate


def test_simulate_writes_metrics_figures_and_table(runs):
    job = runs["simulate"]
    assert job.rc == 0, job.describe()
    metrics = json.loads((job.out / "metrics.json").read_text())
    assert list(metrics) == list(CONTROLLERS)
    for name, per in metrics.items():
        assert list(per) == list(SCENARIOS)
        for scenario, row in per.items():
            assert len(row) > 10
            for metric, value in row.items():
                assert type(value) is float and math.isfinite(value), (name, scenario, metric)
            assert "rms_body_acc_wk_left" in row and "rms_roll" in row
        assert "settling_time_right" in per["right_step"]
        assert "settling_time_right" not in per["iso"]  # step metrics on step-like roads only
    # The stepped (right) side moves more than the other one, for every controller.
    for per in metrics.values():
        row = per["right_step"]
        assert row["max_susp_travel_right"] > row["max_susp_travel_left"]
    for scenario in SCENARIOS:
        png = job.out / f"{scenario}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in job.out.glob("*.png")) == sorted(f"{s}.png" for s in SCENARIOS)
    table = job.stdout
    for name in CONTROLLERS:
        assert re.search(rf"^right_step\s+{name}\s", table, flags=re.M), table
        assert re.search(rf"^iso\s+{name}\s", table, flags=re.M), table
    assert json.loads((job.out / "config.json").read_text())["simulation"]["dt"] == 0.001


# ----------------------------------------------------------------------------- tune


def test_tune_writes_every_output(runs):
    job = runs["tune"]
    assert job.rc == 0, job.describe()
    out = job.out
    for name in ("metrics.json", "params.json", "history.csv", "report.md", "config.json"):
        assert (out / name).stat().st_size > 0, name
    for name in ("controller.fis", "controller.fcl"):
        assert "flc_tuned" in (out / name).read_text()
    pngs = {p.name for p in out.glob("*.png")}
    expected = {
        "cost_history.png",
        "memberships_flc_tuned.png",
        "surface_flc_tuned.png",
        "ride_handling.png",
        *(f"{s}.png" for s in SCENARIOS),
    }
    assert expected <= pngs, pngs

    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics) == [*CONTROLLERS, *TUNED]
    for per in metrics.values():
        assert list(per) == list(SCENARIOS)
        for row in per.values():
            assert "cost" in row
            assert all(type(v) is float and math.isfinite(v) for v in row.values())

    with (out / "history.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    for name in TUNED:
        mine = [r for r in rows if r["controller"] == name]
        assert [int(r["step"]) for r in mine] == list(range(STEPS))
        assert all(math.isfinite(float(r["cost"])) and r["skipped"] == "0.0" for r in mine)
    assert len(rows) == STEPS * len(TUNED)

    params = json.loads((out / "params.json").read_text())
    assert list(params) == [*CONTROLLERS, *TUNED]
    for name, seed, family in (
        ("flc_tuned", "flc", "fuzzy"),
        ("passive_tuned", "passive", "passive"),
    ):
        entry = params[name]
        assert entry["seed"] == seed and entry["family"] == family
        assert entry["steps"] == STEPS and entry["stopped"] == "steps"
    flc, tuned = params["flc"]["params"], params["flc_tuned"]["params"]
    assert flc["output_gain"] == 100.0 and tuned["output_gain"] != 100.0
    for c, w in zip(tuned["centres"], tuned["widths"], strict=True):
        assert np.all(np.diff(c) > 0) and np.all(np.asarray(w) > 0)
    rates = params["passive_tuned"]["vehicle"]
    assert sorted(rates) == sorted(
        f"{k}_{c}" for k in ("spring_stiffness", "damping") for c in CORNERS
    )
    assert rates["spring_stiffness_left"] == rates["spring_stiffness_right"] != 16812.0
    assert (
        len(params["lqr"]["params"]["gain"]) == 2 and len(params["lqr"]["params"]["gain"][0]) == 8
    )
    assert "diverged" not in job.stderr


def _report_tables(text: str) -> dict[str, dict[str, list[str]]]:
    """``scenario -> controller -> cells`` from report.md's "Held-out results" tables."""
    tables, scenario = {}, None
    for line in text.splitlines():
        heading = re.match(r"^### (\S+)$", line)
        if heading:
            scenario = heading.group(1)
            tables[scenario] = {}
            continue
        if scenario and line.startswith("| ") and not line.startswith("| controller "):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            tables[scenario][cells[0]] = cells[1:]
        elif line.startswith("## "):
            scenario = None
    return tables


def test_report_numbers_are_the_metrics(runs):
    out = runs["tune"].out
    assert runs["tune"].rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    text = (out / "report.md").read_text()
    head = "| controller | " + " | ".join(label for _, label in REPORT_METRICS) + " |"
    assert text.count(head) == len(SCENARIOS)
    tables = _report_tables(text)
    assert list(tables) == list(SCENARIOS)
    for scenario, rows in tables.items():
        assert list(rows) == list(metrics)
        for name, cells in rows.items():
            assert len(cells) == len(REPORT_METRICS)
            for (base, label), cell in zip(REPORT_METRICS, cells, strict=True):
                want = corner_mean(metrics[name][scenario], base, CORNERS)
                if want is None:
                    assert cell == "–", (scenario, name, label, cell)
                    continue
                assert cell == f"{want:.4g}", (scenario, name, label, cell, want)
                assert float(cell) == pytest.approx(want, rel=5e-4, abs=1e-12)


def _tuned_fuzzy(entry: dict) -> FuzzyParams:
    p = entry["params"]
    return FuzzyParams(
        centres=tuple(jnp.asarray(c, jnp.float64) for c in p["centres"]),
        widths=tuple(jnp.asarray(w, jnp.float64) for w in p["widths"]),
        rule_outputs=jnp.asarray(p["rule_outputs"], jnp.float64),
        output_gain=jnp.asarray(p["output_gain"], jnp.float64),
        input_scaling=jnp.asarray(p["input_scaling"], jnp.float64),
    )


def _fuzzylite(path: Path, fmt: str, x: np.ndarray, tmp_path: Path) -> np.ndarray:
    """The fuzzylite command-line tool's outputs at ``x`` (tests/_fuzzy_tools.py)."""
    return fuzzylite_eval(fuzzylite_exe(), path, fmt, x, tmp_path)


def _fuzzylab(path: Path, x: np.ndarray) -> np.ndarray:
    """fuzzylab's readfis + evalfis under numpy >= 2 (tests/_fuzzy_tools.py)."""
    with fuzzylab_patched() as lab:
        return fuzzylab_eval(lab, path, x)[1]


#: Of full scale. fuzzylite drops rules firing below 1e-6 (tests/test_export.py); fuzzylab is
#: exact, up to the float32 rounding of the tuned run's folded parameters.
READER_RTOL = {"fuzzylite-fis": 1e-5, "fuzzylite-fcl": 1e-5, "fuzzylab-fis": 1e-6}


@pytest.mark.parametrize("reader", sorted(READER_RTOL))
def test_exported_controller_computes_the_tuned_params(runs, reader, tmp_path):
    """controller.fis / .fcl, read by an independent reader, give G·y of the tuned params in
    params.json (G·y is the thesis-convention force; suspjax applies u = −G·y)."""
    out = runs["tune"].out
    assert runs["tune"].rc == 0
    params = _tuned_fuzzy(json.loads((out / "params.json").read_text())["flc_tuned"])
    rng = np.random.default_rng(0)
    scale = np.asarray(params.input_scaling)
    lo = np.array([float(np.min(c)) for c in params.centres]) / scale
    hi = np.array([float(np.max(c)) for c in params.centres]) / scale
    x = rng.uniform(lo, hi, (12, 2))  # inside the universes: no saturation to disagree on
    x[:3] = [[0.0, 0.0], [0.01, -0.1], [-0.02, 0.3]]  # what a suspension sees
    tool, fmt = reader.split("-")
    path = out / f"controller.{fmt}"
    got = _fuzzylite(path, fmt, x, tmp_path) if tool == "fuzzylite" else _fuzzylab(path, x)
    want = float(params.output_gain) * np.asarray(fuzzy_inference(params, jnp.asarray(x)))
    full_scale = float(np.max(np.abs(float(params.output_gain) * np.asarray(params.rule_outputs))))
    assert np.max(np.abs(got - want)) <= READER_RTOL[reader] * full_scale, (got, want)
    assert np.ptp(want) > 0.01 * full_scale  # not a flat comparison


# ----------------------------------------------------------------------------- kill & resume


def test_killed_run_resumes_to_the_uninterrupted_result(runs):
    killed, resumed, whole = runs["killed"], runs["resumed"], runs["tune"]
    assert killed.checkpoints_at_kill, killed.describe()
    assert killed.rc == -signal.SIGKILL and not killed.finished_before_kill, killed.describe()
    assert resumed.rc == 0, resumed.describe()
    got = json.loads((resumed.out / "params.json").read_text())
    want = json.loads((whole.out / "params.json").read_text())
    for name in TUNED:
        assert got[name]["params"] == want[name]["params"], name
        assert got[name].get("vehicle") == want[name].get("vehicle"), name
        assert got[name]["steps"] == want[name]["steps"] == STEPS
    assert got == want

    def history(job):
        with (job.out / "history.csv").open() as handle:
            return [
                {k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(handle)
            ]

    assert history(resumed) == history(whole)
    metrics_got = json.loads((resumed.out / "metrics.json").read_text())
    metrics_want = json.loads((whole.out / "metrics.json").read_text())
    assert metrics_got == metrics_want


#: Kills of the chain below: the signal, and when, as a fraction of an uninterrupted run's
#: wall time (drawn once from a seeded generator: random points, the same in every run).
KILLS = tuple(
    zip(
        (signal.SIGKILL, signal.SIGINT, signal.SIGKILL),
        np.random.default_rng(20261212).uniform(0.25, 0.9, 3),
        strict=True,
    )
)


@pytest.fixture(scope="module")
def chain(runs, tmp_path_factory):
    """One tune killed at several random moments (SIGKILL and SIGINT), each time resumed
    with ``--resume`` into the same folder, the last resume left to finish."""
    base = tmp_path_factory.mktemp("chain")
    out = base / "out"
    wall = max(runs["again"].wall, 1.0)
    jobs = []
    for i, (sig, fraction) in enumerate(KILLS):
        extra = ("--resume",) if i else ()
        job = Job(base, f"kill{i}", "suspjax.tune", runs["config"], out, *extra, env=runs["env"])
        time.sleep(fraction * wall)
        job.signal, job.landed = sig, sorted(p.name for p in (out / "checkpoints").glob("*.ckpt"))
        job.proc.send_signal(sig)
        jobs.append(job.wait())
    jobs.append(
        Job(base, "last", "suspjax.tune", runs["config"], out, "--resume", env=runs["env"]).wait()
    )
    return jobs


def _history_rows(out: Path) -> list[dict]:
    with (out / "history.csv").open() as handle:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(handle)]


def test_killed_at_random_points_and_resumed_ends_where_an_uninterrupted_run_does(runs, chain):
    whole = runs["tune"]
    landed = [(job.signal.name, job.rc, job.landed) for job in chain[:-1]]
    for job in chain[:-1]:
        # Killed (SIGKILL) or stopped cleanly (SIGINT: exit 130 after saving a checkpoint;
        # -SIGINT while Python was still starting up), unless the run had already finished.
        assert job.rc in (-signal.SIGKILL, 130, -signal.SIGINT, 0), job.describe()
        if job.rc == 130:
            assert "interrupted" in job.stderr, job.describe()
    last = chain[-1]
    assert last.rc == 0, (landed, last.describe())
    out = last.out
    got = json.loads((out / "params.json").read_text())
    want = json.loads((whole.out / "params.json").read_text())
    assert got == want, landed
    assert _history_rows(out) == _history_rows(whole.out), landed
    assert (out / "metrics.json").read_bytes() == (whole.out / "metrics.json").read_bytes()
    # Nothing torn or left over: every JSON output parses, no temporary files remain.
    for path in out.rglob("*.json"):
        json.loads(path.read_text())
    assert not [p for p in out.rglob("*.tmp")], sorted(out.rglob("*"))


def test_same_config_and_seed_give_the_same_results(runs):
    """Two runs from scratch of one config on one machine: identical numbers and records."""
    first, again = runs["tune"], runs["again"]
    assert first.rc == again.rc == 0, again.describe()
    for name in ("metrics.json", "params.json", "config.json", "controller.fis"):
        assert (first.out / name).read_bytes() == (again.out / name).read_bytes(), name
    assert _history_rows(first.out) == _history_rows(again.out)
    record = json.loads((again.out / "run.json").read_text())
    other = json.loads((first.out / "run.json").read_text())
    assert record["argv"] == [str(runs["config"]), "--out", str(again.out)]
    assert {**record, "argv": None} == {**other, "argv": None}  # no clock, no host name
    assert record["seeds"] == {"tuning": 0, "scenario:iso": 101}
    assert record["config"] == json.loads((again.out / "config.json").read_text())
    from importlib import metadata

    for package in ("jax", "jaxlib", "optax", "numpy"):
        assert record["versions"][package] == metadata.version(package)
    assert record["command"] == "suspjax.tune" and record["jax_backend"] == jax.default_backend()
    assert record["xla_flags"] == os.environ.get("XLA_FLAGS", "")
    # the subprocess inherits this process's environment, JAX_DISABLE_MOST_OPTIMIZATIONS too
    assert record["jax_disable_most_optimizations"] is jax.config.read(
        "jax_disable_most_optimizations"
    )


# ----------------------------------------------------------------------------- divergence


def test_tuned_controllers_loaded_from_params_json_score_and_tune_on(runs):
    """``params_from``: the tune's own tuned controllers, loaded from its params.json, score
    exactly as they did in that run, and a tune from the loaded passive suspension starts
    at its rates (one adam step moves each log-rate by at most the learning rate), not at
    the configured vehicle's."""
    job, tune = runs["retune"], runs["tune"]
    assert job.rc == 0, job.describe()
    got = json.loads((job.out / "metrics.json").read_text())
    want = json.loads((tune.out / "metrics.json").read_text())
    for name in TUNED:
        assert got[name] == want[name], name
    saved = json.loads((tune.out / "params.json").read_text())
    params = json.loads((job.out / "params.json").read_text())
    assert params["passive_more"]["seed"] == "passive_tuned"
    lr = 0.05  # the schema's default learning rate, constant
    loaded, more = saved["passive_tuned"]["vehicle"], params["passive_more"]["vehicle"]
    configured = front_axle().default_params()
    assert (
        set(loaded)
        == set(more)
        == {
            "spring_stiffness_left",
            "spring_stiffness_right",
            "damping_left",
            "damping_right",
        }
    )
    # The first tune moved the rates further than one step can (else this tells nothing).
    assert max(abs(math.log(v / getattr(configured, k))) for k, v in loaded.items()) > 2 * lr
    for key, value in more.items():
        assert abs(math.log(value / loaded[key])) <= lr * (1 + 1e-4), key
    recorded = json.loads((job.out / "config.json").read_text())["controllers"][3]
    assert recorded["params_from"]["file"] == str((tune.out / "params.json").resolve())
    assert len(recorded["params_from"]["sha256"]) == 64


def test_divergent_simulate_exits_3_and_says_so(runs):
    job = runs["divergent"]
    assert job.rc == 3, job.describe()
    assert "diverged" in job.stderr and "'skyhook'" in job.stderr and "'bump'" in job.stderr
    metrics = json.loads((job.out / "metrics.json").read_text())
    row = metrics["skyhook"]["bump"]
    assert row["diverged"] is True and set(row) == {"diverged", "divergence_time", "diverged_roads"}
    assert 0.1 < row["divergence_time"] < 0.2  # within a few steps of the bump at 0.1 s
    assert row["diverged_roads"] == 1
    assert all(math.isfinite(v) for v in metrics["passive"]["bump"].values())
    assert "DIVERGED" in job.stdout
    assert (job.out / "bump.png").exists()  # the other controller is still plotted


def test_evaluate_reports_divergence_with_its_time():
    model = quarter_car()
    vehicle = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), model.default_params())
    dt = 1e-3
    spec = {
        "name": "bump",
        "road": {
            "type": "bump",
            "height": 0.05,
            "length": 1.0,
            "speed": 10.0,
            "start": 0.1,
            "side": "both",
        },
    }
    scenario = build_scenario(spec, model, 0.5, dt, jnp.float64)
    unstable = SkyhookParams(jnp.asarray(1.0e7))
    controllers = [
        BuiltController("passive", passive(), (), {"type": "passive"}),
        BuiltController("skyhook", skyhook(), unstable, {"type": "skyhook"}),
    ]
    result = evaluate(model, vehicle, controllers, [scenario], dt)
    (div,) = result.divergences
    run = simulate_batch(model, vehicle, skyhook(), unstable, scenario.roads, dt)
    step = int(run.divergence_step[0])
    assert bool(run.diverged[0]) and 0 < step < run.time.shape[-1]
    assert (div.controller, div.scenario, div.road) == ("skyhook", "bump", 0)
    assert div.time == step * dt
    assert 0.1 < div.time < 0.2
    assert result.metrics["skyhook"]["bump"] == {
        "diverged": True,
        "divergence_time": step * dt,
        "diverged_roads": 1,
    }
    assert all(np.isfinite(v) for v in result.metrics["passive"]["bump"].values())
    assert "skyhook" not in result.samples["bump"] and "passive" in result.samples["bump"]
    assert "diverged" in div.message() and f"{div.time:.4f}" in div.message()
    assert all(np.isfinite(div.body_displacement))
    # The state just before: every state-like signal, finite, named with its unit.
    assert set(div.last_sample) == {
        "body_displacement",
        "body_velocity",
        "wheel_displacement",
        "susp_deflection",
        "force",
    }
    assert all(np.isfinite(v).all() for v in div.last_sample.values())
    for name in ("body_velocity", "wheel_displacement", "force"):
        assert name in div.message()
    last = int(run.divergence_step[0]) - 1
    np.testing.assert_allclose(div.last_sample["force"], np.asarray(run.outputs["force"][0, last]))


def test_evaluate_runs_one_program_per_controller_object(monkeypatch):
    """Two entries that share one controller object (as suspjax.build makes entries built
    alike) run through one jitted simulation, compiled once, and score exactly as each
    alone."""
    import suspjax.evaluate as evaluate_lib

    model = quarter_car()
    vehicle = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), model.default_params())
    dt = 1e-3
    spec = {"name": "step", "road": {"type": "step", "height": 0.05, "start": 0.1}}
    scenario = build_scenario(spec, model, 0.4, dt, jnp.float64)
    sky = skyhook()
    controllers = [
        BuiltController("soft", sky, SkyhookParams(jnp.asarray(800.0)), {"type": "skyhook"}),
        BuiltController("firm", sky, SkyhookParams(jnp.asarray(3000.0)), {"type": "skyhook"}),
    ]
    built, runs = [], []
    runner = evaluate_lib._runner

    def counted(*args, **kwargs):
        built.append(args[1])
        runs.append(runner(*args, **kwargs))
        return runs[-1]

    monkeypatch.setattr(evaluate_lib, "_runner", counted)
    shared = evaluate(model, vehicle, controllers, [scenario], dt)
    assert built == [sky]
    assert runs[0]._cache_size() == 1  # the second entry's params hit the first's compile
    alone = evaluate(model, vehicle, controllers[1:], [scenario], dt)
    assert shared.metrics["firm"] == alone.metrics["firm"]
    assert shared.metrics["soft"] != shared.metrics["firm"]


def test_too_large_time_step_is_refused_up_front(runs):
    job = runs["too_large"]
    assert job.rc == 2, job.describe()
    err = job.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("config error: simulation.dt: got 0.05;"), err
    limit = float(re.search(r"dt <= ([0-9.eE+-]+) s", err).group(1))
    model = front_axle()
    a, _, _ = jax.jit(model.linearise)(model.default_params())
    fastest = float(np.max(np.abs(np.linalg.eigvals(np.asarray(a, dtype=np.float64)))))
    assert limit == pytest.approx(RK4_STABILITY_LIMIT / fastest, rel=1e-2)
    assert limit < TOO_LARGE_DT
    assert not (job.out / "metrics.json").exists()


def test_resume_with_a_changed_config_is_refused_by_name(tmp_path, capsys):
    """``--resume`` continues the checkpoints of the run that wrote ``--out``: a config whose
    model, simulation, controllers or tuning differ is refused before anything is built, with
    the first key that differs, its value and the checkpointed one; the scenarios (only
    evaluated) may change."""
    from suspjax.config import ConfigError, load_config
    from suspjax.io import write_json
    from suspjax.tune import _check_resumable, main

    cfg = load_config(BASE)
    out = tmp_path / "out"
    out.mkdir()
    _check_resumable(cfg, out)  # no config.json yet: a first run, nothing to compare
    write_json(out / "config.json", cfg)
    _check_resumable(cfg, out)  # the same config
    _check_resumable({**cfg, "scenarios": cfg["scenarios"][:1]}, out)
    changed = json.loads(json.dumps(BASE))
    changed["tuning"]["optimiser"] = {"name": "lbfgs", "steps": STEPS}
    with pytest.raises(ConfigError) as info:
        _check_resumable(load_config(changed), out)
    assert info.value.path == "tuning.optimiser.name" and info.value.value == "lbfgs"
    assert "the checkpointed run's value, 'adam'" in str(info.value)
    # the command line: exit 2, one line naming the key
    config = _write(tmp_path / "changed.yaml", changed)
    assert main([str(config), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("config error: tuning.optimiser.name: got 'lbfgs';"), err
    assert len(err.splitlines()) == 1
