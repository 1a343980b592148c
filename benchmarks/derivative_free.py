"""How many closed-loop simulations a derivative-free optimiser needs for the same held-out cost.

CMA-ES (the ``cma`` package; MATLAB's ``tunefis`` offers GA and PSO, the same family) tunes
the same 48 raw FLC parameters (suspjax.parameterise's fuzzy parameterisation, from the
thesis seed, step size 0.3 raw units) against the same cost: each generation draws a fresh
batch of 16 training roads × 3 s (as a gradient step does) shared by the whole population,
which is simulated in one batched call (suspjax.fast, ``batch_params``). Every few
generations the current mean is scored on the held-out roads (not counted). The target is
the held-out cost the gradient tuner reached (benchmarks/results/tuning.json, run it first);
the budget is 40× the gradient tuner's simulations.

    python benchmarks/derivative_free.py [--quick] [--flag]
"""

from __future__ import annotations

import json
import sys
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={})

import cma  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import RESULTS, machine, write_json  # noqa: E402
from tuning import heldout_cost, setup_config  # noqa: E402

from suspjax import fast  # noqa: E402


def main():
    s = setup_config()
    tuned = json.loads((RESULTS / "tuning.json").read_text())
    grad_row = tuned["rows"][0]
    target = grad_row["heldout_cost"]
    grad_sims = grad_row["simulations"]
    budget = (10 if OPTS["quick"] else 40) * grad_sims
    tunable, dt, train = s["tunable"], s["dt"], s["train"]
    leaves, treedef = jax.tree_util.tree_flatten(tunable.raw)
    sizes = [int(np.size(x)) for x in leaves]
    shapes = [np.shape(x) for x in leaves]
    x0 = np.concatenate([np.ravel(np.asarray(x, np.float64)) for x in leaves])

    def unflatten(vec):
        parts, i = [], 0
        for n, shape in zip(sizes, shapes, strict=True):
            parts.append(
                jnp.asarray(vec[..., i : i + n].reshape(vec.shape[:-1] + shape), jnp.float32)
            )
            i += n
        return jax.tree_util.tree_unflatten(treedef, parts)

    controller = fast.fuzzy_controller()

    @jax.jit
    def population_cost(raws, key):
        roads = s["setup"].sample_roads(key)  # the tuner's training roads
        pop = raws.shape[0]
        params = jax.vmap(lambda r: tunable.to_params(r, s["vehicle"])[1])(unflatten(raws))
        params = jax.tree_util.tree_map(lambda x: jnp.repeat(x, train["batch"], axis=0), params)
        tiled = jnp.tile(roads, (pop, 1, 1))
        result = fast.simulate(
            s["fmodel"],
            s["vehicle"],
            controller,
            params,
            tiled,
            dt,
            metrics=False,
            cost=s["cost"],
            batch_params=True,
        )
        return result.cost["total"].reshape(pop, train["batch"]).mean(axis=1)

    es = cma.CMAEvolutionStrategy(x0, 0.3, {"seed": 1, "verbose": -9})
    key = jax.random.PRNGKey(12345)
    sims, generation, history, reached = 0, 0, [], None
    t0 = time.perf_counter()
    while sims < budget:
        candidates = np.asarray(es.ask())
        costs = np.asarray(
            population_cost(
                jnp.asarray(candidates, jnp.float32), jax.random.fold_in(key, generation)
            )
        )
        es.tell(list(candidates), list(costs.astype(float)))
        sims += len(candidates) * train["batch"]
        generation += 1
        if generation % 5 == 0:
            mean = unflatten(np.asarray(es.mean))
            held = heldout_cost(s, tunable.to_params(mean, s["vehicle"])[1])
            history.append(
                {
                    "generation": generation,
                    "simulations": sims,
                    "heldout_cost": held,
                    "best_train": float(np.min(costs)),
                }
            )
            print(history[-1], flush=True)
            if held <= target:
                reached = sims
                break
    wall = time.perf_counter() - t0
    payload = {
        "machine": machine(),
        "options": OPTS,
        "optimiser": f"CMA-ES (cma {cma.__version__})",
        "popsize": int(es.popsize),
        "dimension": int(x0.size),
        "sigma0": 0.3,
        "target_heldout_cost": target,
        "gradient_simulations": grad_sims,
        "gradient_steps": grad_row["steps"],
        "budget_simulations": budget,
        "simulations_to_target": reached,
        "best_heldout": min(h["heldout_cost"] for h in history),
        "ratio_vs_gradient": (reached or sims) / grad_sims,
        "reached": reached is not None,
        "wall_s": wall,
        "history": history,
    }
    write_json("derivative_free", payload)
    verdict = (
        f"reached at {reached} simulations"
        if reached
        else f"not reached within {sims} simulations (best held-out {payload['best_heldout']:.4f})"
    )
    print(
        f"CMA-ES: target {target:.4f}: {verdict}; gradient tuner: {grad_sims} simulations "
        f"-> ratio {'' if reached else '> '}{payload['ratio_vs_gradient']:.1f}"
    )


if __name__ == "__main__":
    main()
