"""``params_from``: a controller's parameters read back from a ``params.json`` that
``python -m suspjax.tune`` wrote (suspjax/params_file.py), and every way a file that does
not fit is refused by name. (The CLI's tune from a loaded seed: tests/test_cli.py.)"""

from __future__ import annotations

import copy
import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from suspjax.build import build_all
from suspjax.config import load_config
from suspjax.params_file import file_digest, params_like, to_json
from suspjax.schema import ConfigError
from suspjax.tune import _params_json

#: One controller of every type, two of them with a preview window; no simulation runs.
BASE = {
    "model": {"type": "front_axle"},
    "simulation": {"dt": 0.001, "duration": 0.1},
    "scenarios": [{"name": "step", "road": {"type": "step", "height": 0.05, "start": 0.02}}],
    "controllers": [
        {"name": "passive", "type": "passive"},
        {"name": "sky", "type": "skyhook", "sky_damping": 1500.0},
        {"name": "flc", "type": "fuzzy"},
        {"name": "flc_preview", "type": "fuzzy", "preview": {"horizon": 0.03, "step": 0.01}},
        {"name": "fpd", "type": "fuzzy_pd"},
        {"name": "lqr", "type": "lqr", "weights": "thesis"},
    ],
}
NAMES = [c["name"] for c in BASE["controllers"]]


def _perturbed(built):
    """Parameters unlike any preset's (every leaf scaled by its own factor > 1: centres
    keep their order, widths stay > 0), so that a loaded value cannot be a default."""
    leaves, tree = jax.tree_util.tree_flatten(built.params)
    factors = [1.0 + 0.01 * (i + 1) * (1 + np.arange(np.size(x))) for i, x in enumerate(leaves)]
    return jax.tree_util.tree_unflatten(
        tree,
        [
            jnp.asarray(x) * jnp.reshape(f, np.shape(x))
            for x, f in zip(leaves, factors, strict=True)
        ],
    )


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A params.json of BASE's controllers with perturbed parameters and, for the passive
    suspension, changed spring and damper rates (as a tuned passive's entry has)."""
    folder = tmp_path_factory.mktemp("params")
    model, vehicle, _, built = build_all(load_config(copy.deepcopy(BASE)))
    changed = [b._replace(params=_perturbed(b)) for b in built]
    stiffer = dataclasses.replace(vehicle, spring_stiffness_left=17000.0, damping_right=1234.5)
    changed[0] = changed[0]._replace(vehicle=stiffer)
    changed[1] = changed[1]._replace(vehicle=dataclasses.replace(vehicle, damping_left=900.0))
    (folder / "params.json").write_text(json.dumps(_params_json(changed, {}, vehicle)))
    return folder / "params.json", {b.name: b for b in changed}, vehicle


def _loading(file, **extra) -> dict:
    """BASE with every entry loaded from ``file`` (its parameter keys left at defaults)."""
    cfg = copy.deepcopy(BASE)
    for spec in cfg["controllers"]:
        spec.pop("sky_damping", None)
        spec["params_from"] = {"file": str(file), **extra}
    return cfg


def test_every_type_loads_the_saved_values_exactly(saved):
    file, want, vehicle = saved
    cfg = load_config(_loading(file))
    _, _, _, built = build_all(cfg)
    for b in built:
        got, expected = (
            jax.tree_util.tree_leaves(b.params),
            jax.tree_util.tree_leaves(want[b.name].params),
        )
        assert jax.tree_util.tree_structure(b.params) == jax.tree_util.tree_structure(
            want[b.name].params
        ), b.name
        for g, e in zip(got, expected, strict=True):
            np.testing.assert_array_equal(np.asarray(g), np.asarray(e), err_msg=b.name)
        # And the config records which file, which entry, and the file's digest.
        assert b.spec["params_from"] == {
            "file": str(file.resolve()),
            "controller": b.name,
            "sha256": file_digest(file.read_bytes()),
        }
    passive, sky = built[0], built[1]
    assert float(passive.vehicle.spring_stiffness_left) == 17000.0
    assert float(passive.vehicle.damping_right) == 1234.5
    # The rates the file does not change come from this config's vehicle.
    assert float(passive.vehicle.spring_stiffness_right) == float(vehicle.spring_stiffness_right)
    assert float(sky.vehicle.damping_left) == 900.0
    assert float(sky.vehicle.damping_right) == float(vehicle.damping_right)
    assert all(b.vehicle is None for b in built[2:])
    # Leaves typed as the configured ones are (a Python float, a weakly typed scalar), so a
    # loaded entry runs the configured entry's compiled program.
    _, _, _, configured = build_all(load_config(copy.deepcopy(BASE)))
    assert sky.params.sky_damping.weak_type == configured[1].params.sky_damping.weak_type
    assert type(built[4].params.psf) is type(configured[4].params.psf) is float


def test_an_entry_of_another_name_and_a_relative_path(saved, tmp_path, monkeypatch):
    file, want, _ = saved
    # Relative to the config file's folder...
    folder = tmp_path / "configs"
    folder.mkdir()
    data = copy.deepcopy(BASE)
    data["controllers"] = [
        {
            "name": "mine",
            "type": "fuzzy",
            "params_from": {"file": "../p/params.json", "controller": "flc"},
        }
    ]
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "params.json").write_bytes(file.read_bytes())
    (folder / "cfg.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.chdir(folder.parent.parent)  # not where the config is
    cfg = load_config(folder / "cfg.yaml")
    assert cfg["controllers"][0]["params_from"]["file"] == str(tmp_path / "p" / "params.json")
    _, _, _, (mine,) = build_all(cfg)
    np.testing.assert_array_equal(
        np.asarray(mine.params.rule_outputs), np.asarray(want["flc"].params.rule_outputs)
    )
    # ... and to the working directory for parsed data.
    monkeypatch.chdir(tmp_path / "p")
    data["controllers"][0]["params_from"]["file"] = "params.json"
    loaded = load_config(data)["controllers"][0]["params_from"]
    assert loaded["file"] == str(tmp_path / "p" / "params.json")


def _refused(cfg, key: str, fragment: str):
    with pytest.raises(ConfigError) as info:
        build_all(load_config(cfg))
    assert info.value.path == key, info.value
    assert fragment in str(info.value), info.value
    return info.value


def _one(spec: dict) -> dict:
    cfg = copy.deepcopy(BASE)
    cfg["controllers"] = [spec]
    return cfg


def test_files_that_cannot_be_used_are_refused_by_name(saved, tmp_path):
    file, _, _ = saved
    pf = "controllers[0].params_from"
    _refused(
        _one({"name": "flc", "type": "fuzzy", "params_from": {"file": str(tmp_path / "x")}}),
        f"{pf}.file",
        "cannot be read",
    )
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    _refused(
        _one({"name": "flc", "type": "fuzzy", "params_from": {"file": str(bad)}}),
        f"{pf}.file",
        "is not valid JSON",
    )
    bad.write_text("[1, 2]")
    _refused(
        _one({"name": "flc", "type": "fuzzy", "params_from": {"file": str(bad)}}),
        f"{pf}.file",
        "is not a params.json",
    )
    err = _refused(
        _one({"name": "other", "type": "fuzzy", "params_from": {"file": str(file)}}),
        f"{pf}.controller",
        "no such controller",
    )
    assert all(name in str(err) for name in NAMES)  # what the file has, listed
    _refused(
        _one(
            {"name": "x", "type": "fuzzy", "params_from": {"file": str(file), "controller": "lqr"}}
        ),
        f"{pf}.controller",
        "is a lqr controller",
    )
    _refused(
        _one(
            {"name": "flc", "type": "fuzzy", "params_from": {"file": str(file), "sha256": "0" * 64}}
        ),
        f"{pf}.sha256",
        file_digest(file.read_bytes()),
    )
    _refused(
        _one({"name": "flc", "type": "fuzzy", "params_from": {"controller": "flc"}}),
        f"{pf}.controller",
        "needs params_from.file",
    )
    _refused(
        _one(
            {
                "name": "flc",
                "type": "fuzzy",
                "output_gain": 50.0,
                "params_from": {"file": str(file)},
            }
        ),
        "controllers[0].output_gain",
        "leave output_gain out",
    )
    # ... and so is one with a default that the file would override
    _refused(
        _one(
            {
                "name": "sky",
                "type": "skyhook",
                "sky_damping": 9999.0,
                "params_from": {"file": str(file)},
            }
        ),
        "controllers[0].sky_damping",
        "params_from replaces this entry's parameters",
    )
    _refused(
        _one(
            {
                "name": "flc",
                "type": "fuzzy",
                "preset": "thesis_antisymmetric",
                "params_from": {"file": str(file)},
            }
        ),
        "controllers[0].preset",
        "leave preset out",
    )
    _refused(
        _one({"name": "flc", "type": "fuzzy", "params_from": {"sha256": "ab"}}),
        f"{pf}.sha256",
        "needs params_from.file",
    )
    _refused(
        _one({"name": "flc", "type": "fuzzy", "params_from": {"file": "~no_such_user_x/p.json"}}),
        f"{pf}.file",
        "not a usable path",
    )
    bad.write_text(json.dumps({"flc": {"type": "fuzzy"}}))
    _refused(
        _one({"name": "flc", "type": "fuzzy", "params_from": {"file": str(bad)}}),
        f"{pf}.controller",
        "has no type or params",
    )
    # An LQR's gain from a file has no weights behind it: it can be scored, not tuned.
    cfg = _one({"name": "lqr", "type": "lqr", "params_from": {"file": str(file)}})
    cfg["tuning"] = {"tune": [{"controller": "lqr"}]}
    _refused(cfg, "tuning.tune[0].controller", "Riccati weights")


def test_an_entry_that_does_not_fit_the_controller_is_refused_by_name(saved, tmp_path):
    file, _, _ = saved
    pf = "controllers[0].params_from"
    # A fuzzy entry without a preview into one with, the other way round, and another
    # preview window (3 gains saved, 0.01-0.03 s ahead; 5 here).
    for preview, entry, fragment in (
        ({"horizon": 0.03, "step": 0.01}, "flc", "this controller's has ['base', 'gains']"),
        (None, "flc_preview", "'centres'"),
        (
            {"horizon": 0.05, "step": 0.01},
            "flc_preview",
            "params.gains has shape (3,); this controller's has (5,)",
        ),
    ):
        spec = {
            "name": "x",
            "type": "fuzzy",
            "preview": preview,
            "params_from": {"file": str(file), "controller": entry},
        }
        _refused(_one(spec), pf, fragment)
    saved_json = json.loads(file.read_text())
    # The saved file edited: (entry, its part, key, value, the key refused, a fragment).
    veh = "vehicle"
    for name, part, key, value, refused, fragment in (
        # an LQR gain of another shape (the quarter car's), a width of 0, disordered centres
        ("lqr", "params", "gain", [[1.0, 2.0, 3.0, 4.0]], pf, "params.gain has shape (1, 4)"),
        ("flc", "params", "widths", [[1.0, 0.0, 1.0, 1.0, 1.0], [1.0] * 5], pf, "a width <= 0"),
        (
            "flc",
            "params",
            "centres",
            [[0.0, -1.0, 1.0, 2.0, 3.0], [-5.0, -2.5, 0.0, 2.5, 5.0]],
            pf,
            "params.centres[0] is not strictly increasing",
        ),
        # JSON's NaN (json.dumps writes it unless told not to; suspjax's writer refuses it)
        ("flc", "params", "output_gain", float("nan"), pf, "not finite"),
        # values the config's keys could not hold, or the family's tuning cannot start from
        ("sky", "params", "sky_damping", -1.0, pf, "params.sky_damping is < 0"),
        ("fpd", "params", "kp_min", 20000.0, pf, "are not 0 <= kp_min <= kp_max"),
        ("fpd", "params", "psf", 0.0, pf, "params.psf is not > 0"),
        ("flc", "params", "output_gain", True, pf, "holds true, not a number"),
        ("sky", "params", "sky_damping", "1e3", pf, 'holds "1e3", not a number'),
        ("flc", "params", "rule_outputs", [[0.0] * 5] * 4 + [[0.0] * 4 + [None]], pf, "null"),
        ("flc", "params", "output_gain", 10**400, pf, "not an array of finite numbers"),
        # finite as a float64, not as the config's float32
        ("flc", "params", "output_gain", 1e39, pf, "not finite in float32"),
        # vehicle parameters: only a passive or skyhook entry's spring and damper rates,
        # > 0, and within the time step's reach (a 1e12 N/m spring needs dt ~ 1e-7 s)
        ("passive", veh, "sprung_mass", 500.0, pf, "allowed are this model's spring and damper"),
        ("passive", veh, "damping_left", 0.0, pf, "damping_left is not a finite number > 0"),
        ("passive", veh, "damping_left", 10**400, pf, "is not a finite number > 0"),
        ("flc", veh, "damping_left", 900.0, pf, "only a passive or skyhook entry"),
        ("passive", veh, None, [], pf, "is not a mapping of vehicle parameters"),
        ("passive", veh, "spring_stiffness_left", 1e12, f"{pf}.vehicle", "RK4 needs dt <="),
    ):
        edited = copy.deepcopy(saved_json)
        if part == veh:
            edited[name][veh] = value if key is None else {key: value}
        else:
            edited[name][part][key] = value
        path = tmp_path / "edited.json"
        path.write_text(json.dumps(edited))
        spec = {"name": name, "type": saved_json[name]["type"], "params_from": {"file": str(path)}}
        _refused(_one(spec), refused, fragment)


def test_params_like_round_trips_to_json():
    from suspjax.controllers import fuzzy

    params = fuzzy.thesis_params("thesis")
    data = json.loads(json.dumps(to_json(params)))
    data["rule_outputs"][1][2] = 12.5
    data["widths"][0][3] = 0.25
    back = params_like(params, data)
    assert to_json(back) == data != to_json(params)
    with pytest.raises(ValueError, match=r"params.rule_outputs has shape \(2,\)"):
        params_like(params, {**to_json(params), "rule_outputs": [1.0, 2.0]})
    with pytest.raises(ValueError, match='holds "big", not a number'):
        params_like(params, {**to_json(params), "output_gain": "big"})


def test_a_changed_file_is_noticed_by_resume_and_by_a_pinned_config(saved, tmp_path):
    """The loaded config records the file's SHA-256: ``config.json`` reruns only on that
    content, and ``--resume`` refuses a run whose file changed since its checkpoints."""
    from suspjax.io import write_json
    from suspjax.tune import _check_resumable

    file = tmp_path / "params.json"
    file.write_bytes(saved[0].read_bytes())
    cfg = load_config(_one({"name": "flc", "type": "fuzzy", "params_from": {"file": str(file)}}))
    write_json(tmp_path / "config.json", cfg)
    _check_resumable(cfg, tmp_path)  # unchanged: resumable
    again = load_config(tmp_path / "config.json")  # the run's record, as a config
    assert again["controllers"][0]["params_from"] == cfg["controllers"][0]["params_from"]
    edited = json.loads(file.read_text())
    edited["flc"]["params"]["output_gain"] = 99.0
    file.write_text(json.dumps(edited))
    with pytest.raises(ConfigError) as info:
        _check_resumable(
            load_config(_one({"name": "flc", "type": "fuzzy", "params_from": {"file": str(file)}})),
            tmp_path,
        )
    assert info.value.path == "controllers[0].params_from.sha256"
    with pytest.raises(ConfigError, match="it changed since it was pinned") as info:
        load_config(tmp_path / "config.json")
    assert info.value.path == "controllers[0].params_from.sha256"


@pytest.mark.parametrize("model_type", ["quarter_car", "full_car"])
def test_other_models_load_their_own_shapes_and_rates(model_type, tmp_path):
    """The quarter car's and the full car's LQR gains ((1, 4), (4, 16)) and rate names
    (``damping``, ``damping_front_left``, ...) round-trip; a gain of the other model's
    shape is refused."""
    cfg = {
        "model": {"type": model_type},
        "simulation": {"dt": 0.001, "duration": 0.1},
        "scenarios": [{"name": "step", "road": {"type": "step", "start": 0.02}}],
        "controllers": [
            {"name": "passive", "type": "passive"},
            {"name": "flc", "type": "fuzzy"},
            {"name": "lqr", "type": "lqr"},
        ],
    }
    _, vehicle, _, built = build_all(load_config(copy.deepcopy(cfg)))
    changed = [b._replace(params=_perturbed(b)) for b in built]
    rate = next(f.name for f in dataclasses.fields(vehicle) if f.name.startswith("damping"))
    changed[0] = changed[0]._replace(vehicle=dataclasses.replace(vehicle, **{rate: 777.0}))
    file = tmp_path / "params.json"
    file.write_text(json.dumps(_params_json(changed, {}, vehicle)))
    loading = copy.deepcopy(cfg)
    for spec in loading["controllers"]:
        spec["params_from"] = {"file": str(file)}
    _, _, _, loaded = build_all(load_config(loading))
    for got, want in zip(loaded, changed, strict=True):
        for g, e in zip(
            jax.tree_util.tree_leaves(got.params),
            jax.tree_util.tree_leaves(want.params),
            strict=True,
        ):
            np.testing.assert_array_equal(np.asarray(g), np.asarray(e), err_msg=got.name)
    assert float(getattr(loaded[0].vehicle, rate)) == 777.0
    n = 1 if model_type == "quarter_car" else 4
    assert np.shape(loaded[2].params.gain) == (n, 4 * n)
    other = json.loads(file.read_text())
    other["lqr"]["params"]["gain"] = np.zeros((2, 8)).tolist()  # the front axle's shape
    file.write_text(json.dumps(other))
    _refused(_one_of(loading, 2), "controllers[0].params_from", "params.gain has shape (2, 8)")


def _one_of(cfg: dict, i: int) -> dict:
    out = copy.deepcopy(cfg)
    out["controllers"] = [out["controllers"][i]]
    return out
