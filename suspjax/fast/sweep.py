"""Sweeps: roads × parameter sets × cost weightings, one batch axis sharded over every device.

Each (road, parameter set) pair is one closed-loop run; the pairs are the batch axis, split
over the devices by :mod:`suspjax.sharding`. The roads and the parameter sets are replicated
(each device gathers the ones its pairs need), so the input does not grow with the product.
The cost is linear in its weights, so every weighting comes from one run per pair: the
normalised terms are accumulated once (unit weights) and combined afterwards.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax import sharding
from suspjax.cost import TERMS, CostSpec, CostWeights
from suspjax.fast.controllers import FastController
from suspjax.fast.core import simulate
from suspjax.fast.models import FastModel


class SweepResult(NamedTuple):
    """``metrics``: ``{name: (R, P)}``; ``terms``: ``{term: (R, P)}`` normalised, unit weight;
    ``cost``: ``(R, P, W)``, the total cost under each weighting; ``diverged``: ``(R, P)``."""

    metrics: dict
    terms: dict
    cost: np.ndarray
    diverged: np.ndarray


def weights_matrix(weightings) -> np.ndarray:
    """``(W, len(TERMS))`` from a sequence of :class:`~suspjax.cost.CostWeights`."""
    return np.asarray([[getattr(w, t) for t in TERMS] for w in weightings], dtype=np.float64)


def sweep(
    model: FastModel,
    vehicle: Any,
    controller: FastController,
    param_sets: Any,
    roads,
    dt: float,
    cost: CostSpec,
    weightings=None,
    *,
    mesh=None,
    **options,
) -> SweepResult:
    """Every parameter set on every road, scored by metrics and by every cost weighting.

    Args:
        model, vehicle, controller, dt: as :func:`suspjax.fast.simulate`.
        param_sets: the controller's parameter pytree with a leading axis of ``P`` sets.
        roads: ``(R, 2 n_steps + 1, n_corners)``.
        cost: the cost's references, limits and ``skip`` (its weights are not used).
        weightings: ``W`` :class:`~suspjax.cost.CostWeights` (default: the defaults only).
        mesh: a :func:`suspjax.sharding.batch_mesh` (default: every device).
        **options: for :func:`suspjax.fast.simulate` (``skip``, ``travel_limit`` ...).
    """
    weightings = (CostWeights(),) if weightings is None else tuple(weightings)
    # host arrays stay on the host: sharding lays them out (each process its own devices')
    roads = roads if isinstance(roads, (jax.Array, np.ndarray)) else jnp.asarray(roads)
    n_roads = roads.shape[0]
    n_sets = jax.tree_util.tree_leaves(param_sets)[0].shape[0]
    unit = cost._replace(weights=CostWeights(*([1.0] * len(TERMS))))
    pairs = np.stack(np.meshgrid(np.arange(n_roads), np.arange(n_sets), indexing="ij"), -1)
    pairs = pairs.reshape(-1, 2).astype(np.int32)

    def run(index, all_roads, all_params):
        local_roads = all_roads[index[:, 0]]
        local_params = jax.tree_util.tree_map(lambda x: x[index[:, 1]], all_params)
        result = simulate(
            model,
            vehicle,
            controller,
            local_params,
            local_roads,
            dt,
            cost=unit,
            batch_params=True,
            **options,
        )
        return result.metrics, {t: result.cost[t] for t in TERMS}, result.diverged

    metrics, terms, diverged = sharding.to_host(
        sharding.sharded(run, mesh=mesh, n_batched=1)(pairs, roads, param_sets)
    )
    shape = (n_roads, n_sets)
    metrics = {k: v.reshape(shape) for k, v in metrics.items()}
    terms = {k: v.reshape(shape) for k, v in terms.items()}
    stacked = np.stack([terms[t] for t in TERMS], axis=-1)  # (R, P, T)
    total = stacked @ weights_matrix(weightings).T.astype(stacked.dtype)  # (R, P, W)
    return SweepResult(metrics, terms, total, diverged.reshape(shape))
