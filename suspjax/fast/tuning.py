"""The tuning loss on the batched core: a drop-in for :func:`suspjax.tuning.make_loss`.

``make_loss`` returns ``loss(free_raw, roads) -> (cost, terms)`` with the cost of
:mod:`suspjax.cost` accumulated inside the scan, so :func:`suspjax.tuning.make_step` and
:func:`suspjax.tuning.tune` (optax, checkpoints, plateau stop) run unchanged on it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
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


def make_stacked_loss(
    model: FastModel,
    controller: FastController,
    tunable: Tunable,
    vehicle: Any,
    dt: float,
    cost: CostSpec,
    **options,
) -> Callable:
    """``loss(free_stacked, roads) -> (costs, terms)``: :func:`make_loss` for ``S`` points of
    ``tunable`` at once, each on the same ``B`` roads (a screen's starts, :mod:`suspjax.screen`).

    ``free_stacked`` is the free part of a raw point with a leading axis of ``S`` points;
    ``costs`` is ``(S,)``, each point's :func:`make_loss` cost (infinite where one of its
    roads diverged), ``terms`` ``{term: (S,)}``. The ``S B`` runs are one batch of the
    batched core (``batch_params``: one parameter set per run), so a step over every
    point runs one program: at the front axle's 11 starts × 16 roads a tuning step of
    every start took 0.22–0.32 of the time of 11 single-start steps (docs/PERFORMANCE.md,
    run 40). The tunable may not map its raw point to the vehicle (a fuzzy tunable's
    vehicle is fixed; ``jax.vmap`` refuses one that maps it).
    """
    options = {"checkpoint": "adjoint", **options}
    _, fixed = split(tunable.raw, tunable.free)

    def loss(free_stacked, roads):
        n_sets = jax.tree_util.tree_leaves(free_stacked)[0].shape[0]
        n_roads = roads.shape[0]
        vehicle_, params = jax.vmap(
            lambda free: tunable.to_params({**fixed, **free}, vehicle), out_axes=(None, 0)
        )(free_stacked)
        # run k = s B + b: point s on road b
        params = jax.tree_util.tree_map(lambda x: jnp.repeat(x, n_roads, axis=0), params)
        runs = jnp.tile(roads, (n_sets,) + (1,) * (roads.ndim - 1))
        result = simulate(
            model,
            vehicle_,
            controller,
            params,
            runs,
            dt,
            metrics=False,
            cost=cost,
            batch_params=True,
            **options,
        )
        means = {k: jnp.mean(v.reshape(n_sets, n_roads), axis=1) for k, v in result.cost.items()}
        diverged = jnp.any(result.diverged.reshape(n_sets, n_roads), axis=1)
        total = jnp.where(diverged, jnp.inf, means["total"])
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
