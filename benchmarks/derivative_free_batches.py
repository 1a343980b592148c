"""The derivative-free comparison across training batches: every gradient tuner run of
several ``derivative_free.py`` results read against every CMA-ES seed of each of them.

``derivative_free.py --train-batch N`` runs both tuners on N training roads per step or
generation (the cost and its references stay the config's, so the held-out costs of runs at
different batches compare). One run pairs the two tuners at the same batch; this script
reads saved runs (nothing is simulated) and pairs them across batches too, so that each
tuner can be read at the batch that suits it best. For each gradient tuner batch and road
stream (its final held-out cost is the target), against each CMA-ES batch's seeds:

* **first crossing**: the simulations until CMA-ES's mean first scores at or below the
  target, over the gradient tuner's simulations until it first did (the median over the
  seeds that reached it; ``reached`` counts them), and CMA-ES's generations until then;
* the same at 99 % of the stream's improvement on the seed FLC;
* **settled**: the same with every score replaced by the mean of the last 5 (a moving
  window, for both tuners) and the target by the gradient tuner's last 5: a crossing that
  one lucky score makes does not count;
* **at 10×**: how many seeds' last 5 scores within 10× the stream's simulations are at or
  below the stream's last 5, over the seeds whose budget reached that far (``–``: none).

The first table gives, per pair of batches, the median over the gradient tuner's streams of
the per-stream medians, with their range; matrices (gradient tuner's batch × CMA-ES's) repeat
the ratios and the 10× counts. A last table gives each run's CMA-ES budget and its seeds'
last 5 scores at the end of it.

    python benchmarks/derivative_free_batches.py DIR [DIR ...]

Each DIR holds a ``derivative_free.json`` (e.g. ``benchmarks/results/run32/batch8``), all
scored alike (the same ``--score-every``, neither ``--quick``). A gradient tuner is its
batch and optimiser (``--lbfgs`` runs are labelled "N (lbfgs)"), one run each; a run saved
with ``--no-cma`` has gradient tuner streams only, and the CMA-ES side is the runs that
have seeds, one run per batch.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from _common import first_reaching, heldout_by, table

#: Scores in the moving window of the "settled" reading.
WINDOW = 5


def settled(curve: list[dict]) -> list[dict]:
    """``curve`` with each held-out cost replaced by the mean of the last WINDOW (fewer at
    the start)."""
    costs = [c["heldout_cost"] for c in curve]
    return [
        {**c, "heldout_cost": float(np.mean(costs[max(0, i + 1 - WINDOW) : i + 1]))}
        for i, c in enumerate(curve)
    ]


def load(folder: str) -> dict:
    path = Path(folder) / "derivative_free.json"
    if not path.is_file():
        raise SystemExit(f"{folder}: no derivative_free.json there (run derivative_free.py)")
    run = json.loads(path.read_text())
    if "tuner_streams" not in run:
        raise SystemExit(f"{path}: written before --tuner-streams; rerun derivative_free.py")
    # runs before --train-batch used the config's 16 roads, before --lbfgs its adam
    run["train_batch"] = run["options"].get("train_batch", 16)
    run["gradient_optimiser"] = run["options"].get("gradient_optimiser", "adam")
    run["folder"] = folder
    return run


def label(run: dict) -> str:
    """The gradient tuner of ``run``: its batch, and its optimiser where not adam."""
    opt = run["gradient_optimiser"]
    return str(run["train_batch"]) + ("" if opt == "adam" else f" ({opt})")


def order(run: dict) -> tuple:
    return (run["gradient_optimiser"] != "adam", run["gradient_optimiser"], run["train_batch"])


def cma_runs(runs: list[dict]) -> list[dict]:
    """The runs with CMA-ES seeds (not ``--no-cma``)."""
    return [r for r in runs if r["seeds"]]


def streams(run: dict) -> list[dict]:
    """The gradient tuner's runs of ``run``, the config's road stream first."""
    return [run["gradient"], *run["gradient_streams"]]


def pair(seed_cost: float, grad: dict, seeds: list[dict], at_multiple: int = 10) -> dict:
    """One gradient tuner run against the CMA-ES seeds of one batch (module docstring)."""
    target = grad["heldout_cost"]
    at_99 = seed_cost - 0.99 * (seed_cost - target)
    grad_99 = first_reaching(grad["curve"], at_99)
    grad_settled = first_reaching(settled(grad["curve"]), grad["heldout_last5"])
    at = at_multiple * grad["simulations_run"]
    ratios, ratios_99, ratios_settled, generations = [], [], [], []
    better = covered = 0
    for row in seeds:
        history = row["history"]
        n = first_reaching(history, target)
        if n is not None:
            ratios.append(n / grad["simulations_to_target"])
            generations.append(next(h["generation"] for h in history if h["simulations"] == n))
        n = first_reaching(history, at_99)
        if n is not None and grad_99:
            ratios_99.append(n / grad_99)
        n = first_reaching(settled(history), grad["heldout_last5"])
        if n is not None and grad_settled:
            ratios_settled.append(n / grad_settled)
        if row["simulations_run"] < at:  # its budget ended first: no reading at 10x
            continue
        covered += 1
        better += float(np.mean(heldout_by(history, at)[-WINDOW:])) <= grad["heldout_last5"]
    median = lambda v: float(np.median(v)) if v else None  # noqa: E731
    return {
        "median": median(ratios),
        "generations": median(generations),
        "reached": len(ratios),
        "median_99": median(ratios_99),
        "reached_99": len(ratios_99),
        "median_settled": median(ratios_settled),
        "settled": len(ratios_settled),
        "better": better,
        "covered": covered,  # the seeds whose budget reached 10x the gradient tuner's run
    }


def spread(values: list, digits: int = 1) -> str:
    """``median (min–max)`` of ``values`` (None left out)."""
    values = [v for v in values if v is not None]
    if not values:
        return "–"
    low, mid, high = min(values), float(np.median(values)), max(values)
    return f"{mid:.{digits}f} ({low:.{digits}f}–{high:.{digits}f})"


def check_comparable(runs: list[dict]) -> None:
    """Refuse runs that do not compare: a gradient tuner (batch and optimiser) twice,
    CMA-ES at a batch twice, none with CMA-ES, other scoring, another cost."""
    tuners = [label(r) for r in runs]
    if len(set(tuners)) != len(tuners):
        raise SystemExit(f"two runs of one gradient tuner ({sorted(tuners)}): give one of each")
    batches = [r["train_batch"] for r in cma_runs(runs)]
    if not batches:
        raise SystemExit("no run has CMA-ES seeds (all --no-cma): give one that has")
    if len(set(batches)) != len(batches):
        raise SystemExit(f"two CMA-ES runs at the same batch ({sorted(batches)}): give one of each")
    for key, default in (("score_every", 1), ("quick", False), ("seed_from", None)):
        values = {r["options"].get(key, default) for r in runs}
        if len(values) != 1:
            raise SystemExit(
                f"the runs differ in {key} ({sorted(values, key=str)}): rerun them alike"
            )
    if len({r.get("at_multiple", 10) for r in runs}) != 1:
        raise SystemExit("the runs read CMA-ES at different multiples (at_multiple)")
    seed_costs = {round(r["seed_heldout_cost"], 6) for r in runs}
    if len(seed_costs) != 1:  # then the cost or its references differ: nothing compares
        raise SystemExit(f"the runs score the seed FLC differently ({sorted(seed_costs)})")


def cross(runs: list[dict]) -> list[dict]:
    check_comparable(runs)
    seed_cost = runs[0]["seed_heldout_cost"]
    at_multiple = runs[0].get("at_multiple", 10)
    rows = []
    for g in runs:
        for c in cma_runs(runs):
            pairs = [pair(seed_cost, grad, c["seeds"], at_multiple) for grad in streams(g)]
            covered = sum(p["covered"] for p in pairs)
            n_pairs = len(pairs) * len(c["seeds"])
            rows.append(
                {
                    "gradient_batch": label(g),
                    "gradient_heldout": spread([s["heldout_cost"] for s in streams(g)], 4),
                    "gradient_simulations": spread(
                        [s["simulations_to_target"] for s in streams(g)], 0
                    ),
                    "gradient_run": spread([s["simulations_run"] for s in streams(g)], 0),
                    "cma_batch": c["train_batch"],
                    "ratio": spread([p["median"] for p in pairs]),
                    "generations": spread([p["generations"] for p in pairs], 0),
                    "reached": f"{sum(p['reached'] for p in pairs)} of {n_pairs}",
                    "ratio_99": spread([p["median_99"] for p in pairs]),
                    "reached_99": f"{sum(p['reached_99'] for p in pairs)} of {n_pairs}",
                    "ratio_settled": spread([p["median_settled"] for p in pairs]),
                    "settled": f"{sum(p['settled'] for p in pairs)} of {n_pairs}",
                    # over the seeds whose budget reached 10x the stream's run
                    "better": (
                        f"{sum(p['better'] for p in pairs)} of {covered}" if covered else "–"
                    ),
                }
            )
    return rows


def budgets(runs: list[dict]) -> list[dict]:
    """Each run's CMA-ES budget and its seeds' last WINDOW scores at its end, and by the
    smallest budget of the runs (an equal number of simulations)."""
    runs = cma_runs(runs)
    common = min(r["budget_simulations"] for r in runs)
    out = []
    for r in runs:
        by = [float(np.mean(heldout_by(s["history"], common)[-WINDOW:])) for s in r["seeds"]]
        last = [
            float(np.mean([h["heldout_cost"] for h in s["history"][-WINDOW:]])) for s in r["seeds"]
        ]
        out.append(
            {
                "cma_batch": r["train_batch"],
                "budget": r["budget_simulations"],
                "generations": r["seeds"][0]["generations"],
                "last": spread(last, 4),
                "common": common,
                "by_common": spread(by, 4),
                "gradient_last": spread([s["heldout_last5"] for s in streams(r)], 4),
            }
        )
    return out


def matrix(rows: list[dict], key: str, count: str | None = None) -> str:
    """``rows``' ``key`` as a table: a row per gradient tuner batch, a column per CMA-ES
    batch; ``count`` (the seed × stream pairs the medians are over) added where some pair
    never got there."""

    def cell(r):
        if count is None:
            return r[key]
        done, total = r[count].split(" of ")
        return r[key] if done == total else f"{r[key]}, {r[count]}"

    cma = sorted({r["cma_batch"] for r in rows})
    lines = [
        "| gradient tuner's roads per step | "
        + " | ".join(f"CMA-ES, {b} per candidate" for b in cma)
        + " |",
        "|---" * (len(cma) + 1) + "|",
    ]
    for g in dict.fromkeys(r["gradient_batch"] for r in rows):  # in the runs' order
        cells = {r["cma_batch"]: cell(r) for r in rows if r["gradient_batch"] == g}
        lines.append(f"| {g} | " + " | ".join(cells[b] for b in cma) + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    if not argv or any(a.startswith("-") for a in argv):
        print(__doc__)
        raise SystemExit(0 if argv and argv[0] in ("-h", "--help") else 2)
    runs = sorted((load(folder) for folder in argv), key=order)
    rows = cross(runs)
    print(
        table(
            rows,
            [
                ("gradient_batch", "gradient tuner: roads per step (optimiser)"),
                ("gradient_heldout", "its final held-out cost: median (range)"),
                ("gradient_simulations", "its simulations to it"),
                ("gradient_run", "its simulations run"),
                ("cma_batch", "CMA-ES: roads per candidate"),
                ("ratio", "CMA-ES / gradient, first crossing: median of the streams' medians"),
                ("generations", "CMA-ES's generations to it"),
                ("reached", "seed × stream pairs reaching it"),
                ("ratio_99", "at 99 % of the improvement"),
                ("ratio_settled", f"settled (mean of the last {WINDOW})"),
                ("settled", "pairs settling"),
                ("better", "CMA-ES with 10× at or below it"),
            ],
        )
    )
    for key, count, what in (
        ("ratio", "reached", "to its final held-out cost (first crossing)"),
        ("ratio_99", "reached_99", "to 99 % of its improvement (first crossing)"),
        (
            "ratio_settled",
            "settled",
            f"to its last {WINDOW} scores' mean, each tuner's last {WINDOW} scores' mean (settled)",
        ),
    ):
        print(
            f"\nCMA-ES's simulations over the gradient tuner's, {what}; medians over the "
            "seed × stream pairs that got there (their count where some did not):\n"
        )
        print(matrix(rows, key, count))
    print(
        f"\nCMA-ES with {runs[0].get('at_multiple', 10)}× the gradient tuner's simulations, its "
        "last 5 scores at or below the gradient tuner's last 5 (seed × stream pairs whose "
        "budget got that far):\n"
    )
    print(matrix(rows, "better"))
    print(f"\nCMA-ES at the end of its budget (each seed's last {WINDOW} scores' mean):\n")
    print(
        table(
            budgets(runs),
            [
                ("cma_batch", "roads per candidate"),
                ("budget", "budget (simulations)"),
                ("generations", "generations"),
                ("last", "CMA-ES: median (range) over the seeds"),
                ("by_common", "the same by the smallest budget of the runs"),
                ("gradient_last", "the same batch's gradient tuner: over its streams"),
            ],
        )
    )


if __name__ == "__main__":
    main(sys.argv[1:])
