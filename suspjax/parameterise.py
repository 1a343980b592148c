"""Unconstrained parameterisations of every tunable controller family.

A :class:`Tunable` maps a dict of unconstrained arrays (what the optimiser moves) to
``(vehicle, controller_params)``. Constraints hold by construction: membership
centres stay ordered (first centre plus a cumulative sum of positive gaps), widths,
gains, scalings, stiffnesses and LQR weights stay positive (``exp`` of the raw value),
and each raw value is scaled so that one unit of it is a comparable relative change
(Adam's steps are about the learning rate per coordinate, whatever the units).

Only the names the config lists as ``free`` are optimised; the others stay at the
seed value.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax.controllers import fuzzy, lqr
from suspjax.controllers.preview import PreviewParams
from suspjax.controllers.skyhook import SkyhookParams
from suspjax.models import Model


class Tunable(NamedTuple):
    """What the tuner needs to optimise one controller.

    Attributes:
        raw: the seed point, ``{name: array}`` (all tunable groups).
        free: the names in ``raw`` the optimiser may move.
        to_params: ``(raw, vehicle) -> (vehicle, controller_params)``, differentiable.
        groups: every group name this family offers (for config validation and docs).
    """

    raw: dict[str, jnp.ndarray]
    free: tuple[str, ...]
    to_params: Callable[[dict, Any], tuple[Any, Any]]
    groups: tuple[str, ...]


#: A raw rule output of 1 is this fraction of the seed's largest |rule output|.
RULE_OUTPUT_UNIT = 0.05
#: A raw centre (or gap) of 1 is this fraction of the seed universe's width: moving the
#: middle set off zero is a constant force offset, to which the cost is very sensitive.
CENTRE_UNIT = 0.02

FAMILY_GROUPS = {
    "fuzzy": ("centres", "widths", "rule_outputs", "output_gain", "input_scaling"),
    "passive": ("spring_stiffness", "damping"),
    "skyhook": ("sky_damping", "spring_stiffness", "damping"),
    "lqr": ("weights",),
    "fuzzy_pd": ("scaling", "gain_ranges"),
}


#: A raw preview gain of 1 is this many N/m per second of look-ahead: the unit of ``g_j``
#: is ``PREVIEW_GAIN_DENSITY * step`` (4000 N/m at a 10 ms step), so a kernel sampled twice
#: as finely needs the same raw values. The preview term is feed-forward (it cannot
#: destabilise the loop), so the unit is coarse: one Adam step of 0.05 moves a gain by 200 N/m.
PREVIEW_GAIN_DENSITY = 4.0e5


def has_preview(spec: dict) -> bool:
    """Whether a ``controllers[i]`` entry asks for a road preview (``preview.horizon > 0``)."""
    preview = spec.get("preview")
    return bool(preview) and float(preview.get("horizon") or 0.0) > 0.0


def family_groups(spec: dict) -> tuple[str, ...]:
    """Every group a ``controllers[i]`` entry can tune: its family's, plus ``preview``."""
    return FAMILY_GROUPS[spec["type"]] + (("preview",) if has_preview(spec) else ())


def _softplus_inv(y):
    return jnp.log(jnp.expm1(y))


#: The families whose tuning moves the vehicle's spring and damper rates (their tuned
#: controllers carry a vehicle of their own).
VEHICLE_RATE_FAMILIES = ("passive", "skyhook")


def vehicle_rates(vehicle) -> tuple[list[str], list[str]]:
    """The names of ``vehicle``'s spring rates and of its damper rates (every corner)."""
    names = [f.name for f in dataclasses.fields(vehicle)]
    springs = [n for n in names if n.startswith("spring_stiffness")]
    dampers = [n for n in names if n.startswith("damping")]
    return springs, dampers


def _scale_vehicle(vehicle, raw):
    """Scale every spring (damper) rate by ``exp(raw[...])``: left and right together."""
    springs, dampers = vehicle_rates(vehicle)
    changes = {}
    if "spring_stiffness" in raw:
        changes.update({n: getattr(vehicle, n) * jnp.exp(raw["spring_stiffness"]) for n in springs})
    if "damping" in raw:
        changes.update({n: getattr(vehicle, n) * jnp.exp(raw["damping"]) for n in dampers})
    return dataclasses.replace(vehicle, **changes) if changes else vehicle


def passive_tunable(free: tuple[str, ...]) -> Tunable:
    """Passive spring and damper rates, as log-ratios to the seed values."""
    raw = {"spring_stiffness": jnp.zeros(()), "damping": jnp.zeros(())}

    def to_params(r, vehicle):
        return _scale_vehicle(vehicle, r), ()

    return Tunable(raw, free, to_params, FAMILY_GROUPS["passive"])


def skyhook_tunable(params: SkyhookParams, free: tuple[str, ...]) -> Tunable:
    """Skyhook gain (log-ratio to the seed) and, optionally, the passive rates."""
    seed = jnp.maximum(jnp.asarray(params.sky_damping), 1.0)
    raw = {
        "sky_damping": jnp.zeros(()),
        "spring_stiffness": jnp.zeros(()),
        "damping": jnp.zeros(()),
    }

    def to_params(r, vehicle):
        return _scale_vehicle(vehicle, r), SkyhookParams(seed * jnp.exp(r["sky_damping"]))

    return Tunable(raw, free, to_params, FAMILY_GROUPS["skyhook"])


def fuzzy_tunable(params: fuzzy.FuzzyParams, free: tuple[str, ...]) -> Tunable:
    """Every fuzzy parameter: ordered centres, positive widths, rule outputs, gain, scalings.

    Centres of input ``i``: ``c_0 = span_i * first`` and ``c_j = c_{j-1} + span_i *
    softplus(gap_j)`` with ``span_i`` :data:`CENTRE_UNIT` times the seed universe's width;
    widths ``σ_seed * exp(raw)``; rule outputs in units of :data:`RULE_OUTPUT_UNIT` times
    the seed's largest |output|; gain and input scalings as log-ratios.
    """
    spans = [CENTRE_UNIT * (float(np.ptp(np.asarray(c))) or 1.0) for c in params.centres]
    # One raw unit of a rule output is 5 % of the largest seed output: a rule output is a
    # force offset (times the gain), and the cost is steep in it.
    out_scale = RULE_OUTPUT_UNIT * (float(np.max(np.abs(np.asarray(params.rule_outputs)))) or 1.0)
    raw = {
        "centres": tuple(
            jnp.concatenate([c[:1] / s, _softplus_inv(jnp.maximum(jnp.diff(c) / s, 1e-6))])
            for c, s in zip(params.centres, spans, strict=True)
        ),
        "widths": tuple(jnp.zeros_like(w) for w in params.widths),
        "rule_outputs": jnp.asarray(params.rule_outputs) / out_scale,
        "output_gain": jnp.zeros(()),
        "input_scaling": jnp.zeros_like(jnp.asarray(params.input_scaling)),
    }
    seed = params

    def to_params(r, vehicle):
        centres = tuple(
            s * jnp.concatenate([g[:1], g[:1] + jnp.cumsum(jax.nn.softplus(g[1:]))])
            for g, s in zip(r["centres"], spans, strict=True)
        )
        widths = tuple(w0 * jnp.exp(w) for w0, w in zip(seed.widths, r["widths"], strict=True))
        return vehicle, fuzzy.FuzzyParams(
            centres=centres,
            widths=widths,
            rule_outputs=out_scale * r["rule_outputs"],
            output_gain=seed.output_gain * jnp.exp(r["output_gain"]),
            input_scaling=seed.input_scaling * jnp.exp(r["input_scaling"]),
        )

    return Tunable(raw, free, to_params, FAMILY_GROUPS["fuzzy"])


def lqr_tunable(model: Model, spec: dict, free: tuple[str, ...]) -> Tunable:
    """LQR weights through the differentiable Riccati solution.

    ``weights: physical`` tunes the four acceptable-RMS scales (log-ratios to the seed);
    ``thesis`` and ``user`` tune the log-diagonals of Q and R. ``printed_gain`` is a fixed
    gain with no weights behind it and cannot be tuned.
    """
    n_x = 4 * model.n_corners
    if spec["weights"] == "printed_gain":
        raise ValueError("the printed thesis gain has no weights to tune")
    if spec["weights"] == "physical":
        names = ("body_acc", "susp_travel", "tire_deflection", "force")
        signature = inspect.signature(lqr.physical_weights).parameters
        defaults = {n: signature[n].default for n in names}
        seed = {n: spec[n] if spec.get(n) is not None else defaults[n] for n in names}
        raw = {"weights": jnp.zeros((len(names),))}

        def to_params(r, vehicle):
            scales = {n: seed[n] * jnp.exp(r["weights"][i]) for i, n in enumerate(names)}
            w = lqr.physical_weights(model, vehicle, **scales)
            return vehicle, lqr.LQRParams(lqr.lqr_gain(model, vehicle, *w))

    else:
        if spec["weights"] == "user":
            q0, r0 = jnp.asarray(spec["q_diag"]), jnp.asarray(spec["r_diag"])
        else:
            w0 = lqr.thesis_weights(model)
            q0, r0 = jnp.diag(w0.Q), jnp.diag(w0.R)
        raw = {"weights": jnp.zeros((n_x + model.n_corners,))}

        def to_params(r, vehicle):
            w = r["weights"]
            q = jnp.diag(q0 * jnp.exp(w[:n_x]))
            rr = jnp.diag(r0 * jnp.exp(w[n_x:]))
            return vehicle, lqr.LQRParams(lqr.lqr_gain(model, vehicle, q, rr))

    return Tunable(raw, free, to_params, FAMILY_GROUPS["lqr"])


def fuzzy_pd_tunable(params, free: tuple[str, ...]) -> Tunable:
    """Fuzzy PD scaling factors (log-ratios) and gain ranges.

    Each range is ``[lo, lo + span]``: ``lo = max(lo_seed + ref * raw, 0)`` with ``ref`` the
    seed's upper end, and ``span = span_seed * exp(raw)``; the seed point maps exactly to
    the seed values.
    """
    kp_ref, kd_ref = float(params.kp_max), float(params.kd_max)
    kp_span = float(params.kp_max - params.kp_min)
    kd_span = float(params.kd_max - params.kd_min)
    raw = {"scaling": jnp.zeros((2,)), "gain_ranges": jnp.zeros((4,))}

    def to_params(r, vehicle):
        s, g = jnp.exp(r["scaling"]), r["gain_ranges"]
        kp_min = jnp.maximum(params.kp_min + kp_ref * g[0], 0.0)
        kd_min = jnp.maximum(params.kd_min + kd_ref * g[2], 0.0)
        return vehicle, dataclasses.replace(
            params,
            psf=params.psf * s[0],
            dsf=params.dsf * s[1],
            kp_min=kp_min,
            kp_max=kp_min + kp_span * jnp.exp(g[1]),
            kd_min=kd_min,
            kd_max=kd_min + kd_span * jnp.exp(g[3]),
        )

    return Tunable(raw, free, to_params, FAMILY_GROUPS["fuzzy_pd"])


def preview_tunable(base: Tunable, gains, step: float, free: tuple[str, ...]) -> Tunable:
    """A preview-wrapped controller: the base's groups plus ``preview``, the gains ``g_j``
    (N/m) in units of ``PREVIEW_GAIN_DENSITY * step`` (unconstrained: either sign)."""
    if "preview" in base.raw:
        raise ValueError("the base controller already has a preview group")
    unit = PREVIEW_GAIN_DENSITY * float(step)
    raw = {**base.raw, "preview": jnp.asarray(gains) / unit}

    def to_params(r, vehicle):
        vehicle_, params = base.to_params({k: v for k, v in r.items() if k != "preview"}, vehicle)
        return vehicle_, PreviewParams(params, unit * r["preview"])

    return Tunable(raw, free, to_params, base.groups + ("preview",))


def make_tunable(spec: dict, params: Any, model: Model, free: tuple[str, ...]) -> Tunable:
    """The :class:`Tunable` for a validated ``controllers[i]`` entry and its seed params."""
    if has_preview(spec):
        base = make_tunable({**spec, "preview": None}, params.base, model, free)
        return preview_tunable(base, params.gains, spec["preview"]["step"], free)
    kind = spec["type"]
    if kind == "passive":
        return passive_tunable(free)
    if kind == "skyhook":
        return skyhook_tunable(params, free)
    if kind == "fuzzy":
        return fuzzy_tunable(params, free)
    if kind == "lqr":
        return lqr_tunable(model, spec, free)
    if kind == "fuzzy_pd":
        return fuzzy_pd_tunable(params, free)
    raise ValueError(f"controller type {kind!r} cannot be tuned")


def split(raw: dict, free: tuple[str, ...]) -> tuple[dict, dict]:
    """``(free part, fixed part)`` of a raw dict."""
    return {k: v for k, v in raw.items() if k in free}, {
        k: v for k, v in raw.items() if k not in free
    }


__all__ = [
    "FAMILY_GROUPS",
    "PREVIEW_GAIN_DENSITY",
    "Tunable",
    "family_groups",
    "has_preview",
    "make_tunable",
    "preview_tunable",
    "split",
]
