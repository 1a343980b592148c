"""The tuning cost: a weighted sum of normalised ride, handling, travel and effort terms.

For one road,

    J = w_ride     * ride     / ride_ref
      + w_handling * handling / handling_ref
      + w_travel   * travel   / travel_ref
      + w_effort   * effort   / force_scale
      + w_travel_penalty * mean(relu(|z_s - z_u| - travel_limit)^2) / travel_limit^2
      + w_force_penalty  * mean(relu(|u| - force_limit)^2) / force_limit^2

with ride the Wk-weighted RMS body acceleration (m/s²), handling the RMS dynamic
tire load over static load (-), travel the RMS suspension deflection (m) and effort
the RMS actuator force (N), each averaged over the corners. The references are the
seed passive suspension's values on the same training roads (so a passive
suspension scores ``w_ride + w_handling + w_travel``) and ``force_scale`` (N) for
effort, which is zero for a passive suspension. The penalties are C¹ (squared hinge),
so the optimiser feels a limit before the metric crosses it. The batch cost is the
mean over roads. Every term is finite for any finite simulation (safe RMS).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from suspjax.iso2631 import wk_filter
from suspjax.metrics import safe_rms

TERMS = ("ride", "handling", "travel", "effort", "travel_penalty", "force_penalty")


class CostWeights(NamedTuple):
    """Weights of the cost terms (dimensionless)."""

    ride: float = 1.0
    handling: float = 1.0
    travel: float = 0.5
    effort: float = 0.1
    travel_penalty: float = 10.0
    force_penalty: float = 10.0


class CostReferences(NamedTuple):
    """Normalisers: ride in m/s², handling dimensionless, travel in m, forces in N."""

    ride: float
    handling: float
    travel: float
    force_scale: float = 1000.0


class CostSpec(NamedTuple):
    """Everything the cost needs besides the simulation (static for jit)."""

    weights: CostWeights
    references: CostReferences
    travel_limit: float = 0.1
    force_limit: float = 3000.0
    skip: float = 0.0


def _skip(x, skip: float, dt: float):
    return x[int(round(skip / dt)) :]


def raw_terms(outputs: dict, static_tire_load, dt: float, skip: float = 0.0) -> dict:
    """Un-normalised ride, handling, travel and effort of ONE road (corner means)."""
    acc = outputs["body_acc"]
    ride = safe_rms(_skip(wk_filter(acc, dt), skip, dt))
    handling = safe_rms(_skip(outputs["tire_load"] / static_tire_load[None, :], skip, dt))
    travel = safe_rms(_skip(outputs["susp_deflection"], skip, dt))
    effort = safe_rms(_skip(outputs["force"], skip, dt))
    return {
        "ride": jnp.mean(ride),
        "handling": jnp.mean(handling),
        "travel": jnp.mean(travel),
        "effort": jnp.mean(effort),
    }


def cost_terms(outputs: dict, static_tire_load, dt: float, spec: CostSpec) -> dict:
    """The normalised, weighted terms of ONE road and their sum under ``"total"``."""
    raw = raw_terms(outputs, static_tire_load, dt, spec.skip)
    ref, w = spec.references, spec.weights
    defl = _skip(outputs["susp_deflection"], spec.skip, dt)
    force = _skip(outputs["force"], spec.skip, dt)
    over_travel = jax.nn.relu(jnp.abs(defl) - spec.travel_limit) / spec.travel_limit
    over_force = jax.nn.relu(jnp.abs(force) - spec.force_limit) / spec.force_limit
    terms = {
        "ride": w.ride * raw["ride"] / ref.ride,
        "handling": w.handling * raw["handling"] / ref.handling,
        "travel": w.travel * raw["travel"] / ref.travel,
        "effort": w.effort * raw["effort"] / ref.force_scale,
        "travel_penalty": w.travel_penalty * jnp.mean(over_travel**2),
        "force_penalty": w.force_penalty * jnp.mean(over_force**2),
    }
    terms["total"] = sum(terms[t] for t in TERMS)
    return terms


def batch_cost(outputs: dict, static_tire_load, dt: float, spec: CostSpec) -> tuple[Any, dict]:
    """Mean cost over a batch of roads (outputs with a leading road axis), and its terms."""
    terms = jax.vmap(lambda o: cost_terms(o, static_tire_load, dt, spec))(outputs)
    means = {k: jnp.mean(v) for k, v in terms.items()}
    return means["total"], means


def references_from(
    outputs: dict, static_tire_load, dt: float, *, skip: float = 0.0, force_scale: float = 1000.0
) -> CostReferences:
    """Normalisers from a (passive) batch of runs: the batch means of the raw terms."""
    raw = jax.vmap(lambda o: raw_terms(o, static_tire_load, dt, skip))(outputs)
    return CostReferences(
        ride=float(jnp.mean(raw["ride"])),
        handling=float(jnp.mean(raw["handling"])),
        travel=float(jnp.mean(raw["travel"])),
        force_scale=float(force_scale),
    )
