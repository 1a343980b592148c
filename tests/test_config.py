"""Config validation: bad values are refused naming the key path, the value and what is allowed."""

import copy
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
    node[last] = value
    return cfg


BAD = [
    (("model", "lineer"), True, "model.lineer", "did you mean 'linear'"),
    (("model", "params", "sprung_mas"), 500.0, "model.params.sprung_mas", "'sprung_mass'"),
    (("model", "params", "sprung_mass"), -575.0, "model.params.sprung_mass", "> 0"),
    (("model", "params", "sprung_mass"), "heavy", "model.params.sprung_mass", "a number"),
    (("model", "params", "tire_stiffness"), 1.0e5, "model.params.tire_stiffness", "front_axle"),
    (("model", "type"), "half_car", "model.type", "front_axle"),
    (("model", "linear"), "yes", "model.linear", "true or false"),
    (("simulation", "dt"), 0.0, "simulation.dt", "> 0"),
    (("simulation", "dt"), -1e-3, "simulation.dt", "> 0"),
    (("simulation", "duration"), float("nan"), "simulation.duration", "finite"),
    (("simulation", "dtype"), "float16", "simulation.dtype", "float32"),
    (("scenarios", 3, "road", "road_class"), "Z", "scenarios[3].road.road_class", "'A'"),
    (("scenarios", 0, "road", "type"), "stepp", "scenarios[0].road.type", "did you mean 'step'"),
    (("scenarios", 1, "road", "side"), "middle", "scenarios[1].road.side", "left"),
    (("scenarios", 0, "name"), 3, "scenarios[0].name", "str"),
    (("controllers", 1, "sky_damping"), -5.0, "controllers[1].sky_damping", ">= 0"),
    (("controllers", 0, "colour"), "red", "controllers[0].colour", "unknown key"),
    (("controllers",), [], "controllers", "at least 1"),
]


@pytest.mark.parametrize("path,value,key,allowed", BAD, ids=[b[2] for b in BAD])
def test_bad_value_names_key_value_and_allowed(path, value, key, allowed):
    with pytest.raises(ConfigError) as info:
        load_config(_with(path, value))
    message = str(info.value)
    assert info.value.path == key
    assert message.startswith(key + ":")
    assert allowed in message
    assert "\n" not in message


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
