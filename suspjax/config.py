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
from suspjax.models.full_car import FULL_CAR_CORNERS, FullCarParams
from suspjax.models.quarter_car import QuarterCarParams
from suspjax.schema import REQUIRED, ConfigError, Key, ListOf, Section, Variant, markdown, validate

MODEL_TYPES = ("front_axle", "quarter_car", "full_car")
SIDES = ("both", "left", "right")
#: Corner names per model type: the fault names' suffixes (dead_<corner>, single_<corner>).
CORNERS = {"quarter_car": ("",), "front_axle": ("left", "right"), "full_car": FULL_CAR_CORNERS}
FAULTS = ("none",) + tuple(
    f"{kind}_{corner}"
    for corners in (CORNERS["front_axle"], FULL_CAR_CORNERS)
    for kind in ("dead", "single")
    for corner in corners
)
#: Vehicle quantities robust tuning can spread (tuning.vehicle_distribution).
ROBUST_QUANTITIES = (
    "sprung_mass",
    "unsprung_mass",
    "spring_stiffness",
    "damping",
    "tire_stiffness",
)

_PARAM_UNITS = {
    "mass": "kg",
    "inertia": "kg·m²",
    "stiffness": "N/m",
    "damping": "N·s/m",
    "half_track": "m",
    "axle_distance": "m",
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


_PARAMS = {
    "front_axle": FrontAxleParams,
    "quarter_car": QuarterCarParams,
    "full_car": FullCarParams,
}
_all_params = {f.name: f for cls in _PARAMS.values() for f in dataclasses.fields(cls)}


def _param_doc(name: str) -> str:
    seeds = [
        f"{label} {f.default:g}"
        for label, cls in (
            ("front axle", FrontAxleParams),
            ("quarter car", QuarterCarParams),
            ("full car", FullCarParams),
        )
        for f in dataclasses.fields(cls)
        if f.name == name
    ]
    return "null = seed value: " + ", ".join(seeds)


MODEL = Section(
    "model",
    (
        Key("type", "str", "front_axle", choices=MODEL_TYPES, doc="vehicle model (SPEC §3)"),
        Key(
            "linear",
            "bool",
            False,
            doc="small-angle front axle or full car (sin φ = φ, cos φ = 1, the same for θ)",
        ),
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

_side = Key(
    "side",
    "str",
    "both",
    choices=SIDES,
    doc="which wheel(s) see the road (full car: left = both left wheels)",
)
_pos = dict(minimum=0.0, exclusive_minimum=True)


def _height(default: float, doc: str) -> Key:
    """A road's ``height`` key, m (either sign: a step or bump may go down)."""
    return Key("height", "float", default, unit="m", doc=doc)


def _time(name: str, default: float, doc: str) -> Key:
    """A road time key (a start, a ramp duration), s, >= 0."""
    return Key(name, "float", default, unit="s", minimum=0.0, doc=doc)


def _speed(default: float, doc: str) -> Key:
    """A road's vehicle ``speed`` key, m/s, > 0."""
    return Key("speed", "float", default, unit="m/s", **_pos, doc=doc)


#: Roads given in time carry a speed only for the full car's rear-wheel delay.
_rear_speed = _speed(
    20.0,
    "vehicle speed; only the full car uses it: its rear wheels meet the road "
    "wheelbase / speed after the front ones",
)

ROAD = Variant(
    "road",
    {
        "step": Section(
            "step",
            (
                _height(0.05, "step height"),
                _time("start", 0.5, "time of the step"),
                _time("rise_time", 0.0, "raised-cosine ramp; 0 = ideal"),
                _rear_speed,
                _side,
            ),
            doc="A step (one-sided with side: left/right).",
        ),
        "double_step": Section(
            "double_step",
            (
                _height(0.05, "first step height"),
                _time("start", 0.5, "time of the first step"),
                _time("second_start", 2.5, "time of the second step"),
                Key(
                    "second_height",
                    "float",
                    None,
                    nullable=True,
                    unit="m",
                    doc="second step height (null: same as height); cumulative",
                ),
                _time("rise_time", 0.0, "ramp of each step"),
                _rear_speed,
                _side,
            ),
            doc="The thesis's two consecutive step inputs.",
        ),
        "obstacle": Section(
            "obstacle",
            (
                _height(0.035, "obstacle height (paper 001)"),
                _time("start", 1.0, "time the obstacle is met"),
                _speed(20.0, "vehicle speed (72 km/h)"),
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
                _height(0.05, "bump height"),
                Key("length", "float", 1.0, unit="m", **_pos, doc="bump length"),
                _speed(10.0, "vehicle speed"),
                _time("start", 0.5, "time the bump is met"),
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
                _time("start", 0.0, "sweep start"),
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
                _rear_speed,
                _side,
            ),
            doc="A sine sweep (chirp) in road height.",
        ),
        "iso8608": Section(
            "iso8608",
            (
                Key("road_class", "str", "C", choices=tuple("ABCDEFGH"), doc="ISO 8608 class"),
                _speed(20.0, "vehicle speed"),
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
                    doc="left/right tracks (front axle, full car; the full car's rear wheels "
                    "run in the front wheels' tracks, wheelbase / speed later)",
                ),
                Key(
                    "correlation",
                    "float",
                    0.5,
                    minimum=0.0,
                    maximum=1.0,
                    doc="left/right correlation coefficient ρ, tracks: correlated (coherence ρ²)",
                ),
                _time("fade_in", 0.5, "smooth start of the road"),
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
    "driving every actuator; <corner> is left/right (front axle) or front_left, "
    "front_right, rear_left, rear_right (full car)",
)
_name = Key("name", "str", doc="controller name (metrics.json key)")
_preview = Section(
    "preview",
    (
        Key(
            "horizon",
            "float",
            0.0,
            unit="s",
            minimum=0.0,
            maximum=10.0,
            doc="look-ahead time of the road preview; 0 = no preview; a multiple of step",
        ),
        Key(
            "step",
            "float",
            0.01,
            unit="s",
            **_pos,
            doc="time between preview points; a multiple of simulation.dt / 2",
        ),
    ),
    doc="Road preview (docs/PREVIEW_ROBUST.md): the controller also sees the road "
    "height ahead, relative to the road under the wheel, and adds u = Σ_j g_j·w_j "
    "(gains g_j, N/m, start at 0, tuned as group `preview`).",
)

_params_from = Section(
    "params_from",
    (
        Key(
            "file",
            "str",
            None,
            nullable=True,
            doc="a params.json written by `python -m suspjax.tune`, relative to the config "
            "file's folder; its values replace this entry's parameters, whose keys then stay "
            "at their defaults (docs/TUNING.md); null = the parameters this entry configures",
        ),
        Key(
            "controller",
            "str",
            None,
            nullable=True,
            doc="the entry of the file to load (null: this controller's name)",
        ),
        Key(
            "sha256",
            "str",
            None,
            nullable=True,
            doc="pin the file's SHA-256 (null: any content; the loaded config records it)",
        ),
    ),
    doc="Start from saved parameters (docs/TUNING.md): a tuned controller, scored on other "
    "roads or tuned further. The entry's other keys still give its structure (inputs, "
    "preview, fault); the file's values replace its parameters (whose keys must stay at "
    "their defaults) and must fit that structure (same type, shapes and preview window).",
)

#: The entries of a ``controllers[i]`` spec that only set the parameters (the params pytree),
#: per type; every other entry (inputs, preview, fault, ...) shapes the pure functions.
PARAMETER_ENTRIES = {
    "passive": ("params_from",),
    "skyhook": ("sky_damping", "params_from"),
    "fuzzy": ("preset", "output_gain", "input_scaling", "params_from"),
    "fuzzy_pd": (
        "psf",
        "dsf",
        "kp_min",
        "kp_max",
        "kd_min",
        "kd_max",
        "force_limit",
        "params_from",
    ),
    "lqr": (
        "weights",
        "body_acc",
        "susp_travel",
        "tire_deflection",
        "force",
        "q_diag",
        "r_diag",
        "params_from",
    ),
}


CONTROLLER = Variant(
    "controller",
    {
        "passive": Section("passive", (_name, _fault, _preview, _params_from), doc="u = 0"),
        "skyhook": Section(
            "skyhook",
            (
                _name,
                Key("sky_damping", "float", 2000.0, unit="N·s/m", minimum=0.0, doc="c_sky"),
                _fault,
                _preview,
                _params_from,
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
                _preview,
                _params_from,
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
                _preview,
                _params_from,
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
                _preview,
                _params_from,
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
            "fuzzy_pd: scaling, gain_ranges; any controller with a preview: also preview",
        ),
        Key(
            "robust",
            "bool",
            False,
            doc="draw each training road's vehicle from tuning.vehicle_distribution "
            "(false: the nominal vehicle)",
        ),
        Section(
            "screen",
            (
                Key(
                    "sigma",
                    "float",
                    None,
                    unit="scaled input",
                    minimum=0.0,
                    exclusive_minimum=True,
                    nullable=True,
                    doc="σ of the narrowed membership sets, in the input's scaled units (m "
                    "of deflection at the thesis preset's input scaling of 1); null: no "
                    "screen, the seed alone is tuned",
                ),
                Key(
                    "input",
                    "int",
                    0,
                    minimum=0,
                    doc="the fuzzy input whose sets are narrowed (0-based; 0 is the thesis "
                    "preset's suspension deflection)",
                ),
                Key(
                    "sets",
                    "int",
                    2,
                    minimum=1,
                    doc="how many of the input's sets each start narrows: every combination "
                    "of that many (2 with five sets: ten starts, plus the seed)",
                ),
                Key(
                    "steps",
                    "int",
                    None,
                    minimum=1,
                    nullable=True,
                    doc="each start's steps (its schedule over them); null: tuning.optimiser.steps",
                ),
                Key(
                    "rank_over",
                    "int",
                    20,
                    minimum=1,
                    doc="the starts are ranked by their mean training cost over this many "
                    "last steps (the same steps, so the same roads, for every start)",
                ),
            ),
            doc="A screen of starts for a fuzzy seed (suspjax.screen): the seed and the "
            "seed with each combination of `sets` of one input's membership sets narrowed "
            "to σ = `sigma`, each tuned on the same training roads; the start with the "
            "lowest training cost over its last `rank_over` steps is the tuned controller "
            '(docs/TUNING.md, "A screen of starts").',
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
                Key(
                    "batch",
                    "int",
                    8,
                    minimum=1,
                    maximum=100000,
                    doc="roads per step, resampled (lbfgs: the one fixed batch)",
                ),
                Key("fade_in", "float", 0.5, unit="s", minimum=0.0, doc="smooth road start"),
            ),
            doc="Training roads: random ISO 8608 roads, a fresh batch each step (lbfgs: one).",
        ),
        Section(
            "optimiser",
            (
                Key(
                    "name",
                    "str",
                    "adam",
                    choices=("adam", "adamw", "sgd", "lion", "lbfgs"),
                    doc="optax optimiser (lbfgs: on one fixed batch of training roads, "
                    "with a line search; see docs/TUNING.md)",
                ),
                Key(
                    "learning_rate",
                    "float",
                    0.05,
                    **_pos,
                    doc="(peak) learning rate (lbfgs: its warm-up's)",
                ),
                Key(
                    "schedule",
                    "str",
                    "constant",
                    choices=("constant", "cosine", "exponential"),
                    doc="learning-rate schedule over the steps (lbfgs: constant only)",
                ),
                Key(
                    "clip_norm",
                    "float",
                    1.0,
                    **_pos,
                    doc="global gradient-norm clip (lbfgs: its warm-up's)",
                ),
                Key("steps", "int", 150, minimum=1, maximum=1000000, doc="maximum steps"),
                Key("patience", "int", 40, minimum=1, doc="plateau: steps without improvement"),
                Key(
                    "min_delta",
                    "float",
                    1e-3,
                    minimum=0.0,
                    doc="plateau: relative improvement that counts",
                ),
                Key(
                    "warmup_steps",
                    "int",
                    0,
                    minimum=0,
                    doc="lbfgs only: adam steps on fresh roads first (learning_rate, "
                    "clip_norm), counted in steps",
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
                Key(
                    "reference_roads",
                    "int",
                    None,
                    nullable=True,
                    minimum=1,
                    maximum=100000,
                    doc="roads of the references' batch (null: max(train_roads.batch, 8)); "
                    "set it to keep the cost when the training batch changes",
                ),
            ),
            doc="The cost (suspjax/cost.py): terms normalised by the seed passive suspension.",
        ),
        Section(
            "vehicle_distribution",
            tuple(
                Key(
                    q,
                    "float",
                    0.0,
                    minimum=0.0,
                    maximum=0.9,
                    doc=f"relative half-range of {what}: factor uniform in [1 − h, 1 + h]",
                )
                for q, what in (
                    ("sprung_mass", "the sprung mass (and, with scale_inertia, the inertias)"),
                    ("unsprung_mass", "the unsprung masses"),
                    ("spring_stiffness", "the spring rates"),
                    ("damping", "the damper rates"),
                    ("tire_stiffness", "the tire stiffnesses"),
                )
            )
            + (
                Key(
                    "independent_sides",
                    "bool",
                    False,
                    doc="draw left and right (every corner) separately; false: one draw per "
                    "quantity for all corners",
                ),
                Key(
                    "scale_inertia",
                    "bool",
                    True,
                    doc="scale the body inertias with the sprung-mass factor (same radius of "
                    "gyration)",
                ),
                Key(
                    "held_out",
                    "int",
                    0,
                    minimum=0,
                    maximum=10000,
                    doc="held-out vehicles scored after tuning (0: none)",
                ),
                Key(
                    "held_out_seed",
                    "int",
                    1,
                    minimum=0,
                    doc="seed of the held-out vehicles (independent of the training draws)",
                ),
                Key(
                    "held_out_scenario",
                    "str",
                    None,
                    nullable=True,
                    doc="scenario whose roads every held-out vehicle drives (null: the first "
                    "iso8608 scenario)",
                ),
            ),
            doc="Robust tuning (docs/PREVIEW_ROBUST.md): a vehicle per training road drawn "
            "from fold_in(key, step), for tune items with robust: true; and held-out "
            "vehicles for every controller.",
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
    from suspjax.parameterise import family_groups

    opt = cfg["tuning"]["optimiser"]
    if opt["name"] == "lbfgs" and opt["schedule"] != "constant":
        raise ConfigError(
            "tuning.optimiser.schedule",
            opt["schedule"],
            "lbfgs takes no schedule (its line search sets each step's length); allowed: constant",
        )
    if opt["warmup_steps"] and opt["name"] != "lbfgs":
        raise ConfigError(
            "tuning.optimiser.warmup_steps",
            opt["warmup_steps"],
            f"only lbfgs has a warm-up; with {opt['name']} allowed: 0",
        )
    if opt["warmup_steps"] >= opt["steps"]:
        raise ConfigError(
            "tuning.optimiser.warmup_steps",
            opt["warmup_steps"],
            f"must be < tuning.optimiser.steps ({opt['steps']})",
        )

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
        groups = family_groups(spec)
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
        if spec["type"] == "lqr" and spec["params_from"]["file"] is not None:
            raise ConfigError(
                f"{path}.controller",
                item["controller"],
                "an LQR is tuned through its Riccati weights, and a gain from params_from "
                "has none; tune the entry its gain came from",
            )
        if item["free"] is not None:
            for j, g in enumerate(item["free"]):
                if g not in groups:
                    raise ConfigError(
                        f"{path}.free[{j}]", g, f"allowed for {spec['type']}: {', '.join(groups)}"
                    )
        if item["screen"]["sigma"] is not None:
            _check_screen(item, spec, opt, f"{path}.screen")
        tuned = item["name"] or f"{item['controller']}_tuned"
        if tuned in names:
            raise ConfigError(f"{path}.name", tuned, "must differ from every controller name")
        names.add(tuned)


def _check_screen(item: dict, spec: dict, opt: dict, path: str) -> None:
    """A ``tuning.tune[i].screen`` that screens: a fuzzy seed, steps past any warm-up, a
    ranked window within them (the rest needs the built seed: suspjax.screen)."""
    screen = item["screen"]
    if spec["type"] != "fuzzy":
        raise ConfigError(
            f"{path}.sigma",
            screen["sigma"],
            f"a screen narrows fuzzy membership sets; {item['controller']!r} is "
            f"{spec['type']}: use null",
        )
    steps = screen["steps"] or opt["steps"]
    if steps <= opt["warmup_steps"]:
        raise ConfigError(
            f"{path}.steps",
            steps,
            f"must be > tuning.optimiser.warmup_steps ({opt['warmup_steps']})",
        )
    if screen["rank_over"] > steps:
        raise ConfigError(
            f"{path}.rank_over", screen["rank_over"], f"at most the starts' steps ({steps})"
        )


def _check_preview_robust(cfg: dict) -> None:
    """Preview windows on the road grid; robust items need a distribution; held-out roads."""
    half = cfg["simulation"]["dt"] / 2
    for i, c in enumerate(cfg["controllers"]):
        preview, path = c["preview"], f"controllers[{i}].preview"
        if preview["horizon"] == 0:
            continue
        stride = preview["step"] / half
        if abs(stride - round(stride)) > 1e-6 * stride:
            raise ConfigError(
                f"{path}.step", preview["step"], f"a multiple of simulation.dt / 2 = {half:g} s"
            )
        n = preview["horizon"] / preview["step"]
        if round(n) < 1 or abs(n - round(n)) > 1e-6 * n:
            raise ConfigError(
                f"{path}.horizon",
                preview["horizon"],
                f"a positive multiple of preview.step = {preview['step']:g} s",
            )
    dist = cfg["tuning"]["vehicle_distribution"]
    spread = [q for q in ROBUST_QUANTITIES if dist[q] > 0]
    for i, item in enumerate(cfg["tuning"]["tune"]):
        if item["robust"] and not spread:
            raise ConfigError(
                f"tuning.tune[{i}].robust",
                True,
                "needs a spread: set at least one of tuning.vehicle_distribution."
                + ", ".join(ROBUST_QUANTITIES)
                + " > 0",
            )
    if dist["held_out"] > 0:
        path = "tuning.vehicle_distribution.held_out_scenario"
        names = [s["name"] for s in cfg["scenarios"]]
        if dist["held_out_scenario"] is not None and dist["held_out_scenario"] not in names:
            raise ConfigError(path, dist["held_out_scenario"], f"allowed: one of {names}")
        if dist["held_out_scenario"] is None and not any(
            s["road"]["type"] == "iso8608" for s in cfg["scenarios"]
        ):
            raise ConfigError(path, None, "name a scenario: there is no iso8608 scenario")
        if not spread:
            raise ConfigError(
                "tuning.vehicle_distribution.held_out",
                dist["held_out"],
                "held-out vehicles need a spread (a relative half-range > 0)",
            )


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
        return
    corners = CORNERS[cfg["model"]["type"]]
    allowed = ("none",) + tuple(f"{k}_{c}" for k in ("dead", "single") for c in corners)
    for i, c in enumerate(cfg["controllers"]):
        if c.get("fault", "none") not in allowed:
            raise ConfigError(
                f"controllers[{i}].fault",
                c["fault"],
                f"the {cfg['model']['type']} model's faults are " + ", ".join(allowed),
            )
        if cfg["model"]["type"] == "full_car" and c["type"] == "lqr":  # noqa: SIM102
            if c["weights"] == "printed_gain":
                raise ConfigError(
                    f"controllers[{i}].weights",
                    c["weights"],
                    "the printed thesis gain is for the front axle only",
                )


#: Fewest steps a simulated or training road may have (a shorter run scores nothing).
MIN_STEPS = 10
#: Most road-steps (roads × steps) one scenario or training batch may hold: a scenario keeps
#: every signal of every step (~100 bytes per road-step), so this is about 5 GB.
MAX_ROAD_STEPS = 50_000_000


def _steps(duration: float, dt: float, path: str) -> int:
    """The whole number of steps ``duration / dt``; refuse too few or a fractional count."""
    ratio = duration / dt
    n = round(ratio)
    if n < MIN_STEPS:
        raise ConfigError(
            path,
            duration,
            f"at least {MIN_STEPS} steps of dt = {dt:g} s, i.e. >= {MIN_STEPS * dt:g} s",
        )
    if abs(ratio - n) > 1e-6 * max(n, 1):
        raise ConfigError(
            path, duration, f"a whole number of steps dt = {dt:g} s (e.g. {n * dt:g} s)"
        )
    return n


def reference_roads(tuning: dict) -> int:
    """Roads of the cost references' batch: ``tuning.cost.reference_roads``, or where that
    is null ``max(tuning.train_roads.batch, 8)``."""
    roads = tuning["cost"]["reference_roads"]
    return max(tuning["train_roads"]["batch"], 8) if roads is None else roads


def _check_budget(n_roads: int, n_steps: int, path: str) -> None:
    if n_roads * n_steps > MAX_ROAD_STEPS:
        raise ConfigError(
            path,
            n_roads,
            f"{n_roads} roads × {n_steps} steps = {n_roads * n_steps:.3g} road-steps exceeds "
            f"{MAX_ROAD_STEPS:.0e} (memory); use fewer roads or a shorter duration",
        )


def _check_before(value, limit, path: str, what: str) -> None:
    if value is not None and value >= limit:
        raise ConfigError(path, value, f"must be < {what} ({limit:g} s)")


def _check_scenario_times(cfg: dict, n_steps: int) -> None:
    sim = cfg["simulation"]
    duration, dt = sim["duration"], sim["dt"]
    for i, scenario in enumerate(cfg["scenarios"]):
        road, path = scenario["road"], f"scenarios[{i}].road"
        kind = road["type"]
        if kind in ("step", "double_step", "obstacle", "bump", "sine_sweep"):
            _check_before(road["start"], duration, f"{path}.start", "simulation.duration")
        if kind == "double_step":
            if road["second_start"] <= road["start"]:
                raise ConfigError(
                    f"{path}.second_start",
                    road["second_start"],
                    f"must be > start ({road['start']:g} s)",
                )
            _check_before(
                road["second_start"], duration, f"{path}.second_start", "simulation.duration"
            )
        if kind == "sine_sweep":
            nyquist = 0.5 / dt
            for name in ("f_start", "f_end"):
                if road[name] >= nyquist:
                    raise ConfigError(
                        f"{path}.{name}",
                        road[name],
                        f"must be below the Nyquist frequency 1 / (2 dt) = {nyquist:g} Hz",
                    )
            if road["method"] == "log" and road["f_end"] == road["f_start"]:
                raise ConfigError(
                    f"{path}.f_end", road["f_end"], "must differ from f_start for a log sweep"
                )
        if kind == "iso8608":
            _check_budget(road["n_roads"], n_steps, f"{path}.n_roads")


def _check_ranges(cfg: dict) -> None:
    for i, c in enumerate(cfg["controllers"]):
        if c["type"] != "fuzzy_pd":
            continue
        for lo, hi in (("kp_min", "kp_max"), ("kd_min", "kd_max")):
            if c[lo] is not None and c[hi] is not None and c[lo] > c[hi]:
                raise ConfigError(f"controllers[{i}].{hi}", c[hi], f"must be >= {lo} ({c[lo]:g})")


def _check_sanity(cfg: dict) -> None:
    """Checks across keys: durations and step counts, times inside the run, memory."""
    sim = cfg["simulation"]
    n_steps = _steps(sim["duration"], sim["dt"], "simulation.duration")
    _check_before(
        sim["metrics_skip"], sim["duration"], "simulation.metrics_skip", "simulation.duration"
    )
    _check_scenario_times(cfg, n_steps)
    _check_ranges(cfg)
    tuning = cfg["tuning"]
    if tuning["tune"]:
        train = tuning["train_roads"]
        n_train = _steps(train["duration"], sim["dt"], "tuning.train_roads.duration")
        _check_before(
            tuning["cost"]["skip"],
            train["duration"],
            "tuning.cost.skip",
            "tuning.train_roads.duration",
        )
        _check_budget(train["batch"], n_train, "tuning.train_roads.batch")
        if tuning["cost"]["reference_roads"] is not None:  # null: at most the batch's, or 8
            _check_budget(tuning["cost"]["reference_roads"], n_train, "tuning.cost.reference_roads")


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
        # One line: what is wrong and where (PyYAML's own message spans several lines).
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError("<file>", str(path), f"is not valid YAML: {problem}{where}") from None


def _resolve_params_from(cfg: dict, base: Path) -> None:
    """Each ``controllers[i].params_from``: the file found (relative to ``base``), its entry
    read and of the controller's type; the file's absolute path, the entry's name and the
    file's SHA-256 recorded in ``cfg`` (so ``config.json`` reruns from any working directory
    and a ``--resume`` notices a changed file). The values themselves are read again, and
    fitted to the controller, by :func:`suspjax.build.build_controller`."""
    from suspjax.params_file import read_entry

    for i, spec in enumerate(cfg["controllers"]):
        path, given = f"controllers[{i}].params_from", spec["params_from"]
        if given["file"] is None:
            for key in ("controller", "sha256"):
                if given[key] is not None:
                    raise ConfigError(f"{path}.{key}", given[key], "needs params_from.file")
            continue
        keys = {k.name: k for k in CONTROLLER.variants[spec["type"]].keys}
        for name in PARAMETER_ENTRIES[spec["type"]]:
            # A parameter key set here would be overridden by the file: refuse it rather
            # than ignore it (its default, as config.json holds it, is fine).
            if name != "params_from" and spec[name] != keys[name].default:
                raise ConfigError(
                    f"controllers[{i}].{name}",
                    spec[name],
                    f"params_from replaces this entry's parameters; leave {name} out "
                    f"(default {keys[name].default!r}) or leave params_from out",
                )
        try:
            file = Path(given["file"]).expanduser()
            file = (file if file.is_absolute() else base / file).resolve()
        except (OSError, RuntimeError, ValueError) as err:
            raise ConfigError(
                f"{path}.file", given["file"], f"is not a usable path ({err})"
            ) from None
        name = given["controller"] or spec["name"]
        entry = read_entry(file, name, given["sha256"], path, given=given["file"])
        if entry["type"] != spec["type"]:
            raise ConfigError(
                f"{path}.controller",
                name,
                f"is a {entry['type']} controller in {str(file)!r}; this entry is a {spec['type']}",
            )
        spec["params_from"] = {"file": str(file), "controller": name, "sha256": entry["sha256"]}


def load_config(path_or_data: str | Path | dict, base_dir: str | Path | None = None) -> dict:
    """Read and validate a config (a path or already-parsed data); defaults filled in.

    One schema serves ``simulate`` and ``tune`` (a config file can be used by both).
    Relative ``params_from.file`` paths are found from ``base_dir``: by default the config
    file's folder, or the working directory for parsed data.
    """
    is_path = isinstance(path_or_data, str | Path)
    data = read_yaml(path_or_data) if is_path else path_or_data
    if base_dir is None:
        base_dir = Path(path_or_data).parent if is_path else Path.cwd()
    cfg = validate(TUNE_SCHEMA, data)
    _resolve_params_from(cfg, Path(base_dir))
    _check_faults(cfg)
    _check_tuning(cfg)
    _check_preview_robust(cfg)
    _check_sanity(cfg)
    return cfg


def config_markdown() -> str:
    """docs/CONFIG.md, generated from the schema."""
    return markdown(TUNE_SCHEMA, "suspjax config reference (generated from suspjax/config.py)")


__all__ = ["REQUIRED", "TUNE_SCHEMA", "ConfigError", "config_markdown", "load_config"]
