"""Is the gradient tuner's plateau the cost's minimum? Its end against a CMA-ES mean that
scored lower, on fresh roads, along the line between them, and from other starts.

Runs 31-32 had a few CMA-ES seeds end well below every gradient tuner's held-out cost
(run 32: seed 10 at 2 roads per candidate, 2.4395, against 2.4536-2.4546 for the config's
16-road gradient tuner's five road streams in run 31). This script asks
whether that is a lucky score on the 8 held-out roads or a lower region of the cost, and
whether the gradient tuner can get there:

1. the config's gradient tuner (``python -m suspjax.tune``'s adam on configs/front_axle.yaml,
   its training roads) and CMA-ES seed ``--cma-seed`` (default 10) at ``--cma-batch`` roads
   per candidate (default 2) for ``--cma-budget`` simulations (default 24 000: run 32's
   run, which this reproduces; benchmarks/_cma.py), each scored on the held-out roads and
   on ``--fresh-batches`` × 16 fresh roads (default 32: 512 roads × 3 s, from
   ``PRNGKey(777)``, apart from both tuners' roads), with the paired difference's standard
   error (the same roads for every controller);
2. the cost on the first 128 of those roads (64 with ``--quick``) along the straight line
   from the gradient tuner's raw parameters (t = 0) to CMA-ES's (t = 1), t from -0.2 to
   1.2;
3. the config's gradient tuner again from CMA-ES's mean (does it stay there?), from the
   thesis seed with CMA-ES's input scalings and output gain (do they alone take
   the tuner there?) and from ``--starts`` (default 8) random starts, the thesis seed plus N(0, 1)
   in every raw parameter (numpy's ``default_rng(k)``), each scored as in 1;
4. with ``--groups``, the tuner again from the thesis seed with CMA-ES's centres, widths or
   rule outputs alone, with all of its groups but one of those, and with all but its
   scalings and gain (which groups take the tuner to CMA-ES's region?);
5. with ``--schedules``, the tuner from the thesis seed with more steps or a larger
   learning rate (:data:`SCHEDULES`; the config's cosine schedule, clip and plateau test):
   is its end from the thesis seed a step limit rather than the bottom of its basin?
6. with ``--handoff N1,N2,...``, the tuner from CMA-ES's mean after N1, N2, ... of its
   simulations (a CMA-ES stage, then the gradient tuner: from how early does the mean's
   region hold?).

Prints the tables and writes ``basins.json``. ``--quick``: CMA-ES for 3 000 simulations,
2 starts, 4 × 16 fresh roads (a check that the script runs, not a result).

    python benchmarks/basins.py [--quick] [--cma-seed N] [--cma-batch N] [--cma-budget N]
        [--starts N] [--fresh-batches N] [--groups] [--schedules] [--handoff N1,N2,...]
"""

from __future__ import annotations

import contextlib
import io
import sys
import time

from _common import int_list_option, int_option, setup  # noqa: I001

OPTS = setup(
    sys.argv[1:],
    doc=__doc__,
    options={
        "--cma-seed": 1,
        "--cma-batch": 1,
        "--cma-budget": 1,
        "--starts": 1,
        "--fresh-batches": 1,
        "--groups": 0,
        "--schedules": 0,
        "--handoff": 1,
    },
)
QUICK = OPTS["quick"]
CMA_SEED = int_option(sys.argv[1:], "--cma-seed") or 10
CMA_BATCH = int_option(sys.argv[1:], "--cma-batch") or 2
CMA_BUDGET = int_option(sys.argv[1:], "--cma-budget") or (3_000 if QUICK else 24_000)
STARTS = int_option(sys.argv[1:], "--starts", minimum=0)
STARTS = (2 if QUICK else 8) if STARTS is None else STARTS
FRESH_BATCHES = int_option(sys.argv[1:], "--fresh-batches") or (4 if QUICK else 32)
GROUPS = "--groups" in sys.argv[1:]
SCHEDULES_ON = "--schedules" in sys.argv[1:]
HANDOFF = sorted(int_list_option(sys.argv[1:], "--handoff", []))
if HANDOFF and not 0 < HANDOFF[0] <= HANDOFF[-1] < CMA_BUDGET:
    raise SystemExit(
        f"--handoff {','.join(map(str, HANDOFF))}: allowed are simulation counts > 0 and "
        f"below --cma-budget ({CMA_BUDGET})"
    )
#: The raw groups that the start "the seed with CMA-ES's scalings and gain" takes from
#: CMA-ES's mean (the others are the thesis seed's).
SCALES = ("input_scaling", "output_gain")
#: ``--groups``: the FLC's raw groups taken from CMA-ES's mean one at a time, and all but
#: one at a time (suspjax.parameterise's fuzzy groups; SCALES counts as one).
GROUP_SETS = (("centres",), ("widths",), ("rule_outputs",))
#: ``--schedules``: (steps, peak learning rate) for the tuner from the thesis seed; the
#: config's is (150, 0.05).
SCHEDULES = ((300, 0.05), (600, 0.05), (150, 0.1), (150, 0.2), (300, 0.2))
#: The line's points, in units of the step from the gradient tuner's end to CMA-ES's.
LINE = tuple(round(-0.2 + 0.1 * i, 1) for i in range(15))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _cma import cma_run, heldout_scorer, population_cost_fn, with_train_batch  # noqa: E402
from _common import machine, table, write_json  # noqa: E402
from jax.flatten_util import ravel_pytree  # noqa: E402
from tuning import FRESH_KEY, fresh_road_batches, road_costs, setup_config, tuning_loss  # noqa: E402

from suspjax.parameterise import FAMILY_GROUPS  # noqa: E402
from suspjax.tuning import tune  # noqa: E402


def fresh_cost_fn(s):
    """``(raw, first) -> (roads,)`` costs on the fresh roads (FRESH_BATCHES × the config's
    16 × 3 s; the first ``first`` batches of them)."""

    def costs(raw, roads):
        return road_costs(s, s["tunable"].to_params(raw, s["vehicle"])[1], roads)

    one_batch = jax.jit(costs)  # compiled once, for a batch of 16 roads
    batches = fresh_road_batches(s, FRESH_BATCHES)

    def fresh(raw, first: int = FRESH_BATCHES):  # the first ``first`` batches only
        return np.concatenate([np.asarray(one_batch(raw, b)) for b in batches[:first]])

    return fresh


def tuned(s, loss, raw, opt=None) -> tuple[dict, int, str]:
    """The config's gradient tuner (or ``opt``) from ``raw`` (its training roads, quietly)."""
    with contextlib.redirect_stderr(io.StringIO()):  # tune's progress line
        result = tune(
            s["tunable"]._replace(raw=raw),
            loss,
            s["setup"].sample_roads,
            s["opt"] if opt is None else opt,
            key=s["key"],
            vehicle=s["vehicle"],
        )
    return result.raw, len(result.history), result.stopped


def described(name, raw, score, fresh, reference) -> dict:
    """One controller's scores: held-out, fresh roads' mean, paired difference to
    ``reference`` (fresh-road costs) and its standard error, its scalings and its raw
    parameters."""
    costs = fresh(raw)
    diff = costs - reference
    return {
        "controller": name,
        "heldout_cost": score(raw),
        "fresh_mean": float(costs.mean()),
        "fresh_minus_gradient": float(diff.mean()),
        "difference_sem": float(diff.std(ddof=1) / np.sqrt(diff.size)),
        "input_scaling_raw": [float(v) for v in np.asarray(raw["input_scaling"])],
        "output_gain_raw": float(raw["output_gain"]),
        # every raw group (suspjax.parameterise), so a row's controller can be rebuilt
        "raw": jax.tree.map(lambda v: np.asarray(v).tolist(), raw),
    }


def main():
    started = time.perf_counter()
    s = setup_config()
    loss = tuning_loss(s)
    score = heldout_scorer(s)
    fresh = fresh_cost_fn(s)
    x_seed, unravel = ravel_pytree(s["tunable"].raw)

    t0 = time.perf_counter()
    raw_gradient, steps, stopped = tuned(s, loss, s["tunable"].raw)
    gradient_wall = time.perf_counter() - t0
    cs = with_train_batch(s, CMA_BATCH)
    cs["population_cost"] = population_cost_fn(cs)
    cma = cma_run(
        cs, score, CMA_SEED, target=-np.inf, budget=CMA_BUDGET, score_every=1, keep_at=HANDOFF
    )
    raw_cma = unravel(jnp.asarray(cma["final_mean"], x_seed.dtype))  # (_cma's dtype too)

    reference = fresh(raw_gradient)
    rows = [
        described("thesis seed", s["tunable"].raw, score, fresh, reference),
        {
            **described("gradient tuner (the config's)", raw_gradient, score, fresh, reference),
            "steps": steps,
            "stopped": stopped,
        },
        {
            **described(
                f"CMA-ES seed {CMA_SEED}, {CMA_BATCH} roads", raw_cma, score, fresh, reference
            ),
            "steps": cma["generations"],
            "stopped": f"budget {CMA_BUDGET}",
        },
    ]

    def tuned_row(name, start, opt=None, start_cost=True, **extra) -> dict:
        """The tuner (``opt``: None, the config's) from ``start``, described as a row."""
        raw, steps, stopped = tuned(s, loss, start, opt)
        row = described(name, raw, score, fresh, reference)
        if start_cost:
            row["start_heldout_cost"] = score(start)
        return {**row, **extra, "steps": steps, "stopped": stopped}

    rows.append(tuned_row("gradient tuner from CMA-ES's mean", raw_cma, start_cost=False))
    # only the scalings and the gain of CMA-ES's mean, the rest the thesis seed's
    scaled = {k: raw_cma[k] if k in SCALES else v for k, v in s["tunable"].raw.items()}
    rows.append(tuned_row("gradient tuner from the seed with CMA-ES's scalings and gain", scaled))
    if GROUPS:
        every = (*(g for g in FAMILY_GROUPS["fuzzy"] if g not in SCALES), *SCALES)
        sets = [*GROUP_SETS, *(tuple(g for g in every if g not in one) for one in GROUP_SETS)]
        for taken in [*sets, tuple(g for g in every if g not in SCALES)]:
            start = {k: raw_cma[k] if k in taken else v for k, v in s["tunable"].raw.items()}
            name = f"gradient tuner from the seed with CMA-ES's {' + '.join(taken)}"
            rows.append(tuned_row(name, start))
    for n in HANDOFF:
        simulations, mean = cma["means_at"][n]
        start = unravel(jnp.asarray(mean, x_seed.dtype))
        name = f"gradient tuner from CMA-ES's mean after {simulations} simulations"
        rows.append(tuned_row(name, start, handoff_simulations=simulations))
    for steps_limit, rate in SCHEDULES if SCHEDULES_ON else ():
        opt = s["opt"]._replace(steps=steps_limit, learning_rate=rate)
        name = f"gradient tuner from the thesis seed, {steps_limit} steps at {rate}"
        rows.append(tuned_row(name, s["tunable"].raw, opt, start_cost=False))
    for k in range(STARTS):
        noise = np.random.default_rng(k).normal(size=x_seed.shape)
        start = unravel(x_seed + jnp.asarray(noise, x_seed.dtype))
        rows.append(tuned_row(f"gradient tuner from start {k}", start))

    # the line from the gradient tuner's end to CMA-ES's, on the first 128 fresh roads
    x_gradient = ravel_pytree(raw_gradient)[0]
    x_cma = ravel_pytree(raw_cma)[0]
    line_batches = min(8, FRESH_BATCHES)
    line_roads = line_batches * reference.size // FRESH_BATCHES
    line = [
        {
            "t": t,
            "fresh_mean": float(
                fresh(unravel(x_gradient + t * (x_cma - x_gradient)), line_batches).mean()
            ),
        }
        for t in LINE
    ]
    payload = {
        "machine": machine(),
        "options": {
            **OPTS,
            "cma_seed": CMA_SEED,
            "cma_batch": CMA_BATCH,
            "cma_budget": CMA_BUDGET,
            "starts": STARTS,
            "schedules": [list(x) for x in SCHEDULES] if SCHEDULES_ON else [],
            "handoff": HANDOFF,
            "fresh_roads": int(reference.size),
            "fresh_batches": FRESH_BATCHES,
            "fresh_key": FRESH_KEY,
            "line_roads": line_roads,
        },
        "wall_s": time.perf_counter() - started,  # the whole run, as far as here
        "gradient_wall_s": gradient_wall,
        "cma_wall_s": cma["wall_s"],
        "cma_best_heldout": cma["best_heldout"],
        "controllers": rows,
        "line": line,
        "cma_history": cma["history"],
    }
    write_json("basins", payload)
    shown = [
        {
            **r,
            "heldout_cost": f"{r['heldout_cost']:.4f}",
            "fresh_mean": f"{r['fresh_mean']:.4f}",
            "difference": f"{r['fresh_minus_gradient']:+.4f} ± {r['difference_sem']:.4f}",
            "scalings": ", ".join(f"{v:+.2f}" for v in r["input_scaling_raw"]),
            "gain": f"{r['output_gain_raw']:+.2f}",
        }
        for r in rows
    ]
    print(
        table(
            shown,
            [
                ("controller", "controller"),
                ("steps", "steps or generations"),
                ("stopped", "stopped by"),
                ("heldout_cost", "held-out cost (8 × 5 s)"),
                ("fresh_mean", f"fresh roads ({reference.size} × 3 s)"),
                ("difference", "minus the gradient tuner's (± s.e.)"),
                ("scalings", "raw input scalings"),
                ("gain", "raw output gain"),
            ],
        )
    )
    print(
        table(
            [{"t": p["t"], "fresh_mean": f"{p['fresh_mean']:.4f}"} for p in line],
            [
                ("t", "t (0: gradient tuner, 1: CMA-ES)"),
                ("fresh_mean", f"cost, {line_roads} fresh roads"),
            ],
        )
    )
    print(
        f"{payload['wall_s']:.0f} s in all; gradient tuner {gradient_wall:.1f} s; "
        f"CMA-ES {cma['generations']} generations, "
        f"{CMA_BUDGET} simulations, {cma['wall_s']:.1f} s, best held-out score "
        f"{cma['best_heldout']:.4f}"
    )


if __name__ == "__main__":
    main()
