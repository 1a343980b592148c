"""Config validation: bad values are refused naming the key path, the value and what is allowed."""

import copy
import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from suspjax.config import config_markdown, load_config
from suspjax.schema import ConfigError

ROOT = Path(__file__).resolve().parents[1]
BASE = yaml.safe_load((ROOT / "configs" / "front_axle.yaml").read_text())


def _with(path, value):
    cfg = copy.deepcopy(BASE)
    node = cfg
    *parents, last = path
    for p in parents:
        node = node.setdefault(p, {}) if isinstance(node, dict) else node[p]
    if isinstance(node, list) and last == len(node):
        node.append(value)  # a new entry
    else:
        node[last] = value
    return cfg


#: (path in the config, bad value, the key the message must name, a fragment of what is
#: allowed). Every row is refused by ``load_config`` and by both entry points with exit 2.
BAD = [
    # unknown keys, with the nearest name suggested
    (("model", "lineer"), True, "model.lineer", "did you mean 'linear'"),
    (("model", "params", "sprung_mas"), 500.0, "model.params.sprung_mas", "'sprung_mass'"),
    (("controllers", 0, "colour"), "red", "controllers[0].colour", "unknown key"),
    (
        ("tuning", "optimiser", "learning_rat"),
        0.1,
        "tuning.optimiser.learning_rat",
        "'learning_rate'",
    ),
    # types and ranges of the vehicle
    (("model", "params", "sprung_mass"), -575.0, "model.params.sprung_mass", "> 0"),
    (("model", "params", "sprung_mass"), "heavy", "model.params.sprung_mass", "a number"),
    (("model", "params", "damping_left"), 0.0, "model.params.damping_left", "> 0"),
    (("model", "params", "tire_stiffness"), 1.0e5, "model.params.tire_stiffness", "front_axle"),
    (("model", "params", "half_track_left"), "wide", "model.params.half_track_left", "a number"),
    (("model", "type"), "half_car", "model.type", "front_axle"),
    (("model", "linear"), "yes", "model.linear", "true or false"),
    (("model", "force_limit"), "hard", "model.force_limit", "'clip'"),
    # time step, durations, step counts
    (("simulation", "dt"), 0.0, "simulation.dt", "> 0"),
    (("simulation", "dt"), -1e-3, "simulation.dt", "> 0"),
    (("simulation", "dt"), 0.05, "simulation.dt", "RK4 needs dt <="),
    (("simulation", "duration"), float("nan"), "simulation.duration", "finite"),
    (("simulation", "duration"), 0.005, "simulation.duration", "at least 10 steps"),
    (("simulation", "duration"), 1.0005, "simulation.duration", "a whole number of steps"),
    (("simulation", "metrics_skip"), 5.0, "simulation.metrics_skip", "< simulation.duration"),
    (("simulation", "dtype"), "float16", "simulation.dtype", "float32"),
    # roads
    (("scenarios", 3, "road", "road_class"), "Z", "scenarios[3].road.road_class", "'A'"),
    (("scenarios", 3, "road", "road_class"), "c", "scenarios[3].road.road_class", "'C'"),
    (("scenarios", 3, "road", "speed"), 0.0, "scenarios[3].road.speed", "> 0"),
    (("scenarios", 3, "road", "correlation"), 1.5, "scenarios[3].road.correlation", "<= 1"),
    (("scenarios", 3, "road", "n_roads"), 20000, "scenarios[3].road.n_roads", "road-steps"),
    (("scenarios", 0, "road", "type"), "stepp", "scenarios[0].road.type", "did you mean 'step'"),
    (("scenarios", 1, "road", "side"), "middle", "scenarios[1].road.side", "left"),
    (("scenarios", 1, "road", "start"), 7.5, "scenarios[1].road.start", "simulation.duration"),
    (("scenarios", 0, "road", "second_start"), 0.2, "scenarios[0].road.second_start", "> start"),
    (
        ("scenarios", 0, "road"),
        {"type": "sine_sweep", "f_start": 1.0, "f_end": 800.0},
        "scenarios[0].road.f_end",
        "Nyquist",
    ),
    (("scenarios", 0, "name"), 3, "scenarios[0].name", "str"),
    # controllers
    (("controllers", 1, "sky_damping"), -5.0, "controllers[1].sky_damping", ">= 0"),
    (("controllers",), [], "controllers", "at least 1"),
    (("controllers", 2, "inputs"), ["susp_deflection", "speed"], "controllers[2].inputs", "speed"),
    (("controllers", 2, "output_gain"), "big", "controllers[2].output_gain", "a number"),
    (
        ("controllers", 10),
        {"name": "lqr_user", "type": "lqr", "weights": "user", "q_diag": [1.0], "r_diag": [1.0]},
        "controllers[10].q_diag",
        "8 numbers",
    ),
    (
        ("controllers", 10),
        {"name": "fpd", "type": "fuzzy_pd", "kp_min": 5000.0, "kp_max": 1000.0},
        "controllers[10].kp_max",
        ">= kp_min",
    ),
    (
        ("controllers", 2, "params_from"),
        {"file": "no_such_params.json"},
        "controllers[2].params_from.file",
        "cannot be read",
    ),
    # tuning
    (("tuning", "tune", 0, "controller"), "flcc", "tuning.tune[0].controller", "'flc'"),
    (("tuning", "tune", 0, "free"), ["centers"], "tuning.tune[0].free[0]", "centres"),
    (("tuning", "optimiser", "name"), "adammm", "tuning.optimiser.name", "'adam'"),
    # (the shipped config's schedule is cosine)
    (("tuning", "optimiser", "name"), "lbfgs", "tuning.optimiser.schedule", "constant"),
    (("tuning", "optimiser", "warmup_steps"), 5, "tuning.optimiser.warmup_steps", "allowed: 0"),
    (("tuning", "optimiser", "learning_rate"), -0.1, "tuning.optimiser.learning_rate", "> 0"),
    (("tuning", "optimiser", "steps"), 0, "tuning.optimiser.steps", ">= 1"),
    (("tuning", "checkpoint_every"), 0, "tuning.checkpoint_every", ">= 1"),
    (("tuning", "train_roads", "duration"), 0.004, "tuning.train_roads.duration", "10 steps"),
    (("tuning", "train_roads", "batch"), 20000, "tuning.train_roads.batch", "road-steps"),
    (("tuning", "cost", "skip"), 3.0, "tuning.cost.skip", "tuning.train_roads.duration"),
    (("tuning", "cost", "ride"), -1.0, "tuning.cost.ride", ">= 0"),
    (("tuning", "cost", "reference_roads"), 0, "tuning.cost.reference_roads", ">= 1"),
    (("tuning", "cost", "reference_roads"), 20000, "tuning.cost.reference_roads", "road-steps"),
]

#: Rows refused only when the config is built (they need the model), not by load_config.
AT_BUILD = {
    ("simulation.dt", "RK4 needs dt <="),
    ("controllers[2].inputs", "speed"),
    ("controllers[10].q_diag", "8 numbers"),
}
AT_LOAD = [b for b in BAD if (b[2], b[3]) not in AT_BUILD]


def test_the_bad_config_table_is_large():
    assert len(BAD) >= 30
    assert len({b[2] for b in BAD}) >= 30  # distinct keys
    assert len(AT_LOAD) == len(BAD) - len(AT_BUILD)


@pytest.mark.parametrize("path,value,key,allowed", AT_LOAD, ids=[b[2] for b in AT_LOAD])
def test_bad_value_names_key_value_and_allowed(path, value, key, allowed):
    with pytest.raises(ConfigError) as info:
        load_config(_with(path, value))
    message = str(info.value)
    assert info.value.path == key
    assert message.startswith(key + ":")
    assert allowed in message
    assert "\n" not in message


def test_an_lbfgs_warm_up_must_leave_lbfgs_steps():
    cfg = _with(("tuning", "optimiser"), {"name": "lbfgs", "steps": 20, "warmup_steps": 20})
    with pytest.raises(ConfigError) as info:
        load_config(cfg)
    assert info.value.path == "tuning.optimiser.warmup_steps"
    assert "must be < tuning.optimiser.steps (20)" in str(info.value)
    cfg["tuning"]["optimiser"]["warmup_steps"] = 10
    assert load_config(cfg)["tuning"]["optimiser"]["warmup_steps"] == 10


def _main(command: str):
    return importlib.import_module(f"suspjax.{command}").main


@pytest.mark.parametrize("path,value,key,allowed", BAD, ids=[b[2] for b in BAD])
def test_entry_points_exit_2_naming_the_key(path, value, key, allowed, tmp_path, capsys):
    """Both ``python -m suspjax.simulate`` and ``... tune`` (their ``main``, in-process:
    the return value is the exit status) answer with 2 and one line naming the key."""
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump(_with(path, value), sort_keys=False))
    commands = ("tune",) if path[0] == "tuning" else ("simulate", "tune")
    for command in commands:
        code = _main(command)([str(config), "--out", str(tmp_path / command)])
        err = capsys.readouterr().err.strip()
        assert code == 2, (command, err)
        assert len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert err.startswith(f"config error: {key}:"), err
        assert allowed in err, err
        assert not (tmp_path / command / "metrics.json").exists()


def test_entry_points_exit_2_on_a_params_file_that_does_not_fit(tmp_path, capsys):
    """A params.json entry refused when the controller is built (here a fuzzy entry saved
    without a preview, loaded into one with): exit 2 and one line naming the key, from
    both entry points, before anything is written."""
    from suspjax.controllers import fuzzy
    from suspjax.params_file import to_json

    saved = {"flc": {"type": "fuzzy", "params": to_json(fuzzy.thesis_params("thesis"))}}
    (tmp_path / "params.json").write_text(json.dumps(saved))
    cfg = {
        "model": {"type": "front_axle"},
        "simulation": {"duration": 0.1},
        "scenarios": [{"name": "s", "road": {"type": "step", "start": 0.02}}],
        "controllers": [
            {
                "name": "flc",
                "type": "fuzzy",
                "preview": {"horizon": 0.02, "step": 0.01},
                "params_from": {"file": "params.json"},  # beside the config
            }
        ],
    }
    config = tmp_path / "cfg.yaml"
    config.write_text(yaml.safe_dump(cfg, sort_keys=False))
    for command in ("simulate", "tune"):
        code = _main(command)([str(config), "--out", str(tmp_path / command)])
        err = capsys.readouterr().err.strip()
        assert code == 2, (command, err)
        assert len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert err.startswith("config error: controllers[0].params_from:"), err
        assert "this controller's has ['base', 'gains']" in err, err
        assert not (tmp_path / command / "config.json").exists()


def test_out_folder_that_cannot_be_written_is_refused(tmp_path, capsys):
    config = tmp_path / "good.yaml"
    config.write_text(yaml.safe_dump(BASE, sort_keys=False))
    a_file = tmp_path / "taken"
    a_file.write_text("")
    for out, allowed in ((a_file, "is a file"), (a_file / "sub", "cannot be written")):
        for command in ("simulate", "tune"):
            code = _main(command)([str(config), "--out", str(out)])
            err = capsys.readouterr().err.strip()
            assert code == 2 and len(err.splitlines()) == 1, err
            assert err.startswith(f"config error: --out: got '{out}';") and allowed in err, err


@pytest.mark.parametrize(
    "text,allowed",
    [(None, "cannot be read"), ("model: [unclosed\n", "not valid YAML"), ("- 1\n- 2\n", "mapping")],
)
def test_unreadable_or_malformed_file_exits_2(tmp_path, capsys, text, allowed):
    config = tmp_path / "c.yaml"
    if text is not None:
        config.write_text(text)
    code = _main("simulate")([str(config), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and allowed in err, err


def test_duplicate_names_refused():
    cfg = _with(("controllers",), [{"name": "a", "type": "passive"}] * 2)
    with pytest.raises(ConfigError, match=r"controllers\[1\]\.name"):
        load_config(cfg)


def test_defaults_filled_in():
    cfg = load_config(BASE)
    assert cfg["simulation"]["dt"] == 1e-3
    assert cfg["model"]["params"]["sprung_mass"] is None
    assert cfg["scenarios"][1]["road"]["rise_time"] == 0.0


def test_quarter_car_refuses_one_sided_roads_and_faults():
    qc = yaml.safe_load((ROOT / "configs" / "quarter_car.yaml").read_text())
    qc["scenarios"][0]["road"] = {"type": "step", "side": "left"}
    with pytest.raises(ConfigError, match=r"scenarios\[0\]\.road\.side"):
        load_config(qc)


def test_yaml_is_loaded_safely(tmp_path):
    path = tmp_path / "evil.yaml"
    path.write_text("model: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(path)


def test_docs_config_is_generated_from_schema():
    committed = (ROOT / "docs" / "CONFIG.md").read_text()
    assert committed == config_markdown(), "regenerate: python -m suspjax.docs"


@pytest.mark.parametrize(
    "text,key",
    [
        ("model: {type: front_axle, mass: 3}\n", "model.mass"),
        ("simulation: {dt: -0.001}\nscenarios: []\ncontrollers: []\n", "simulation.dt"),
    ],
)
def test_cli_exit_status_2_and_one_line(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "suspjax.simulate", str(path), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in proc.stderr


def test_atomic_writes_leave_no_temporaries_and_normal_permissions(tmp_path):
    import os
    import stat

    from suspjax.io import write_atomic, write_json

    path = write_atomic(tmp_path / "a.txt", "first")
    write_atomic(path, "second")
    assert path.read_text() == "second"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    with pytest.raises(ValueError, match="non-finite"):
        write_json(tmp_path / "b.json", {"x": float("nan")})
    assert not (tmp_path / "b.json").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_stale_temporaries_of_a_killed_run_are_removed(tmp_path):
    """What a run killed between write_atomic's write and rename leaves (its hidden
    ``.NAME.XXXX.tmp``) is removed when the next run prepares the folder; other files stay."""
    from suspjax._cli import prepare_out_dir

    (tmp_path / "checkpoints").mkdir()
    stale = [tmp_path / ".controller.fis.hl_l3k3s.tmp", tmp_path / "checkpoints" / ".a.ckpt.x1.tmp"]
    kept = [tmp_path / "notes.tmp", tmp_path / "metrics.json", tmp_path / ".hidden"]
    for p in stale + kept:
        p.write_text("x")
    prepare_out_dir(tmp_path)
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in kept)
