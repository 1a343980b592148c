"""The YAML config schema of ``suspjax.simulate`` (and the parts ``suspjax.tune`` shares).

Everything a config may hold is declared here once; :func:`load_config` validates a
file against it and :func:`config_markdown` writes ``docs/CONFIG.md`` from it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from suspjax.models.front_axle import FrontAxleParams
from suspjax.models.quarter_car import QuarterCarParams
from suspjax.schema import REQUIRED, ConfigError, Key, ListOf, Section, Variant, markdown, validate

MODEL_TYPES = ("front_axle", "quarter_car")
SIDES = ("both", "left", "right")
FAULTS = ("none", "dead_left", "dead_right", "single_left", "single_right")

_PARAM_UNITS = {
    "mass": "kg",
    "inertia": "kg·m²",
    "stiffness": "N/m",
    "damping": "N·s/m",
    "half_track": "m",
    "force_limit": "N",
    "time_constant": "s",
    "smoothing": "N",
}


def _unit(field_name: str) -> str:
    for fragment, unit in _PARAM_UNITS.items():
        if fragment in field_name:
            return unit
    return ""


def _check_model(out: dict, path: str) -> None:
    allowed = {f.name for f in dataclasses.fields(_PARAMS[out["type"]])}
    for name, value in out["params"].items():
        if value is not None and name not in allowed:
            raise ConfigError(
                f"{path}.params.{name}",
                value,
                f"not a parameter of the {out['type']} model; allowed: "
                + ", ".join(sorted(allowed)),
            )
    if out["type"] == "quarter_car" and out["linear"]:
        raise ConfigError(f"{path}.linear", True, "the quarter car is linear already; use false")


_PARAMS = {"front_axle": FrontAxleParams, "quarter_car": QuarterCarParams}
_all_params = {f.name: f for cls in _PARAMS.values() for f in dataclasses.fields(cls)}


def _param_doc(name: str) -> str:
    seeds = [
        f"{label} {f.default:g}"
        for label, cls in (("front axle", FrontAxleParams), ("quarter car", QuarterCarParams))
        for f in dataclasses.fields(cls)
        if f.name == name
    ]
    return "null = seed value: " + ", ".join(seeds)


MODEL = Section(
    "model",
    (
        Key("type", "str", "front_axle", choices=MODEL_TYPES, doc="vehicle model (SPEC §3)"),
        Key("linear", "bool", False, doc="small-angle front axle (sin φ = φ, cos φ = 1)"),
        Key("tire_liftoff", "bool", False, doc="let tires leave the ground (smoothed)"),
        Key(
            "force_limit",
            "str",
            None,
            nullable=True,
            choices=("clip", "smooth"),
            doc="actuator force limit mode; the limit value is params.force_limit",
        ),
        Key(
            "actuator_lag",
            "bool",
            False,
            doc="first-order actuator lag, τ = params.actuator_time_constant",
        ),
        Section(
            "params",
            tuple(
                Key(
                    name,
                    "float",
                    default=None,
                    nullable=True,
                    unit=_unit(name),
                    minimum=0.0,
                    exclusive_minimum=True,
                    doc=_param_doc(name),
                )
                for name in _all_params
            ),
            doc="Vehicle parameters; any left out keep the seed document's value.",
        ),
    ),
    doc="The vehicle.",
    check=_check_model,
)

SIMULATION = Section(
    "simulation",
    (
        Key(
            "dt",
            "float",
            1e-3,
            unit="s",
            minimum=0.0,
            exclusive_minimum=True,
            maximum=0.1,
            doc="RK4 step; control held over each step",
        ),
        Key(
            "duration",
            "float",
            5.0,
            unit="s",
            minimum=0.0,
            exclusive_minimum=True,
            maximum=3600.0,
            doc="simulated time per road",
        ),
        Key("dtype", "str", "float32", choices=("float32", "float64"), doc="floating-point type"),
        Key(
            "travel_limit",
            "float",
            0.1,
            unit="m",
            minimum=0.0,
            exclusive_minimum=True,
            doc="suspension travel limit for time_over_travel_limit",
        ),
        Key(
            "metrics_skip",
            "float",
            0.0,
            unit="s",
            minimum=0.0,
            doc="leading time excluded from the metrics (warm-up)",
        ),
    ),
    doc="Integration and scoring.",
)

_side = Key("side", "str", "both", choices=SIDES, doc="which wheel(s) see the road")
_pos = dict(minimum=0.0, exclusive_minimum=True)

ROAD = Variant(
    "road",
    {
        "step": Section(
            "step",
            (
                Key("height", "float", 0.05, unit="m", doc="step height"),
                Key("start", "float", 0.5, unit="s", minimum=0.0, doc="time of the step"),
                Key(
                    "rise_time",
                    "float",
                    0.0,
                    unit="s",
                    minimum=0.0,
                    doc="raised-cosine ramp; 0 = ideal",
                ),
                _side,
            ),
            doc="A step (one-sided with side: left/right).",
        ),
        "double_step": Section(
            "double_step",
            (
                Key("height", "float", 0.05, unit="m", doc="first step height"),
                Key("start", "float", 0.5, unit="s", minimum=0.0, doc="time of the first step"),
                Key(
                    "second_start",
                    "float",
                    2.5,
                    unit="s",
                    minimum=0.0,
                    doc="time of the second step",
                ),
                Key(
                    "second_height",
                    "float",
                    None,
                    nullable=True,
                    unit="m",
                    doc="second step height (null: same as height); cumulative",
                ),
                Key("rise_time", "float", 0.0, unit="s", minimum=0.0, doc="ramp of each step"),
                _side,
            ),
            doc="The thesis's two consecutive step inputs.",
        ),
        "obstacle": Section(
            "obstacle",
            (
                Key("height", "float", 0.035, unit="m", doc="obstacle height (paper 001)"),
                Key("start", "float", 1.0, unit="s", minimum=0.0, doc="time the obstacle is met"),
                Key("speed", "float", 20.0, unit="m/s", **_pos, doc="vehicle speed (72 km/h)"),
                Key(
                    "ramp_length",
                    "float",
                    0.5,
                    unit="m",
                    minimum=0.0,
                    doc="raised-cosine ramp length (not given by the paper); 0 = ideal step",
                ),
                _side,
            ),
            doc="Paper 001's obstacle: the road rises by h and stays raised.",
        ),
        "bump": Section(
            "bump",
            (
                Key("height", "float", 0.05, unit="m", doc="bump height"),
                Key("length", "float", 1.0, unit="m", **_pos, doc="bump length"),
                Key("speed", "float", 10.0, unit="m/s", **_pos, doc="vehicle speed"),
                Key("start", "float", 0.5, unit="s", minimum=0.0, doc="time the bump is met"),
                _side,
            ),
            doc="A half-cosine (1 − cos) bump.",
        ),
        "sine_sweep": Section(
            "sine_sweep",
            (
                Key("amplitude", "float", 0.01, unit="m", doc="road amplitude"),
                Key("f_start", "float", 0.5, unit="Hz", **_pos, doc="start frequency"),
                Key("f_end", "float", 20.0, unit="Hz", **_pos, doc="end frequency"),
                Key("start", "float", 0.0, unit="s", minimum=0.0, doc="sweep start"),
                Key(
                    "sweep_time",
                    "float",
                    None,
                    nullable=True,
                    unit="s",
                    **_pos,
                    doc="sweep duration (null: to the end of the run)",
                ),
                Key("method", "str", "log", choices=("linear", "log"), doc="frequency law"),
                _side,
            ),
            doc="A sine sweep (chirp) in road height.",
        ),
        "iso8608": Section(
            "iso8608",
            (
                Key("road_class", "str", "C", choices=tuple("ABCDEFGH"), doc="ISO 8608 class"),
                Key("speed", "float", 20.0, unit="m/s", **_pos, doc="vehicle speed"),
                Key(
                    "seed",
                    "int",
                    0,
                    minimum=0,
                    doc="random seed (roads are deterministic per seed)",
                ),
                Key(
                    "n_roads", "int", 1, minimum=1, maximum=100000, doc="roads drawn from the seed"
                ),
                Key(
                    "tracks",
                    "str",
                    "correlated",
                    choices=("identical", "independent", "correlated"),
                    doc="left/right tracks (front axle)",
                ),
                Key(
                    "correlation",
                    "float",
                    0.5,
                    minimum=0.0,
                    maximum=1.0,
                    doc="left/right correlation coefficient ρ, tracks: correlated (coherence ρ²)",
                ),
                Key("fade_in", "float", 0.5, unit="s", minimum=0.0, doc="smooth start of the road"),
            ),
            doc="Random roads after ISO 8608 (SPEC §4).",
        ),
    },
    doc="road profile",
)

SCENARIO = Section(
    "scenario",
    (
        Key("name", "str", doc="scenario name (metrics.json key)"),
        ROAD,
    ),
    doc="A named road case.",
)

_fault = Key(
    "fault",
    "str",
    "none",
    choices=FAULTS,
    doc="thesis §6.4–6.5: one controller dead, or one controller (fed by one wheel) "
    "driving both actuators",
)
_name = Key("name", "str", doc="controller name (metrics.json key)")

CONTROLLER = Variant(
    "controller",
    {
        "passive": Section("passive", (_name, _fault), doc="u = 0"),
        "skyhook": Section(
            "skyhook",
            (
                _name,
                Key("sky_damping", "float", 2000.0, unit="N·s/m", minimum=0.0, doc="c_sky"),
                _fault,
            ),
            doc="u = −c_sky ż_s per corner",
        ),
        "fuzzy": Section(
            "fuzzy",
            (
                _name,
                Key(
                    "preset",
                    "str",
                    "thesis",
                    choices=("thesis", "thesis_antisymmetric"),
                    doc="rule table: as printed, or the antisymmetric variant",
                ),
                Key(
                    "inputs",
                    "list[str]",
                    ("susp_deflection", "susp_velocity"),
                    doc="observations fed to the two inputs (see docs/OBSERVATIONS)",
                ),
                Key(
                    "output_gain",
                    "float",
                    None,
                    nullable=True,
                    doc="output gain G (null: the preset's 100)",
                ),
                Key(
                    "input_scaling",
                    "list[float]",
                    None,
                    nullable=True,
                    doc="multipliers of the raw inputs (null: 1)",
                ),
                Key("saturate_inputs", "bool", True, doc="clip inputs to the universes"),
                _fault,
            ),
            doc="The thesis's Gaussian fuzzy controller, one per wheel (SPEC §5.2).",
        ),
        "fuzzy_pd": Section(
            "fuzzy_pd",
            (
                _name,
                Key("psf", "float", None, nullable=True, **_pos, doc="proportional scaling factor"),
                Key("dsf", "float", None, nullable=True, **_pos, doc="derivative scaling factor"),
                Key(
                    "kp_min", "float", None, nullable=True, minimum=0.0, unit="N/m", doc="K_P range"
                ),
                Key(
                    "kp_max", "float", None, nullable=True, minimum=0.0, unit="N/m", doc="K_P range"
                ),
                Key(
                    "kd_min",
                    "float",
                    None,
                    nullable=True,
                    minimum=0.0,
                    unit="N·s/m",
                    doc="K_D range",
                ),
                Key(
                    "kd_max",
                    "float",
                    None,
                    nullable=True,
                    minimum=0.0,
                    unit="N·s/m",
                    doc="K_D range",
                ),
                Key(
                    "force_limit",
                    "float",
                    None,
                    nullable=True,
                    **_pos,
                    unit="N",
                    doc="force clip (null: paper's 500 N)",
                ),
                _fault,
            ),
            doc="Paper 001's fuzzy PD (SPEC §5.3); null keeps suspjax's documented default.",
        ),
        "lqr": Section(
            "lqr",
            (
                _name,
                Key(
                    "weights",
                    "str",
                    "thesis",
                    choices=("thesis", "physical", "user", "printed_gain"),
                    doc="thesis: Q = 2·I, R = I; physical: output weights below; "
                    "user: q_diag/r_diag; "
                    "printed_gain: the thesis's printed K (caveat in docs)",
                ),
                Key(
                    "body_acc",
                    "float",
                    None,
                    nullable=True,
                    **_pos,
                    unit="m/s²",
                    doc="physical: acceptable RMS body acceleration",
                ),
                Key(
                    "susp_travel",
                    "float",
                    None,
                    nullable=True,
                    **_pos,
                    unit="m",
                    doc="physical: acceptable RMS suspension travel",
                ),
                Key(
                    "tire_deflection",
                    "float",
                    None,
                    nullable=True,
                    **_pos,
                    unit="m",
                    doc="physical: acceptable RMS tire deflection",
                ),
                Key(
                    "force",
                    "float",
                    None,
                    nullable=True,
                    **_pos,
                    unit="N",
                    doc="physical: acceptable RMS force",
                ),
                Key("q_diag", "list[float]", None, nullable=True, doc="user: diagonal of Q"),
                Key("r_diag", "list[float]", None, nullable=True, doc="user: diagonal of R"),
                _fault,
            ),
            doc="LQR on the linearised model (SPEC §5.4).",
        ),
    },
    doc="controller",
)

SIMULATE_SCHEMA = Section(
    "config",
    (
        MODEL,
        SIMULATION,
        ListOf("scenarios", SCENARIO, doc="road cases; every controller runs on every scenario"),
        ListOf("controllers", CONTROLLER, doc="controllers compared on the same roads"),
        Key("figures", "bool", True, doc="write one PNG per scenario"),
    ),
    doc="Config of `python -m suspjax.simulate CONFIG`.",
)


TUNE_ITEM = Section(
    "tune",
    (
        Key("controller", "str", doc="name of the controllers[] entry to tune (its seed)"),
        Key(
            "name",
            "str",
            None,
            nullable=True,
            doc="name of the tuned controller (null: <controller>_tuned)",
        ),
        Key(
            "free",
            "list[str]",
            None,
            nullable=True,
            doc="parameter groups to tune (null: all of the family's); fuzzy: centres, widths, "
            "rule_outputs, output_gain, input_scaling; passive: spring_stiffness, damping; "
            "skyhook: sky_damping, spring_stiffness, damping; lqr: weights; "
            "fuzzy_pd: scaling, gain_ranges",
        ),
    ),
    doc="One controller to tune.",
)

TUNING = Section(
    "tuning",
    (
        ListOf(
            "tune",
            TUNE_ITEM,
            default=(),
            min_items=0,
            doc="controllers to tune, each from its configured seed",
        ),
        Key("seed", "int", 0, minimum=0, doc="seed of the training roads"),
        Key("checkpoint_every", "int", 10, minimum=1, doc="steps between checkpoints"),
        Section(
            "train_roads",
            (
                Key("road_class", "str", "C", choices=tuple("ABCDEFGH"), doc="ISO 8608 class"),
                Key("speed", "float", 20.0, unit="m/s", **_pos, doc="vehicle speed"),
                Key(
                    "tracks",
                    "str",
                    "correlated",
                    choices=("identical", "independent", "correlated"),
                    doc="left/right tracks",
                ),
                Key(
                    "correlation",
                    "float",
                    0.5,
                    minimum=0.0,
                    maximum=1.0,
                    doc="track correlation coefficient ρ",
                ),
                Key(
                    "duration",
                    "float",
                    3.0,
                    unit="s",
                    **_pos,
                    maximum=600.0,
                    doc="length of each training road",
                ),
                Key("batch", "int", 8, minimum=1, maximum=100000, doc="roads per step, resampled"),
                Key("fade_in", "float", 0.5, unit="s", minimum=0.0, doc="smooth road start"),
            ),
            doc="Training roads: random ISO 8608 roads, a fresh batch each step.",
        ),
        Section(
            "optimiser",
            (
                Key(
                    "name",
                    "str",
                    "adam",
                    choices=("adam", "adamw", "sgd", "lion"),
                    doc="optax optimiser",
                ),
                Key("learning_rate", "float", 0.05, **_pos, doc="(peak) learning rate"),
                Key(
                    "schedule",
                    "str",
                    "constant",
                    choices=("constant", "cosine", "exponential"),
                    doc="learning-rate schedule over the steps",
                ),
                Key("clip_norm", "float", 1.0, **_pos, doc="global gradient-norm clip"),
                Key("steps", "int", 150, minimum=1, maximum=1000000, doc="maximum steps"),
                Key("patience", "int", 40, minimum=1, doc="plateau: steps without improvement"),
                Key(
                    "min_delta",
                    "float",
                    1e-3,
                    minimum=0.0,
                    doc="plateau: relative improvement that counts",
                ),
            ),
            doc="The optax loop.",
        ),
        Section(
            "cost",
            (
                Key("ride", "float", 1.0, minimum=0.0, doc="weight of Wk RMS body acceleration"),
                Key(
                    "handling",
                    "float",
                    1.0,
                    minimum=0.0,
                    doc="weight of RMS dynamic tire load ratio",
                ),
                Key("travel", "float", 0.5, minimum=0.0, doc="weight of RMS suspension travel"),
                Key("effort", "float", 0.1, minimum=0.0, doc="weight of RMS force / force_scale"),
                Key(
                    "travel_penalty",
                    "float",
                    10.0,
                    minimum=0.0,
                    doc="weight of the travel-limit penalty",
                ),
                Key(
                    "force_penalty",
                    "float",
                    10.0,
                    minimum=0.0,
                    doc="weight of the force-limit penalty",
                ),
                Key(
                    "travel_limit",
                    "float",
                    0.1,
                    unit="m",
                    **_pos,
                    doc="travel limit of the penalty",
                ),
                Key(
                    "force_limit",
                    "float",
                    3000.0,
                    unit="N",
                    **_pos,
                    doc="force limit of the penalty",
                ),
                Key("force_scale", "float", 1000.0, unit="N", **_pos, doc="normaliser of effort"),
                Key(
                    "skip", "float", 0.5, unit="s", minimum=0.0, doc="warm-up left out of the cost"
                ),
            ),
            doc="The cost (suspjax/cost.py): terms normalised by the seed passive suspension.",
        ),
    ),
    doc="Tuning (python -m suspjax.tune).",
)

TUNE_SCHEMA = Section(
    "config",
    SIMULATE_SCHEMA.keys + (TUNING,),
    doc="Config of `python -m suspjax.simulate CONFIG` and `python -m suspjax.tune CONFIG` "
    "(simulate ignores the tuning section).",
)


def _check_tuning(cfg: dict) -> None:
    from suspjax.parameterise import FAMILY_GROUPS

    by_name = {c["name"]: c for c in cfg["controllers"]}
    names = set(by_name)
    for i, item in enumerate(cfg["tuning"]["tune"]):
        path = f"tuning.tune[{i}]"
        if item["controller"] not in by_name:
            raise ConfigError(
                f"{path}.controller",
                item["controller"],
                "allowed: one of the controllers' names " + str(sorted(by_name)),
            )
        spec = by_name[item["controller"]]
        groups = FAMILY_GROUPS.get(spec["type"])
        if spec.get("fault", "none") != "none":
            raise ConfigError(
                f"{path}.controller",
                item["controller"],
                "tune the healthy controller; faults are evaluated, not tuned",
            )
        if spec["type"] == "lqr" and spec["weights"] == "printed_gain":
            raise ConfigError(
                f"{path}.controller",
                item["controller"],
                "the printed thesis gain has no weights to tune; use "
                "weights: thesis, physical or user",
            )
        if item["free"] is not None:
            for j, g in enumerate(item["free"]):
                if g not in groups:
                    raise ConfigError(
                        f"{path}.free[{j}]", g, f"allowed for {spec['type']}: {', '.join(groups)}"
                    )
        tuned = item["name"] or f"{item['controller']}_tuned"
        if tuned in names:
            raise ConfigError(f"{path}.name", tuned, "must differ from every controller name")
        names.add(tuned)


def _check_faults(cfg: dict) -> None:
    if cfg["model"]["type"] == "quarter_car":
        for i, c in enumerate(cfg["controllers"]):
            if c.get("fault", "none") != "none":
                raise ConfigError(
                    f"controllers[{i}].fault",
                    c["fault"],
                    "faults need two corners; the quarter car allows only 'none'",
                )
            if c["type"] == "lqr" and c["weights"] == "printed_gain":
                raise ConfigError(
                    f"controllers[{i}].weights",
                    c["weights"],
                    "the printed thesis gain is for the front axle only",
                )
        for i, s in enumerate(cfg["scenarios"]):
            side = s["road"].get("side", "both")
            if side != "both":
                raise ConfigError(
                    f"scenarios[{i}].road.side", side, "the quarter car has one wheel: 'both'"
                )


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file safely (no object construction from tags)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError("<file>", str(path), f"cannot be read ({err.strerror})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError("<file>", str(path), f"is not valid YAML: {err}") from None


def load_config(path_or_data: str | Path | dict) -> dict:
    """Read and validate a config (a path or already-parsed data); defaults filled in.

    One schema serves ``simulate`` and ``tune`` (a config file can be used by both).
    """
    data = path_or_data if isinstance(path_or_data, dict) else read_yaml(path_or_data)
    cfg = validate(TUNE_SCHEMA, data)
    _check_faults(cfg)
    _check_tuning(cfg)
    return cfg


def config_markdown() -> str:
    """docs/CONFIG.md, generated from the schema."""
    return markdown(TUNE_SCHEMA, "suspjax config reference (generated from suspjax/config.py)")


__all__ = ["REQUIRED", "TUNE_SCHEMA", "ConfigError", "config_markdown", "load_config"]
