"""The tuning loss on the batched core: a drop-in for :func:`suspjax.tuning.make_loss`.

``make_loss`` returns ``loss(free_raw, roads) -> (cost, terms)`` with the cost of
:mod:`suspjax.cost` accumulated inside the scan, so :func:`suspjax.tuning.make_step` and
:func:`suspjax.tuning.tune` (optax, checkpoints, plateau stop) run unchanged on it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax.numpy as jnp

from suspjax.cost import TERMS, CostReferences, CostSpec, CostWeights
from suspjax.fast.controllers import FastController
from suspjax.fast.core import simulate
from suspjax.fast.models import FastModel
from suspjax.parameterise import Tunable, split


def make_loss(
    model: FastModel,
    controller: FastController,
    tunable: Tunable,
    vehicle: Any,
    dt: float,
    cost: CostSpec,
    **options,
) -> Callable:
    """``loss(free_raw, roads) -> (mean cost, mean terms)``; ``options`` go to
    :func:`suspjax.fast.simulate` (``chunk``, ``checkpoint``, ``block_size`` ...).

    ``checkpoint`` defaults to ``"adjoint"`` here (``simulate``'s default is ``"step"``):
    the same carry-only memory, and the gradient's forward pass runs the plain primal step:
    the front-axle tuning gradient 6 % faster (``benchmarks/gradient.py --cpu-threads 1``,
    interleaved rows; docs/PERFORMANCE.md, attempts 35, 51)."""
    options = {"checkpoint": "adjoint", **options}
    _, fixed = split(tunable.raw, tunable.free)

    def loss(free_raw, roads):
        vehicle_, params = tunable.to_params({**fixed, **free_raw}, vehicle)
        result = simulate(
            model, vehicle_, controller, params, roads, dt, metrics=False, cost=cost, **options
        )
        means = {k: jnp.mean(v) for k, v in result.cost.items()}
        # As suspjax.tuning.make_loss: a diverged road makes the cost infinite (the tuner
        # then skips the step).
        total = jnp.where(jnp.any(result.diverged), jnp.inf, means["total"])
        return total, {k: means[k] for k in TERMS}

    return loss


def raw_terms(
    model: FastModel,
    vehicle: Any,
    controller: FastController,
    params: Any,
    roads,
    dt: float,
    *,
    skip: float = 0.0,
    **options,
) -> dict:
    """Per-road un-normalised ride, handling, travel, effort (as :func:`suspjax.cost.raw_terms`)."""
    unit = CostSpec(
        weights=CostWeights(1.0, 1.0, 1.0, 1.0, 0.0, 0.0),
        references=CostReferences(1.0, 1.0, 1.0, 1.0),
        skip=skip,
    )
    result = simulate(
        model, vehicle, controller, params, roads, dt, metrics=False, cost=unit, **options
    )
    return {k: result.cost[k] for k in ("ride", "handling", "travel", "effort")}


def references_from(
    model: FastModel,
    vehicle: Any,
    controller: FastController,
    params: Any,
    roads,
    dt: float,
    *,
    skip: float = 0.0,
    force_scale: float = 1000.0,
    **options,
) -> CostReferences:
    """Cost normalisers from a batch of runs (as :func:`suspjax.cost.references_from`)."""
    raw = raw_terms(model, vehicle, controller, params, roads, dt, skip=skip, **options)
    return CostReferences(
        ride=float(jnp.mean(raw["ride"])),
        handling=float(jnp.mean(raw["handling"])),
        travel=float(jnp.mean(raw["travel"])),
        force_scale=float(force_scale),
    )
