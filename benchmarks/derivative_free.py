"""How many closed-loop simulations a derivative-free optimiser needs for the held-out cost
the gradient tuner reaches, over several of its seeds.

Both tuners work on configs/front_axle.yaml's FLC (the 48 raw parameters of
suspjax.parameterise's fuzzy parameterisation, from the thesis seed or ``--seed-from``'s)
against the same cost,
each on a fresh batch of 16 training roads × 3 s per step or generation (``--train-batch N``:
N roads for both; the cost and its references stay the config's), and both have their
current parameters scored on the held-out roads (the config's ``iso_c_heldout``, 8 × 5 s;
not counted as simulations) after every ``--score-every`` steps or generations (default 1):

* **the gradient tuner**: ``python -m suspjax.tune``'s (suspjax.tuning.tune, the config's
  adam, schedule, clipping, plateau and 150 steps), run once; its steps are then replayed
  with the same step, compiled alike, to score the parameters after each (the replay's final
  parameters must equal tune's, bit for bit: ``replay_equals_tune``). The **target** is the
  held-out cost it ends with; its count is the simulations until its held-out cost first
  reaches the target (at most its steps × 16, or × N).
* **CMA-ES** (the ``cma`` package; MATLAB's ``tunefis`` offers GA and PSO, the same family),
  step size 0.3 raw units, its default population (15): each generation's population is
  simulated in one batched call (suspjax.fast, ``batch_params``) on one batch of training
  roads it shares, drawn from ``fold_in(PRNGKey(12345), generation)`` (benchmarks/_cma.py;
  the JSON records each seed's final mean, ``final_mean``). It runs once for
  each seed of ``--seeds`` (default 1,…,10). The seed is CMA-ES's own: the road stream is
  the same for every seed (the gradient tuner's first stream is the config's). Its count:
  the simulations until its mean's held-out cost first reaches the target. Each seed runs
  its whole budget, 40× the gradient tuner's run (10× with ``--quick``; ``--cma-budget N``:
  N simulations), and its mean's
  held-out cost after 10× the gradient tuner's simulations is read too (``AT_MULTIPLE``;
  the last score by then, and the mean of the last 5 against the gradient tuner's last 5;
  with ``--score-every N`` the last 5 scores span 5 N steps or generations). This asks
  whether CMA-ES, given 10× the simulations, does as well, which depends less on one
  score than a first crossing.

The gradient tuner also runs on ``--tuner-streams`` − 1 other training road streams
(default 5 in all: ``tuner_key``; the cost and its references stay the config's), each with
its own final held-out cost, which every CMA-ES seed's whole run is read against too
(``tuner_streams``): the spread on the gradient tuner's side.

The ratio is CMA-ES's count over the gradient tuner's, per seed; the summary gives their
minimum, median and maximum, at the target and at fractions of the gradient tuner's
improvement on the seed FLC's held-out cost (``LEVELS``: the gradient tuner creeps along its
plateau for most of its steps, so where on it the target falls moves the ratio most). Scored
every 5 generations (``--score-every 5``, what runs 1–26 did, with seed 1 only), a crossing
is found only to within 5 × 240 simulations, and a mean's held-out cost that dips below the
target between two scores is not seen.

``--lbfgs``: the gradient tuner is ``optimiser: lbfgs`` instead of the config's adam
(tuning.py's ``lbfgs_spec``: at most 60 steps, plateau patience 10, the config's min_delta), which
minimises the cost on one fixed batch of training roads (suspjax.tuning's
``make_lbfgs_step``) and runs one closed-loop simulation of the batch per line-search
trial: its count is the sum of its steps' ``evaluations`` × the batch, not its steps × the
batch. ``--lbfgs-warmup W`` (with ``--lbfgs``): its first W steps are adam's on fresh roads
(the config's learning rate, constant, and clip), then L-BFGS on the batch
``fold_in(key, W)`` (``warmup_steps``; the steps limit 60 + W). ``--no-cma``: run and
save only the gradient tuner's streams (CMA-ES is deterministic:
``derivative_free_batches.py`` reads such a run against another run's CMA-ES seeds at any
batch, so a second gradient optimiser needs no CMA-ES rerun).

``--seed-from FILE ENTRY``: both tuners start from ``ENTRY`` of the params.json ``FILE``
instead of the thesis preset (the config's ``flc`` loaded by ``params_from``: its raw
parameters in the loaded seed's own units, as ``python -m suspjax.tune`` tunes it; CMA-ES's
step size and population as above), e.g. run 36's narrow-set seeds
(benchmarks/narrow_seeds.py). The JSON records the entry and the file's SHA-256
(``options.seed_from``); derivative_free_batches.py pairs only runs from one seed.

A run pairs the two tuners at one batch; ``benchmarks/derivative_free_batches.py`` reads
saved runs at several batches against each other (each tuner at the batch that suits it).

    python benchmarks/derivative_free.py [--quick] [--seeds 1,2,3] [--score-every N]
        [--tuner-streams N] [--train-batch N] [--cma-budget N] [--lbfgs [--lbfgs-warmup W]]
        [--no-cma] [--seed-from FILE ENTRY] [--flag]
"""

from __future__ import annotations

import sys
import time

from _common import int_list_option, int_option, seed_from_option, setup  # noqa: I001

OPTS = setup(
    sys.argv[1:],
    doc=__doc__,
    options={
        "--seeds": 1,
        "--score-every": 1,
        "--tuner-streams": 1,
        "--train-batch": 1,
        "--cma-budget": 1,
        "--lbfgs": 0,
        "--lbfgs-warmup": 1,
        "--no-cma": 0,
        "--seed-from": 2,
    },
)


SEEDS = int_list_option(sys.argv[1:], "--seeds", list(range(1, 11)))
#: Fractions of the gradient tuner's improvement on the seed FLC's held-out cost at which
#: both counts are also read (1.0: the target itself).
LEVELS = (0.5, 0.8, 0.9, 0.95, 0.98, 0.99, 1.0)
#: CMA-ES's held-out cost is also read after this many times the gradient tuner's run.
AT_MULTIPLE = 10
SCORE_EVERY = int_option(sys.argv[1:], "--score-every") or 1
TUNER_STREAMS = int_option(sys.argv[1:], "--tuner-streams") or 5
#: Training roads per step (gradient) or per candidate and generation (CMA-ES); None: the
#: config's (16).
TRAIN_BATCH = int_option(sys.argv[1:], "--train-batch")
#: CMA-ES's budget in simulations per seed; None: 40x the gradient tuner's run (10x quick).
CMA_BUDGET = int_option(sys.argv[1:], "--cma-budget")
USE_LBFGS = "--lbfgs" in sys.argv[1:]
LBFGS_WARMUP = int_option(sys.argv[1:], "--lbfgs-warmup", minimum=0) or 0
if LBFGS_WARMUP and not USE_LBFGS:
    raise SystemExit(f"--lbfgs-warmup {LBFGS_WARMUP}: only with --lbfgs")
NO_CMA = "--no-cma" in sys.argv[1:]
#: ``(file, entry)``: both tuners start from this FLC seed instead of the thesis preset.
SEED_FROM = seed_from_option(sys.argv[1:])

import cma  # noqa: E402
import jax  # noqa: E402
import numpy as np  # noqa: E402
from _cma import cma_run, heldout_scorer, population_cost_fn, with_train_batch  # noqa: E402
from _common import first_reaching, heldout_by, machine, table, write_json  # noqa: E402
from tuning import lbfgs_spec, setup_config, tuning_loss  # noqa: E402

from suspjax.parameterise import split  # noqa: E402
from suspjax.tuning import OptimiserSpec, make_stepper, tune  # noqa: E402


def optimiser_label(spec: OptimiserSpec) -> str:
    """The gradient tuner's name in the JSON (and the batch reader's tables)."""
    warmup = f", warm-up {spec.warmup_steps}" if spec.warmup_steps else ""
    return spec.name + warmup


def run_options(s, cma: bool) -> dict:
    """The run's options as its JSON records them (``cma``: False for ``--no-cma``)."""
    return {
        **OPTS,
        "seeds": SEEDS if cma else [],
        "score_every": SCORE_EVERY,
        "tuner_streams": TUNER_STREAMS,
        "train_batch": s["batch"],
        "cma_budget": CMA_BUDGET,
        "gradient_optimiser": optimiser_label(s["opt"]),
        "cma": cma,
        # the seed both tuners start from: the loaded entry and its file's SHA-256
        # (derivative_free_batches.py pairs only runs from one seed); None: the thesis preset
        "seed_from": (
            f"{s['seed_from']['controller']} ({s['seed_from']['sha256']})"
            if s["seed_from"]
            else None
        ),
    }


def tuner_key(s, stream: int):
    """The gradient tuner's training-road key: the config's for stream 0 (what
    ``python -m suspjax.tune`` uses), ``fold_in(key, 10 000 + stream)`` for the others
    (beyond any step index below 10 000, which the tuner folds in; the cost and its
    references stay the config's, so every stream's held-out costs compare with
    CMA-ES's)."""
    return s["key"] if stream == 0 else jax.random.fold_in(s["key"], 10_000 + stream)


def replay_step(s):
    """``(loss, stepper)``: the step that tune compiles (same loss, optimiser, roads,
    options: suspjax.tuning.make_stepper), built once for every road stream's replay (the
    key and the step index are its arguments)."""
    loss = tuning_loss(s)
    return loss, make_stepper(loss, s["opt"], s["setup"].sample_roads, compiler_options="auto")


def gradient_run(s, score, replay, stream: int = 0):
    """The gradient tuner as python -m suspjax.tune runs it (on ``stream``'s training
    roads), then its steps replayed (``replay``: from :func:`replay_step`) with the held-out
    cost scored after every SCORE_EVERY of them."""
    loss, stepper = replay
    key = tuner_key(s, stream)
    t0 = time.perf_counter()
    result = tune(
        s["tunable"], loss, s["setup"].sample_roads, s["opt"], key=key, vehicle=s["vehicle"]
    )
    wall = time.perf_counter() - t0
    steps = len(result.history)
    free_raw, fixed = split(s["tunable"].raw, s["tunable"].free)
    opt_state = stepper.init(free_raw)
    curve = []
    sims = 0
    for index in range(steps):
        free_raw, opt_state, info = stepper.step(free_raw, opt_state, key, index)
        # one simulation of the batch per value-and-gradient evaluation (lbfgs: per trial)
        sims += int(info["evaluations"]) * s["batch"]
        if (index + 1) % SCORE_EVERY == 0 or index + 1 == steps:
            held = score({**fixed, **free_raw})
            curve.append({"step": index + 1, "simulations": sims, "heldout_cost": held})
    same = all(
        np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(
            jax.tree_util.tree_leaves({**fixed, **free_raw}),
            jax.tree_util.tree_leaves(result.raw),
            strict=True,
        )
    )
    if not same:  # then the curve is not the tuner's: stop before reading anything from it
        raise SystemExit("the replayed gradient steps did not end at tune's parameters")
    target = score(result.raw)
    last5 = float(np.mean([c["heldout_cost"] for c in curve[-5:]]))
    return {
        "stream": stream,
        "steps": steps,
        "stopped": result.stopped,
        "wall_s": wall,
        "heldout_cost": target,
        "heldout_last5": last5,  # its last 5 scores' mean, as CMA-ES's is read below
        "simulations_run": sims,
        "optimiser": optimiser_label(s["opt"]),
        "simulations_to_target": first_reaching(curve, target),
        "replay_equals_tune": bool(same),
        "curve": curve,
    }


def improvement_levels(seed_cost: float, grad: dict, rows: list[dict]) -> list[dict]:
    """For each fraction f of LEVELS, the held-out cost ``seed - f (seed - target)`` and the
    simulations each tuner needs to first reach it (from the scored curves), with CMA-ES's
    ratios over the seeds that reached it (``reached`` counts them; the headline ratio
    instead counts a seed that never reached the target at its whole budget)."""
    target = grad["heldout_cost"]
    out = []
    for fraction in LEVELS:
        cost = target if fraction == 1.0 else seed_cost - fraction * (seed_cost - target)

        grad_sims = first_reaching(grad["curve"], cost)
        counts = [first_reaching(r["history"], cost) for r in rows]
        # (a gradient run that never got this far, e.g. one ending above the seed's cost,
        # has no ratio)
        ratios = [n / grad_sims for n in counts if n is not None and grad_sims]
        out.append(
            {
                "fraction": fraction,
                "heldout_cost": cost,
                "gradient_simulations": grad_sims,
                "cma_simulations": counts,
                "reached": f"{len(ratios)} of {len(rows)}",
                "ratio_min": min(ratios, default=None),
                "ratio_median": float(np.median(ratios)) if ratios else None,
                "ratio_max": max(ratios, default=None),
            }
        )
    return out


def stream_summary(seed_cost: float, grad: dict, rows: list[dict]) -> dict:
    """One gradient tuner run (a road stream) against every CMA-ES seed's whole run: the
    ratios to first reach its final held-out cost (over the seeds that reached it), the
    levels, and how many seeds' last 5 scores by AT_MULTIPLE x its own run's simulations
    (fewer where it stopped on a plateau) are at or below its last 5."""
    levels = improvement_levels(seed_cost, grad, rows)
    at_target, at_99 = levels[-1], next(lv for lv in levels if lv["fraction"] == 0.99)
    at = AT_MULTIPLE * grad["simulations_run"]
    better = sum(
        float(np.mean(heldout_by(row["history"], at)[-5:])) <= grad["heldout_last5"] for row in rows
    )
    return {
        "stream": grad["stream"],
        "heldout_cost": grad["heldout_cost"],
        "heldout_last5": grad["heldout_last5"],
        "simulations_to_target": grad["simulations_to_target"],
        "ratio_min": at_target["ratio_min"],
        "ratio_median": at_target["ratio_median"],
        "ratio_max": at_target["ratio_max"],
        "ratio_median_99": at_99["ratio_median"],
        "reached": at_target["reached"],  # the seeds the three ratios are over
        "better": f"{better} of {len(rows)}",
        "levels": levels,
    }


def main():
    s = setup_config(SEED_FROM)
    s["batch"] = TRAIN_BATCH or s["train"]["batch"]
    if TRAIN_BATCH:  # both tuners' training batch; the cost and its references stay the config's
        s = with_train_batch(s, TRAIN_BATCH)
    if USE_LBFGS:
        s["opt"] = lbfgs_spec(s["opt"], LBFGS_WARMUP)
    s["population_cost"] = population_cost_fn(s)
    score = heldout_scorer(s)
    seed_cost = score(s["tunable"].raw)  # the seed FLC's, where both tuners start
    replay = replay_step(s)
    grads = [gradient_run(s, score, replay, stream) for stream in range(TUNER_STREAMS)]
    for g in grads:
        print({k: v for k, v in g.items() if k != "curve"}, flush=True)
    grad = grads[0]  # the config's: the per-seed table's target
    if NO_CMA:
        return gradient_only(s, seed_cost, grads)
    target, grad_sims = grad["heldout_cost"], grad["simulations_to_target"]
    budget = CMA_BUDGET or (10 if OPTS["quick"] else 40) * grad["simulations_run"]
    rows = []
    for seed in SEEDS:
        row = cma_run(s, score, seed, target, budget, SCORE_EVERY)
        row["ratio_vs_gradient"] = (row["simulations_to_target"] or row["simulations_run"]) / (
            grad_sims
        )
        rows.append(row)
        print({k: v for k, v in row.items() if k not in ("history", "final_mean")}, flush=True)
    for row in rows:
        # the mean's held-out cost with AT_MULTIPLE x the gradient tuner's simulations: the
        # last score by then, and the mean of the last 5 (one score is one draw of noise)
        scored = heldout_by(row["history"], AT_MULTIPLE * grad["simulations_run"])
        row["heldout_at_multiple"] = scored[-1] if scored else None
        row["heldout_at_multiple_last5"] = float(np.mean(scored[-5:])) if scored else None
    streams = [stream_summary(seed_cost, g, rows) for g in grads]
    levels = streams[0]["levels"]
    ratios = np.asarray([r["ratio_vs_gradient"] for r in rows])
    reached = [r for r in rows if r["reached"]]
    payload = {
        "machine": machine(),
        "options": run_options(s, cma=True),
        "seed_from": s["seed_from"],  # the loaded seed's file, entry, SHA-256; None: thesis
        "optimiser": f"CMA-ES (cma {cma.__version__})",
        "popsize": rows[0]["popsize"],
        "dimension": rows[0]["dimension"],
        "sigma0": 0.3,
        "target_heldout_cost": target,
        "seed_heldout_cost": seed_cost,
        "gradient": grad,
        "gradient_streams": grads[1:],  # the other road streams' runs
        "gradient_simulations": grad_sims,
        "budget_simulations": budget,
        "seeds": rows,
        "reached_all": len(reached) == len(rows),
        # a seed that did not reach the target counts its whole budget: a lower bound
        "ratio_min": float(ratios.min()),
        "ratio_median": float(np.median(ratios)),
        "ratio_max": float(ratios.max()),
        "best_heldout": min(r["best_heldout"] for r in rows),
        "levels": levels,
        "tuner_streams": streams,
        "at_multiple": AT_MULTIPLE,
        "heldout_at_multiple_median": float(
            np.median([r["heldout_at_multiple_last5"] for r in rows])
        ),
        # CMA-ES's last 5 scores by AT_MULTIPLE x against the gradient tuner's last 5
        "seeds_better_at_multiple": sum(
            r["heldout_at_multiple_last5"] <= grad["heldout_last5"] for r in rows
        ),
    }
    write_json("derivative_free", payload)
    shown = [
        {
            **r,
            "at_multiple": f"{r['heldout_at_multiple']:.4f} ({r['heldout_at_multiple_last5']:.4f})",
            "best_heldout": f"{r['best_heldout']:.4f}",
            "final_heldout": f"{r['final_heldout']:.4f}",
        }
        for r in rows
    ]
    print(
        table(
            shown,
            [
                ("seed", "CMA-ES seed"),
                ("generations", "generations"),
                ("simulations_to_target", "simulations to target"),
                ("ratio_vs_gradient", "× the gradient tuner's"),
                ("at_multiple", f"held-out at {AT_MULTIPLE}× (last 5)"),
                ("best_heldout", "best held-out"),
                ("final_heldout", "at the budget"),
                ("wall_s", "wall s"),
            ],
        )
    )
    print(
        table(
            [{**lv, "heldout_cost": f"{lv['heldout_cost']:.4f}"} for lv in levels],
            [
                ("fraction", "fraction of the improvement"),
                ("heldout_cost", "held-out cost"),
                ("gradient_simulations", "gradient tuner: simulations"),
                ("reached", "CMA-ES seeds reaching it"),
                ("ratio_min", "ratio min"),
                ("ratio_median", "median"),
                ("ratio_max", "max"),
            ],
        )
    )
    print(
        table(
            [
                {**st, "heldout_cost": f"{st['heldout_cost']:.4f}", "better": st["better"]}
                for st in streams
            ],
            [
                ("stream", "gradient tuner's road stream"),
                ("heldout_cost", "its final held-out cost"),
                ("simulations_to_target", "its simulations to it"),
                ("reached", "CMA-ES seeds reaching it"),
                ("ratio_min", "CMA-ES / gradient: min"),
                ("ratio_median", "median"),
                ("ratio_max", "max"),
                ("ratio_median_99", "median at 99 %"),
                ("better", f"CMA-ES at {AT_MULTIPLE}× at or below it"),
            ],
        )
    )
    print(
        f"target {target:.4f} (the gradient tuner's held-out cost after {grad['steps']} steps, "
        f"first reached after {grad_sims} of its {grad['simulations_run']} simulations; "
        f"replay equals tune: {grad['replay_equals_tune']}); CMA-ES reached it in "
        f"{len(reached)} of {len(rows)} seeds; ratio min {payload['ratio_min']:.1f}, median "
        f"{payload['ratio_median']:.1f}, max {payload['ratio_max']:.1f}; with {AT_MULTIPLE}x "
        "the gradient tuner's simulations its mean scores "
        f"{payload['heldout_at_multiple_median']:.4f} "
        f"(median of the seeds' last 5 scores), at or below the gradient tuner's last 5 "
        f"({grad['heldout_last5']:.4f}) in "
        f"{payload['seeds_better_at_multiple']} of {len(rows)} seeds"
    )


def gradient_only(s, seed_cost: float, grads: list[dict]) -> None:
    """``--no-cma``: save and print the gradient tuner's streams only (for
    derivative_free_batches.py to read against another run's CMA-ES seeds)."""
    payload = {
        "machine": machine(),
        "options": run_options(s, cma=False),
        "seed_from": s["seed_from"],  # the loaded seed's file, entry, SHA-256; None: thesis
        "seed_heldout_cost": seed_cost,
        "target_heldout_cost": grads[0]["heldout_cost"],
        "gradient": grads[0],
        "gradient_streams": grads[1:],
        "seeds": [],
        "tuner_streams": [
            {k: g[k] for k in ("stream", "heldout_cost", "heldout_last5", "simulations_to_target")}
            for g in grads
        ],
    }
    write_json("derivative_free", payload)
    print(
        table(
            [{**g, "heldout_cost": f"{g['heldout_cost']:.4f}"} for g in grads],
            [
                ("stream", "road stream"),
                ("steps", "steps"),
                ("stopped", "stopped by"),
                ("heldout_cost", "final held-out cost"),
                ("simulations_to_target", "simulations to it"),
                ("simulations_run", "simulations run"),
                ("wall_s", "tune wall s"),
            ],
        )
    )
    print(f"the seed FLC's held-out cost {seed_cost:.4f}; no CMA-ES (--no-cma)")


if __name__ == "__main__":
    main()
