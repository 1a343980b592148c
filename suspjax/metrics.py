"""Metric definitions, in one place (SPEC §7), and their computation from a simulation.

:data:`METRICS` names every metric with its unit and definition; :func:`compute_metrics`
turns one :class:`~suspjax.rollout.SimResult` into a flat ``dict`` of scalars, named after
:data:`METRICS` with a corner suffix for per-corner metrics: ``f"{name}_{corner}"`` for
each ``corner`` in ``model.corner_names`` (``rms_body_acc_left``, ``rms_body_acc_right`` on
the front axle) and the bare ``name`` on the quarter car, whose only corner is ``""``.

Conventions (SPEC §2): displacements from static equilibrium, positive up; suspension
deflection ``z_s - z_u``; actuator force ``u`` positive when it extends the suspension.
All statistics are over the samples ``t_k = k dt`` after an optional warm-up ``skip``;
the step-response metrics (``settling_time``, ``overshoot``) always use the whole run.

The metrics a cost uses (``differentiable=True`` in :data:`METRICS`) are differentiable
and have finite gradients everywhere, including at an all-zero signal (the passive
force): RMS values use a square root whose gradient at 0 is 0.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax.iso2631 import wk_filter

#: Metric kinds (for grouping in costs and reports).
METRIC_KINDS: dict[str, str] = {
    "ride": "ride comfort (body acceleration)",
    "travel": "suspension working space",
    "handling": "road holding (tire load)",
    "attitude": "body roll (front axle, full car) and pitch (full car)",
    "effort": "actuator effort",
    "step": "step response (step-like roads only)",
}

#: Band of the settling time, as a fraction of the largest |road height|.
SETTLING_BAND = 0.02

#: A wheel's road "leaves its initial value" when it differs from it by more than this
#: fraction of the largest |road height| (the onset of a step-like road).
ONSET_TOLERANCE = 1e-6


class MetricInfo(NamedTuple):
    """One metric's documentation.

    Attributes:
        unit: SI unit (``"-"`` for a ratio).
        definition: what is computed, in words.
        per_corner: reported once per corner (suffix ``_left``/``_right`` on the front axle).
        kind: one of :data:`METRIC_KINDS`.
        differentiable: usable in a gradient-based cost (smooth, finite gradients).
    """

    unit: str
    definition: str
    per_corner: bool
    kind: str
    differentiable: bool = False


#: Every metric :func:`compute_metrics` can return (base names; see the module docstring).
METRICS: dict[str, MetricInfo] = {
    "rms_body_acc": MetricInfo(
        "m/s^2", "RMS of the body corner (sprung-mass) vertical acceleration.", True, "ride", True
    ),
    "rms_body_acc_wk": MetricInfo(
        "m/s^2",
        "RMS of the body corner acceleration weighted with ISO 2631-1 Wk (vertical), "
        "filtered causally from rest over the whole run (suspjax.iso2631.wk_filter).",
        True,
        "ride",
        True,
    ),
    "peak_body_acc": MetricInfo(
        "m/s^2", "Maximum |body corner acceleration|.", True, "ride", False
    ),
    "rms_susp_travel": MetricInfo(
        "m", "RMS of the suspension deflection z_s - z_u.", True, "travel", True
    ),
    "max_susp_travel": MetricInfo(
        "m", "Maximum |suspension deflection z_s - z_u|.", True, "travel", False
    ),
    "time_over_travel_limit": MetricInfo(
        "s",
        "Time with |suspension deflection| > travel_limit (number of samples times dt).",
        True,
        "travel",
        False,
    ),
    "rms_tire_load_ratio": MetricInfo(
        "-",
        "RMS of the dynamic tire load divided by the static tire load of that wheel.",
        True,
        "handling",
        True,
    ),
    "liftoff_time": MetricInfo(
        "s",
        "Time with the total tire load (static + dynamic) <= ln(2) * liftoff_smoothing, "
        "i.e. the unsmoothed tire law's load <= 0 when tire lift-off is modelled (the "
        "smoothed load never reaches 0), and the linear tire's load below about 7 N "
        "(default smoothing 10 N) when it is not (the time the tire would be in tension).",
        True,
        "handling",
        False,
    ),
    "rms_roll": MetricInfo(
        "rad", "RMS of the body roll angle (front axle, full car).", False, "attitude", True
    ),
    "rms_roll_rate": MetricInfo(
        "rad/s", "RMS of the body roll rate (front axle, full car).", False, "attitude", True
    ),
    "rms_pitch": MetricInfo(
        "rad",
        "RMS of the body pitch angle, positive nose up (full car only).",
        False,
        "attitude",
        True,
    ),
    "rms_pitch_rate": MetricInfo(
        "rad/s", "RMS of the body pitch rate (full car only).", False, "attitude", True
    ),
    "rms_pitch_acc": MetricInfo(
        "rad/s^2", "RMS of the body pitch acceleration (full car only).", False, "attitude", True
    ),
    "rms_force": MetricInfo("N", "RMS of the applied actuator force u.", True, "effort", True),
    "peak_force": MetricInfo("N", "Maximum |applied actuator force u|.", True, "effort", False),
    "mean_power": MetricInfo(
        "W",
        "Time mean of the actuator's supplied mechanical power max(u (dz_s/dt - dz_u/dt), 0): "
        "only positive (supplied) power counts, power absorbed by the actuator is not "
        "regenerated (it counts as 0, not as negative).",
        True,
        "effort",
        True,
    ),
    "settling_time": MetricInfo(
        "s",
        "Step-like roads only. From the road's onset (the first sample where any wheel's road "
        "leaves its initial value) to the last sample where the body corner displacement is "
        "outside a band of +-2 % of the largest |road height| (all wheels, whole run) around "
        "its reference, the road height under that corner's wheel at the end of the run (the "
        "static steady state after a step); 0 if never outside after the onset. A response "
        "still outside at the end gives the run length minus the onset (not settled).",
        True,
        "step",
        False,
    ),
    "overshoot": MetricInfo(
        "%",
        "Step-like roads only. Largest excursion of the body corner displacement beyond its "
        "reference (as for settling_time) in the direction of the reference, in % of "
        "|reference|; 0 if it never goes beyond. Not applicable where |reference| is within "
        "the 2 % band (e.g. the unstepped side of a one-sided step, or a bump): reported as "
        "0 there, never NaN.",
        True,
        "step",
        False,
    ),
}

_ROLL_METRICS = ("rms_roll", "rms_roll_rate")
_PITCH_METRICS = ("rms_pitch", "rms_pitch_rate", "rms_pitch_acc")
_STEP_METRICS = ("settling_time", "overshoot")


def safe_rms(x: jnp.ndarray, axis: int = 0) -> jnp.ndarray:
    """RMS along ``axis`` with a finite gradient (0) at an all-zero signal."""
    mean_square = jnp.mean(x * x, axis=axis)
    positive = mean_square > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, mean_square, 1.0)), 0.0)


def _skip_samples(skip: float, dt: float, n_steps: int) -> int:
    n_skip = int(round(float(skip) / float(dt)))
    if n_skip < 0 or n_skip >= n_steps:
        raise ValueError(
            f"skip={skip} s is {n_skip} samples; it must be >= 0 and leave at least one of the "
            f"{n_steps} samples"
        )
    return n_skip


def _has_roll(outputs) -> bool:
    return "roll" in outputs and "roll_rate" in outputs


def _has_pitch(outputs) -> bool:
    return all(k in outputs for k in ("pitch", "pitch_rate", "pitch_acc"))


def metric_names(model, *, step_like: bool = False) -> list[str]:
    """The keys :func:`compute_metrics` returns for ``model``, in order."""
    params = model.default_params()
    corners = model.n_corners
    outputs = jax.eval_shape(
        model.outputs,
        params,
        jnp.zeros((model.n_state,)),
        jnp.zeros((corners,)),
        jnp.zeros((corners,)),
    )
    return _names(model.corner_names, _has_roll(outputs), step_like, _has_pitch(outputs))


def _names(corner_names, has_roll: bool, step_like: bool, has_pitch: bool = False) -> list[str]:
    names = []
    for name, info in METRICS.items():
        if name in _ROLL_METRICS and not has_roll:
            continue
        if name in _PITCH_METRICS and not has_pitch:
            continue
        if name in _STEP_METRICS and not step_like:
            continue
        if info.per_corner:
            names += [f"{name}_{c}" if c else name for c in corner_names]
        else:
            names.append(name)
    return names


def _step_metrics(body_displacement, road, dt):
    """``settling_time`` and ``overshoot`` per corner, each of shape ``(n_corners,)``."""
    n_steps = road.shape[0]
    scale = jnp.max(jnp.abs(road))
    moved = jnp.any(jnp.abs(road - road[0:1]) > ONSET_TOLERANCE * scale, axis=1)
    onset = jnp.argmax(moved)  # 0 if the road never moves
    reference = road[-1]  # (n_corners,)
    band = SETTLING_BAND * scale
    outside = jnp.abs(body_displacement - reference[None, :]) > band
    last_outside = n_steps - 1 - jnp.argmax(outside[::-1], axis=0)
    settled_span = jnp.maximum(last_outside - onset, 0).astype(road.dtype) * dt
    settling_time = jnp.where(jnp.any(outside, axis=0), settled_span, 0.0)

    direction = jnp.sign(reference)
    excursion = jnp.max(direction[None, :] * (body_displacement - reference[None, :]), axis=0)
    applicable = jnp.abs(reference) > band
    magnitude = jnp.where(applicable, jnp.abs(reference), 1.0)
    overshoot = jnp.where(applicable, 100.0 * jnp.maximum(excursion, 0.0) / magnitude, 0.0)
    return settling_time, overshoot


def compute_metrics(
    result,
    *,
    model,
    vehicle: Any,
    dt: float,
    travel_limit: float | jnp.ndarray = 0.1,
    step_like: bool = False,
    skip: float = 0.0,
) -> dict[str, jnp.ndarray]:
    """Every applicable metric of :data:`METRICS` for one simulation.

    Pure, ``jit``- and ``vmap``-able (``model``, ``dt``, ``step_like`` and ``skip`` static).

    Args:
        result: a :class:`~suspjax.rollout.SimResult` of one road (per-corner outputs of
            shape ``(n_steps, n_corners)``), or anything with an ``outputs`` dict like it.
        model: the :class:`~suspjax.models.base.Model` that produced it.
        vehicle: that model's parameters (for the static tire load and lift-off smoothing).
        dt: sample interval, s (a Python float).
        travel_limit: suspension travel limit (m), scalar or one per corner.
        step_like: add ``settling_time`` and ``overshoot`` (for step roads).
        skip: warm-up to leave out of the statistics, s from the start (not from the
            Wk filter's input, which always starts at ``t = 0``, nor from the step metrics).

    Returns:
        ``{name: scalar array}`` with the keys of :func:`metric_names`. A diverged run
        (``result.diverged``) gives meaningless, possibly non-finite values: check it.
    """
    out = result.outputs
    acc = out["body_acc"]
    n_steps, n_corners = acc.shape
    dtype = acc.dtype
    k0 = _skip_samples(skip, dt, n_steps)

    def window(x):
        return x[k0:]

    defl = out["susp_deflection"]
    tire_load = out["tire_load"]
    force = out["force"]
    static = jnp.asarray(model.static_tire_load(vehicle), dtype)[None, :]
    limit = jnp.broadcast_to(jnp.asarray(travel_limit, dtype), (n_corners,))[None, :]
    smoothing = jnp.asarray(getattr(vehicle, "liftoff_smoothing", 0.0), dtype)
    liftoff_threshold = math.log(2.0) * smoothing
    power = force * out["susp_velocity"]

    per_corner: dict[str, jnp.ndarray] = {
        "rms_body_acc": safe_rms(window(acc)),
        "rms_body_acc_wk": safe_rms(window(wk_filter(acc, dt))),
        "peak_body_acc": jnp.max(jnp.abs(window(acc)), axis=0),
        "rms_susp_travel": safe_rms(window(defl)),
        "max_susp_travel": jnp.max(jnp.abs(window(defl)), axis=0),
        "time_over_travel_limit": dt * jnp.sum(window(jnp.abs(defl) > limit), axis=0).astype(dtype),
        "rms_tire_load_ratio": safe_rms(window(tire_load / static)),
        "liftoff_time": dt
        * jnp.sum(window(static + tire_load <= liftoff_threshold), axis=0).astype(dtype),
        "rms_force": safe_rms(window(force)),
        "peak_force": jnp.max(jnp.abs(window(force)), axis=0),
        "mean_power": jnp.mean(jnp.maximum(window(power), 0.0), axis=0),
    }
    whole: dict[str, jnp.ndarray] = {}
    has_roll = _has_roll(out)
    if has_roll:
        whole["rms_roll"] = safe_rms(window(out["roll"]))
        whole["rms_roll_rate"] = safe_rms(window(out["roll_rate"]))
    has_pitch = _has_pitch(out)
    if has_pitch:
        whole["rms_pitch"] = safe_rms(window(out["pitch"]))
        whole["rms_pitch_rate"] = safe_rms(window(out["pitch_rate"]))
        whole["rms_pitch_acc"] = safe_rms(window(out["pitch_acc"]))
    if step_like:
        settling, overshoot = _step_metrics(out["body_displacement"], out["road"], dt)
        per_corner["settling_time"] = settling
        per_corner["overshoot"] = overshoot

    metrics: dict[str, jnp.ndarray] = {}
    for name, info in METRICS.items():
        if info.per_corner and name in per_corner:
            for i, corner in enumerate(model.corner_names):
                metrics[f"{name}_{corner}" if corner else name] = per_corner[name][i]
        elif name in whole:
            metrics[name] = whole[name]
    assert list(metrics) == _names(model.corner_names, has_roll, step_like, has_pitch)
    return metrics


def metrics_batch(
    results,
    *,
    model,
    vehicle: Any,
    dt: float,
    travel_limit: float | jnp.ndarray = 0.1,
    step_like: bool = False,
    skip: float = 0.0,
    batch_vehicles: bool = False,
) -> dict[str, jnp.ndarray]:
    """:func:`compute_metrics` vmapped over the leading (road) axis of ``results``.

    With ``batch_vehicles`` the vehicle pytree carries the same leading axis. Each metric
    comes back with shape ``(n_roads,)``.
    """

    def one(result, vehicle_):
        return compute_metrics(
            result,
            model=model,
            vehicle=vehicle_,
            dt=dt,
            travel_limit=travel_limit,
            step_like=step_like,
            skip=skip,
        )

    return jax.vmap(one, in_axes=(0, 0 if batch_vehicles else None))(results, vehicle)


def to_python(metrics: dict[str, Any]) -> dict[str, Any]:
    """Metrics as plain Python numbers for JSON: a float per scalar, nested lists per batch."""
    converted = {}
    for name, value in metrics.items():
        array = np.asarray(value, dtype=np.float64)
        converted[name] = float(array) if array.ndim == 0 else array.tolist()
    return converted


def metrics_table_markdown() -> str:
    """A markdown table of :data:`METRICS` (for the docs), followed by the naming rule."""
    lines = [
        "| Metric | Unit | Per corner | Kind | Differentiable | Definition |",
        "|---|---|---|---|---|---|",
    ]
    for name, info in METRICS.items():
        definition = info.definition.replace("|", "\\|")  # a literal | inside a table cell
        lines.append(
            f"| `{name}` | {info.unit} | {'yes' if info.per_corner else 'no'} | {info.kind} | "
            f"{'yes' if info.differentiable else 'no'} | {definition} |"
        )
    notes = [
        "",
        'Per-corner metrics carry the corner as a suffix, `f"{name}_{corner}"` for each corner of '
        "the model (`_left`, `_right` on the front axle; `_front_left`, `_front_right`, "
        "`_rear_left`, `_rear_right` on the full car); the quarter car's single corner has no "
        "suffix. `rms_roll` and `rms_roll_rate` exist only for models with a roll degree of "
        "freedom, `rms_pitch`, `rms_pitch_rate` and `rms_pitch_acc` only for the full car, "
        "`settling_time` and `overshoot` only with `step_like=True`. Statistics leave out "
        "an optional warm-up `skip` (s) at the start; the Wk filter always starts at t = 0 and "
        "the step-response metrics always use the whole run. Signals are the model outputs at "
        "t_k = k dt (suspjax.rollout.SimResult); the actuator force is the applied force, "
        "positive when it extends the suspension.",
    ]
    return "\n".join(lines + notes) + "\n"
