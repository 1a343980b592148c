"""CMA-ES on configs/front_axle.yaml's FLC, shared by derivative_free.py and basins.py.

CMA-ES (the ``cma`` package) moves the 48 raw parameters of suspjax.parameterise's fuzzy
parameterisation from the config's FLC seed (the thesis preset, or benchmarks/tuning.py's
``setup_config(seed_from)``), step size 0.3 raw units, its default population
(15). Each generation's population is simulated in one batched call (suspjax.fast,
``batch_params``) on one batch of training roads it shares, drawn from
``fold_in(PRNGKey(12345), generation)``; its mean is scored on the config's held-out
roads. ``s`` is benchmarks/tuning.py's ``setup_config()`` (with ``s["batch"]`` and
``s["population_cost"]`` set: :func:`with_train_batch`, :func:`population_cost_fn`).
"""

from __future__ import annotations

import time

import cma
import jax
import jax.numpy as jnp
import numpy as np
from _common import first_reaching
from jax.flatten_util import ravel_pytree
from tuning import heldout_total

from suspjax import fast
from suspjax.parameterise import split
from suspjax.tune_setup import road_sampler


def with_train_batch(s: dict, batch: int) -> dict:
    """``s`` with ``batch`` training roads per step or candidate (the config's duration and
    road options; the cost and its references stay the config's)."""
    sampler = road_sampler(
        s["train"]["duration"], s["dt"], batch, s["setup"].road_options, s["setup"].dtype
    )
    return {**s, "batch": batch, "setup": s["setup"]._replace(sample_roads=sampler)}


def heldout_scorer(s):
    """``raw -> held-out cost`` (tuning.py's, from the raw parameters), jitted once: it is
    scored thousands of times here."""
    score = jax.jit(lambda raw: heldout_total(s, s["tunable"].to_params(raw, s["vehicle"])[1]))
    return lambda raw: float(score(raw))


def cma_run(s, score, seed: int, target: float, budget: int, score_every: int = 1, keep_at=()):
    """CMA-ES from the seed FLC (``s["tunable"].raw``) for ``budget`` simulations, its
    mean scored on the held-out roads every ``score_every`` generations (and at the
    budget's end); where that score first reached ``target``, and the mean it ended with
    (``final_mean``: the raw parameters, flattened by ``ravel_pytree``). ``keep_at``:
    simulation counts at which to keep the mean too (``means_at``: ``{n: (simulations,
    mean)}``, after the first generation that brings the count to ``n`` or more)."""
    if split(s["tunable"].raw, s["tunable"].free)[1]:  # CMA-ES moves every raw leaf
        raise SystemExit("CMA-ES: the gradient tuner holds some parameters fixed")
    x0, unravel = ravel_pytree(s["tunable"].raw)
    dtype = x0.dtype  # the simulation's (the config's float32)
    x0 = np.asarray(x0, np.float64)
    es = cma.CMAEvolutionStrategy(x0, 0.3, {"seed": seed, "verbose": -9})
    key = jax.random.PRNGKey(12345)
    sims, generation, history, means_at = 0, 0, [], {}
    t0 = time.perf_counter()
    while sims < budget:
        candidates = np.asarray(es.ask())
        costs = np.asarray(
            s["population_cost"](
                jnp.asarray(candidates, dtype), jax.random.fold_in(key, generation)
            )
        )
        es.tell(list(candidates), list(costs.astype(float)))
        sims += len(candidates) * s["batch"]
        generation += 1
        for n in keep_at:
            if sims >= n and n not in means_at:
                means_at[n] = (sims, [float(v) for v in es.mean])
        if generation % score_every == 0 or sims >= budget:  # and the budget's end
            held = score(unravel(jnp.asarray(es.mean, dtype)))
            history.append(
                {
                    "generation": generation,
                    "simulations": sims,
                    "heldout_cost": held,
                    "best_train": float(np.min(costs)),
                }
            )
    reached = first_reaching(history, target)  # the run goes on, to the budget
    return {
        "seed": seed,
        "popsize": int(es.popsize),
        "dimension": int(x0.size),
        "generations": generation,
        "simulations_to_target": reached,
        "simulations_run": sims,
        "reached": reached is not None,
        "best_heldout": min(h["heldout_cost"] for h in history),
        "final_heldout": history[-1]["heldout_cost"],
        "wall_s": time.perf_counter() - t0,
        "final_mean": [float(v) for v in es.mean],
        **({"means_at": means_at} if keep_at else {}),
        "history": history,
    }


def population_cost_fn(s):
    """``(raws (pop, 48), key) -> (pop,)`` mean training cost, the population in one call."""
    controller = fast.fuzzy_controller()
    tunable, batch = s["tunable"], s["batch"]
    _, unravel = ravel_pytree(tunable.raw)

    @jax.jit
    def population_cost(raws, key):
        roads = s["setup"].sample_roads(key)  # the tuner's training roads
        pop = raws.shape[0]
        params = jax.vmap(lambda r: tunable.to_params(unravel(r), s["vehicle"])[1])(raws)
        params = jax.tree_util.tree_map(lambda x: jnp.repeat(x, batch, axis=0), params)
        tiled = jnp.tile(roads, (pop, 1, 1))
        result = fast.simulate(
            s["fmodel"],
            s["vehicle"],
            controller,
            params,
            tiled,
            s["dt"],
            metrics=False,
            cost=s["cost"],
            batch_params=True,
        )
        return result.cost["total"].reshape(pop, batch).mean(axis=1)

    return population_cost
