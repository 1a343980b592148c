"""Turn a validated config (see :mod:`suspjax.config`) into models, roads and controllers.

This is the only place that knows how config names map to library calls; the
entry points (``simulate``, ``tune``) and notebooks call it.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax import roads as road_lib
from suspjax.config import PARAMETER_ENTRIES
from suspjax.controllers import faults, fuzzy, lqr
from suspjax.controllers import preview as preview_lib
from suspjax.controllers.base import Controller
from suspjax.controllers.fuzzy_pd import FuzzyPDParams, fuzzy_pd
from suspjax.controllers.passive import passive
from suspjax.controllers.skyhook import SkyhookParams, skyhook
from suspjax.models import Model, front_axle, full_car, quarter_car
from suspjax.schema import ConfigError

#: RK4's stability boundary along the imaginary axis is |λ| dt = 2.83, on the negative
#: real axis 2.79; refuse steps that put the fastest mode beyond this fraction of it.
RK4_STABILITY_LIMIT = 2.5


class Scenario(NamedTuple):
    """A named batch of roads: ``roads`` has shape ``(n_roads, 2 n_steps + 1, n_corners)``."""

    name: str
    roads: jnp.ndarray
    step_like: bool
    spec: dict


class BuiltController(NamedTuple):
    """A configured controller: the pure pair, its parameters and the config it came from.

    ``vehicle`` overrides the configured vehicle for this controller (a tuned passive
    suspension changes spring and damper rates); ``None`` uses the configured one.
    """

    name: str
    controller: Controller
    params: Any
    spec: dict
    vehicle: Any = None


def build_model(model_cfg: dict) -> tuple[Model, Any]:
    """``(model, vehicle_params)`` from the ``model`` section."""
    options = dict(
        tire_liftoff=model_cfg["tire_liftoff"],
        force_limit=model_cfg["force_limit"],
        actuator_lag=model_cfg["actuator_lag"],
    )
    if model_cfg["type"] == "front_axle":
        model = front_axle(linear=model_cfg["linear"], **options)
    elif model_cfg["type"] == "full_car":
        model = full_car(linear=model_cfg["linear"], **options)
    else:
        model = quarter_car(**options)
    overrides = {k: v for k, v in model_cfg["params"].items() if v is not None}
    vehicle = dataclasses.replace(model.default_params(), **overrides)
    return model, vehicle


def check_time_step(model: Model, vehicle: Any, dt: float, path: str = "simulation.dt") -> None:
    """Refuse a ``dt`` too large for the model's fastest mode (RK4 would diverge)."""
    a, _, _ = model.linearise(vehicle)
    fastest = float(np.max(np.abs(np.linalg.eigvals(np.asarray(a, dtype=np.float64)))))
    limit = RK4_STABILITY_LIMIT / fastest
    if dt > limit:
        raise ConfigError(
            path,
            dt,
            f"too large for this vehicle: its fastest mode is {fastest:.1f} rad/s "
            f"({fastest / (2 * np.pi):.1f} Hz), so RK4 needs dt <= {limit:.2e} s",
        )


def wheel_options(model: Model, vehicle: Any, speed: float) -> dict:
    """Road keyword arguments for ``model``'s wheels at ``speed`` (m/s): ``n_wheels`` and, on
    the full car, ``rear_delay = wheelbase / speed`` (s)."""
    options: dict[str, Any] = {"n_wheels": model.n_corners}
    if model.n_corners == 4:
        if speed is None:
            raise ConfigError("road.speed", speed, "the full car needs the speed (m/s) > 0")
        wheelbase = float(vehicle.front_axle_distance) + float(vehicle.rear_axle_distance)
        options["rear_delay"] = wheelbase / float(speed)
    return options


def build_scenario(
    spec: dict, model: Model, duration: float, dt: float, dtype, vehicle: Any = None
) -> Scenario:
    """Sample one scenario's roads on the simulation grid.

    ``vehicle`` (default: the model's default parameters) sets the full car's wheelbase,
    hence the delay of its rear wheels (wheelbase / the road's speed).
    """
    t = road_lib.time_grid(duration, dt)
    road = dict(spec["road"])
    kind = road.pop("type")
    vehicle = model.default_params() if vehicle is None else vehicle
    # Roads given in time carry a speed only for the rear-wheel delay.
    timed = kind in ("step", "double_step", "sine_sweep")
    speed = road.pop("speed", None) if timed else road.get("speed")
    wheels = wheel_options(model, vehicle, speed)
    if kind == "iso8608":
        seed, n_roads = road.pop("seed"), road.pop("n_roads")
        if road["tracks"] != "correlated":
            road.pop("correlation")
        roads = road_lib.iso8608_batch(jax.random.PRNGKey(seed), t, n_roads, **wheels, **road)
        step_like = False
    else:
        fn = {
            "step": road_lib.step,
            "double_step": road_lib.double_step,
            "obstacle": road_lib.obstacle,
            "bump": road_lib.bump,
            "sine_sweep": road_lib.sine_sweep,
        }[kind]
        if kind == "sine_sweep" and road["sweep_time"] is None:
            road["sweep_time"] = duration - road["start"]
        roads = fn(t, **wheels, **road)[None]
        step_like = kind in ("step", "double_step", "obstacle", "bump")
    return Scenario(spec["name"], jnp.asarray(roads, dtype), step_like, spec)


def _given(spec: dict, *names: str) -> dict:
    return {n: spec[n] for n in names if spec.get(n) is not None}


def construction(spec: dict) -> str:
    """What a ``controllers[i]`` entry's pure functions depend on: the entry without its
    name and its :data:`PARAMETER_ENTRIES`, as canonical JSON (the form of
    :func:`suspjax.provenance.config_digest`). Entries with equal constructions differ only
    in their parameters, so one compiled simulation serves them all."""
    params = PARAMETER_ENTRIES.get(spec["type"], ())
    kept = {k: v for k, v in spec.items() if k != "name" and k not in params}
    return json.dumps(kept, sort_keys=True, default=list)


def build_controller(
    spec: dict,
    model: Model,
    vehicle: Any,
    dt: float,
    path: str = "",
    shared: dict | None = None,
    dtype=None,
) -> BuiltController:
    """The controller pair and parameters for one ``controllers[i]`` entry.

    ``shared`` (optional, what :func:`build_all` passes): a dict from ``dt`` and
    :func:`construction` to the :class:`Controller` built for it, so that entries built
    alike get the same object — and :func:`suspjax.evaluate.evaluate`, which compiles one
    simulation per controller object, compiles once for all of them (the thesis FLC, its
    antisymmetric preset and the tuned FLC; every LQR). Use one dict per ``model``: the
    corner names (faults) and corner count (fuzzy PD) it builds in are not in the key.
    ``dtype`` (optional): the simulation's, in which parameters loaded from a file
    (``params_from``) must be finite.
    """
    kind = spec["type"]
    loading = (spec.get("params_from") or {}).get("file") is not None
    if kind == "passive":
        controller, params = passive(), ()
    elif kind == "skyhook":
        controller, params = skyhook(), SkyhookParams(jnp.asarray(spec["sky_damping"]))
    elif kind == "fuzzy":
        controller, params = _build_fuzzy(spec, path)
    elif kind == "fuzzy_pd":
        controller = fuzzy_pd(dt=dt, n_corners=model.n_corners)
        params = dataclasses.replace(
            FuzzyPDParams(),
            **_given(spec, "psf", "dsf", "kp_min", "kp_max", "kd_min", "kd_max", "force_limit"),
        )
    elif kind == "lqr":
        controller = lqr.state_feedback()
        if loading:  # the gain comes from the file: only its shape is needed here
            n_u = model.n_corners
            params = lqr.LQRParams(jnp.zeros((n_u, 4 * n_u)))
        else:
            params = _lqr_params(spec, model, vehicle, path)
    else:  # the schema refuses other types
        raise ConfigError(f"{path}.type", kind, "unknown controller type")
    preview = spec.get("preview") or {}
    if preview.get("horizon", 0.0) > 0:
        # The base force plus Σ_j g_j·(road ahead − road now); gains start at 0 (the base).
        window = preview_lib.preview_spec(preview["horizon"], preview["step"])
        controller = preview_lib.with_preview(controller, *window)
        params = preview_lib.PreviewParams(params, preview_lib.zero_gains(window.n_points))
    own_vehicle = None
    if loading:
        params, own_vehicle = _saved_params(spec, params, model, vehicle, dt, path, dtype)
    fault = spec.get("fault", "none")
    if fault != "none":
        try:
            controller = faults.from_name(controller, fault, model.corner_names)
        except ValueError as err:
            raise ConfigError(f"{path}.fault", fault, str(err)) from None
    if shared is not None:
        controller = shared.setdefault((float(dt), construction(spec)), controller)
    return BuiltController(spec["name"], controller, params, spec, own_vehicle)


def _saved_params(spec: dict, template, model: Model, vehicle, dt: float, path: str, dtype):
    """``(params, vehicle or None)`` from the entry's ``params_from`` (checked by
    :func:`suspjax.config.load_config`), fitted to ``template``, the params it builds; a
    loaded vehicle (a tuned passive's or skyhook's rates) must pass the time-step check."""
    from suspjax import params_file
    from suspjax.parameterise import VEHICLE_RATE_FAMILIES

    given = spec["params_from"]
    where = f"{path}.params_from" if path else "params_from"
    entry = params_file.read_entry(given["file"], given["controller"], given["sha256"], where)
    changed = entry.get("vehicle")  # absent or null: none; {}: a tuned passive unchanged
    try:
        params = params_file.params_like(template, entry["params"], finite_in=dtype)
        base = params.base if isinstance(params, preview_lib.PreviewParams) else params
        params_file.check_values(spec["type"], base)
        unchanged = changed is None or changed == {}
        if not unchanged and spec["type"] not in VEHICLE_RATE_FAMILIES:
            raise ValueError(
                f"vehicle holds {changed!r}; only a passive or skyhook entry carries vehicle rates"
            )
        own_vehicle = None if unchanged else params_file.vehicle_like(vehicle, changed)
    except ValueError as err:
        raise ConfigError(
            where, given["file"], f"its entry {given['controller']!r} does not fit: {err}"
        ) from None
    if own_vehicle is not None:
        check_time_step(model, own_vehicle, dt, f"{where}.vehicle")
    return params, own_vehicle


def _build_fuzzy(spec: dict, path: str):
    params = fuzzy.thesis_params(spec["preset"])
    n_inputs = len(params.centres)
    if len(spec["inputs"]) != n_inputs:
        raise ConfigError(
            f"{path}.inputs", list(spec["inputs"]), f"the preset has {n_inputs} inputs"
        )
    changes = {}
    if spec["output_gain"] is not None:
        changes["output_gain"] = jnp.asarray(spec["output_gain"])
    if spec["input_scaling"] is not None:
        if len(spec["input_scaling"]) != n_inputs:
            raise ConfigError(
                f"{path}.input_scaling", list(spec["input_scaling"]), f"{n_inputs} numbers"
            )
        changes["input_scaling"] = jnp.asarray(spec["input_scaling"])
    if changes:
        params = dataclasses.replace(params, **changes)
    try:
        controller = fuzzy.fuzzy_controller(
            tuple(spec["inputs"]), saturate_inputs=spec["saturate_inputs"]
        )
    except ValueError as err:
        raise ConfigError(f"{path}.inputs", list(spec["inputs"]), str(err)) from None
    return controller, params


def _lqr_params(spec: dict, model: Model, vehicle: Any, path: str):
    weights = spec["weights"]
    n_x, n_u = 4 * model.n_corners, model.n_corners
    if weights == "printed_gain":
        return lqr.LQRParams(lqr.thesis_printed_gain())
    if weights == "thesis":
        w = lqr.thesis_weights(model)
    elif weights == "physical":
        w = lqr.physical_weights(
            model, vehicle, **_given(spec, "body_acc", "susp_travel", "tire_deflection", "force")
        )
    else:
        for key, size in (("q_diag", n_x), ("r_diag", n_u)):
            if spec[key] is None or len(spec[key]) != size:
                raise ConfigError(f"{path}.{key}", spec[key], f"a list of {size} numbers > 0")
            if min(spec[key]) <= 0:
                raise ConfigError(f"{path}.{key}", list(spec[key]), "every entry > 0")
        w = lqr.LQRWeights(
            jnp.diag(jnp.asarray(spec["q_diag"])), jnp.diag(jnp.asarray(spec["r_diag"])), None
        )
    return lqr.LQRParams(lqr.lqr_gain(model, vehicle, *w))


def simulation_dtype(sim: dict):
    """``jnp.float64`` or ``jnp.float32``: a validated ``simulation`` section's ``dtype``."""
    return jnp.float64 if sim["dtype"] == "float64" else jnp.float32


def build_all(cfg: dict):
    """Model, vehicle, scenarios and controllers of a validated simulate config."""
    model, vehicle = build_model(cfg["model"])
    sim = cfg["simulation"]
    check_time_step(model, vehicle, sim["dt"])
    dtype = simulation_dtype(sim)
    scenarios = [
        build_scenario(s, model, sim["duration"], sim["dt"], dtype, vehicle)
        for s in cfg["scenarios"]
    ]
    shared: dict = {}
    controllers = [
        build_controller(c, model, vehicle, sim["dt"], f"controllers[{i}]", shared, dtype)
        for i, c in enumerate(cfg["controllers"])
    ]

    def in_dtype(tree):
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), tree)

    # A vehicle loaded with a controller (a tuned passive's rates) in the run's dtype too.
    controllers = [
        c if c.vehicle is None else c._replace(vehicle=in_dtype(c.vehicle)) for c in controllers
    ]
    return model, in_dtype(vehicle), scenarios, controllers
