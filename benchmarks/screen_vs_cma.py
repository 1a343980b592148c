"""A tune run's screened FLC against saved CMA-ES runs (nothing simulated): how many
closed-loop simulations CMA-ES needed to score as low on the held-out roads.

The **target** is the tuned controller ``NAME``'s held-out cost in the tune run ``RUN``
(``metrics.json``, scenario ``iso_c_heldout``: the config's 8 × 5 s held-out roads, the
same cost derivative_free.py scores CMA-ES's mean on), and its **simulations** are all its
screen's (``screen.json``: every start × its steps × the training batch, the losing starts
included), or, for a controller tuned without a screen, its steps × the batch (params.json,
config.json). For each ``CMA`` folder (a ``derivative_free.py`` run: ``derivative_free.json``,
its seeds scored on the held-out roads) and each of its CMA-ES seeds:

* **first crossing**: the simulations until the seed's mean first scored at or below the
  target (``–``: not within its budget), and that over the target's simulations;
* **at 10×**: whether its last score within 10× the target's simulations is at or below the
  target (``–`` where its budget stops short of 10×).

``--heldout-from DIR ENTRY``: the target cost is ``ENTRY``'s held-out cost in ``DIR``'s
metrics.json instead (the simulations stay ``RUN``'s). A tune run with another
``tuning.seed`` scores its held-out roads on that seed's cost scale (the references' batch
is drawn from it too); run 38 scored every stream's FLC on the config's scale in one run
(``tuning.tune`` empty, each FLC loaded by ``params_from``) and reads the targets there.

A summary row per folder (and one more for the folders of each batch, start and budget
together, "pooled": a run split by ``--seeds``; the runs of one CMA-ES: the same batch,
start, population, step size and scoring) gives its batch, its budget over the
target's simulations, how many seeds crossed, the median ratio over all seeds, and how many
seeds are as low at 10×. A seed that never crossed counts as at least its own budget ratio,
so the median is then a lower bound (``≥``) unless the middle seeds all crossed below every
such bound (with one budget for all: ``≥ budget ratio`` when fewer than half crossed,
``≥`` the mean of the last crossing and the budget ratio when exactly half did). Where one
batch and start has runs of more than one budget (some seeds run again for longer), a
"longest per seed" row reads each seed from its longest run, after checking that its
held-out scores begin with every shorter run's, bit for bit (the reader refuses runs where
they do not). docs/PERFORMANCE.md's runs
38 and 39 read these tables.

``--prefix-of EARLIER``: each seed of a CMA run at ``EARLIER``'s batch also says whether its
held-out scores begin with ``EARLIER``'s same seed's, bit for bit (CMA-ES is deterministic:
a longer budget repeats a shorter run), and its lowest score within ``EARLIER``'s
simulations.

    python benchmarks/screen_vs_cma.py RUN NAME CMA [CMA ...] [--heldout-from DIR ENTRY]
        [--prefix-of EARLIER]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from _common import first_reaching, heldout_by, setup, table  # noqa: I001

setup([a for a in sys.argv[1:] if a in ("-h", "--help")], doc=__doc__, options={})
SCENARIO = "iso_c_heldout"
MULTIPLE = 10


def target_of(run: Path, name: str) -> tuple[float, int, str]:
    """``(held-out cost, simulations, how they were counted)`` of ``name`` in ``run``."""
    metrics = json.loads((run / "metrics.json").read_text())
    if name not in metrics:
        raise SystemExit(f"{run}: no controller {name!r} in metrics.json; it has {sorted(metrics)}")
    cost = float(metrics[name][SCENARIO]["cost"])
    screens = run / "screen.json"
    screen = json.loads(screens.read_text()).get(name) if screens.is_file() else None
    if screen is not None:
        how = f"{len(screen['starts'])} starts × {screen['steps']} steps × the batch"
        return cost, int(screen["simulations"]), how
    entry = json.loads((run / "params.json").read_text())[name]
    batch = json.loads((run / "config.json").read_text())["tuning"]["train_roads"]["batch"]
    return cost, int(entry["steps"]) * int(batch), f"{entry['steps']} steps × {batch} roads"


def batch_of(data: dict) -> int:
    """A derivative_free.json's training roads per candidate (16 before --train-batch)."""
    return data["options"].get("train_batch") or 16


def begins_with(history: list[dict], shorter: list[dict]) -> bool:
    """Whether a seed's held-out scores (simulations, cost) begin with ``shorter``'s, bit
    for bit: CMA-ES is deterministic, so a longer run of the same optimiser repeats a
    shorter one."""
    pairs = lambda h: [(x["simulations"], x["heldout_cost"]) for x in h]  # noqa: E731
    return pairs(history[: len(shorter)]) == pairs(shorter)


def prefix_rows(data: dict, earlier: dict) -> dict[int, dict]:
    """seed -> whether its held-out scores begin with ``earlier``'s same seed's, bit for
    bit, and its lowest score within ``earlier``'s simulations (a longer run of the same
    deterministic CMA-ES repeats the shorter one)."""
    before = {seed["seed"]: seed["history"] for seed in earlier["seeds"]}
    out = {}
    for seed in data["seeds"]:
        old = before.get(seed["seed"])
        if old is None:
            continue
        out[seed["seed"]] = {
            "repeats": begins_with(seed["history"], old),
            "lowest_then": f"{min(h['heldout_cost'] for h in seed['history'][: len(old)]):.4f}",
        }
    return out


def summarise(
    label: str, batch: int, seeds: list[dict], cost: float, simulations: int
) -> tuple[list[dict], dict]:
    """Per-seed rows and the summary row of CMA-ES seeds run at ``batch`` roads."""
    rows, ratios = [], []
    for seed in seeds:
        history = seed["history"]
        crossed = first_reaching(history, cost)
        budget = seed["simulations_run"]
        ratio = None if crossed is None else crossed / simulations
        ratios.append(ratio)
        at = None
        if budget >= MULTIPLE * simulations:
            scores = heldout_by(history, MULTIPLE * simulations)
            at = bool(scores) and scores[-1] <= cost
        rows.append(
            {
                "folder": label,
                "seed": seed["seed"],
                "budget": budget,
                "crossed": crossed,
                "ratio": ratio,
                "best": f"{min(h['heldout_cost'] for h in history):.4f}",
                "at": at,
            }
        )
    # A seed that never crossed needs more than its own budget: that ratio is a lower bound
    # on its ratio, and the median of the bounds one on the median, exact only where the
    # middle seeds all crossed and no seed's bound falls below them.
    values = [
        r if r is not None else row["budget"] / simulations
        for r, row in zip(ratios, rows, strict=True)
    ]
    # (at equal values a crossed seed first: an uncrossed one's ratio is above its bound)
    order = sorted(range(len(values)), key=lambda i: (values[i], ratios[i] is None))
    n = len(order)
    middle = order[(n - 1) // 2 : n // 2 + 1]  # one or two seeds
    top = max(values[i] for i in middle)
    exact = all(ratios[i] is not None for i in middle) and all(
        values[i] >= top for i in range(n) if ratios[i] is None
    )
    median = ("" if exact else "≥ ") + f"{sum(values[i] for i in middle) / len(middle):.2f}×"
    budgets = sorted({r["budget"] for r in rows})
    span = (budgets[0], budgets[-1]) if len(budgets) > 1 else budgets
    budget_ratio = " – ".join(f"{b / simulations:.2f}×" for b in span)
    ordered = sorted(r for r in ratios if r is not None)
    known = [r["at"] for r in rows if r["at"] is not None]
    summary = {
        "folder": label,
        "batch": batch,
        "budget_ratio": budget_ratio,
        "crossed": f"{sum(r is not None for r in ratios)} of {n}",
        "median": median,
        "min": f"{ordered[0]:.2f}×" if ordered else None,
        "at_10x": f"{sum(known)} of {len(known)}" if known else None,
    }
    return rows, summary


def settings_of(data: dict) -> tuple:
    """What must match for two derivative_free.py runs to be runs of one CMA-ES: the
    training batch, the start (``seed_from``; None: the thesis preset), the population,
    the initial step size and how often the mean was scored."""
    options = data["options"]
    return (
        batch_of(data),
        options.get("seed_from"),
        data.get("popsize"),
        data.get("sigma0"),
        options.get("score_every", 1),
    )


def longest_groups(groups: dict) -> dict:
    """``settings -> {folder: seeds}`` of ``groups`` (keyed ``(settings, budget)``) where
    one CMA-ES (:func:`settings_of`) has runs of more than one budget."""
    runs, budgets = {}, {}
    for (settings, budget), group in groups.items():
        runs.setdefault(settings, {}).update(dict(group))
        budgets.setdefault(settings, set()).add(budget)
    return {key: group for key, group in runs.items() if len(budgets[key]) > 1}


def longest_seeds(runs: dict) -> list[dict]:
    """Each CMA-ES seed from its longest run of ``runs`` (``{folder: seeds}``), after
    checking that its held-out scores begin with every shorter run's, bit for bit (CMA-ES
    is deterministic: a longer budget repeats a shorter run; where one does not, they are
    not runs of the same optimiser and are not merged)."""
    by_seed: dict[int, list[tuple[Path, dict]]] = {}
    for d, seeds in runs.items():
        for seed in seeds:
            by_seed.setdefault(seed["seed"], []).append((d, seed))
    out = []
    for number, entries in sorted(by_seed.items()):
        entries.sort(key=lambda e: e[1]["simulations_run"])
        longest = entries[-1][1]["history"]
        for d, seed in entries[:-1]:
            if not begins_with(longest, seed["history"]):
                raise SystemExit(
                    f"seed {number}: {entries[-1][0]} does not begin with {d}'s scores; "
                    "not runs of the same CMA-ES, so not read as one"
                )
        out.append(entries[-1][1])
    return out


def main():
    args = sys.argv[1:]
    earlier = None
    if "--prefix-of" in args:
        at = args.index("--prefix-of")
        if len(args) < at + 2 or not (Path(args[at + 1]) / "derivative_free.json").is_file():
            raise SystemExit("--prefix-of needs a folder with a derivative_free.json")
        earlier = json.loads((Path(args[at + 1]) / "derivative_free.json").read_text())
        args = args[:at] + args[at + 2 :]
    heldout_from = None
    if "--heldout-from" in args:
        at = args.index("--heldout-from")
        if len(args) < at + 3:
            raise SystemExit("--heldout-from needs a folder and an entry (see --help)")
        heldout_from = (Path(args[at + 1]), args[at + 2])
        args = args[:at] + args[at + 3 :]
    if len(args) < 3:
        raise SystemExit("give RUN NAME CMA [CMA ...] (see --help)")
    run, name = Path(args[0]), args[1]
    dirs = list({Path(a).resolve(): Path(a) for a in args[2:]}.values())  # each folder once
    for d in dirs:
        if not (d / "derivative_free.json").is_file():
            raise SystemExit(f"{d}: no derivative_free.json (a derivative_free.py run)")
    for f in ("metrics.json", "params.json", "config.json"):
        if not (run / f).is_file():
            raise SystemExit(f"{run}: no {f} (a python -m suspjax.tune run)")
    cost, simulations, how = target_of(run, name)
    scored = ""
    if heldout_from is not None:
        folder, entry = heldout_from
        if not (folder / "metrics.json").is_file():
            raise SystemExit(f"--heldout-from {folder}: no metrics.json")
        metrics = json.loads((folder / "metrics.json").read_text())
        if entry not in metrics:
            raise SystemExit(
                f"--heldout-from {folder}: no controller {entry!r}; it has {sorted(metrics)}"
            )
        cost = float(metrics[entry][SCENARIO]["cost"])
        scored = f", scored as {entry} in {folder}"
    print(
        f"{run} {name}: held-out cost {cost:.4f}{scored} with {simulations} simulations ({how})\n"
    )
    all_rows, summaries, groups = [], [], {}
    for d in dirs:
        data = json.loads((d / "derivative_free.json").read_text())
        rows, summary = summarise(str(d), batch_of(data), data["seeds"], cost, simulations)
        if earlier is not None and batch_of(earlier) == batch_of(data):
            prefix = prefix_rows(data, earlier)
            for row in rows:
                row.update(prefix.get(row["seed"], {}))
        all_rows += rows
        summaries.append(summary)
        budget = data["options"].get("cma_budget") or data["budget_simulations"]
        groups.setdefault((settings_of(data), budget), []).append((d, data["seeds"]))
    # Runs of other seeds at one batch and budget (a run split by --seeds) read together too
    # (a seed in two of them read once, where its scores agree).
    for (settings, _), runs in groups.items():
        if len(runs) > 1:
            label = "pooled: " + " + ".join(str(d) for d, _ in runs)
            seeds = longest_seeds(dict(runs))
            summaries.append(summarise(label, settings[0], seeds, cost, simulations)[1])
    # ... and at one batch over several budgets, each seed from its longest run.
    for (batch, *_), runs in longest_groups(groups).items():
        label = "longest per seed: " + " + ".join(str(d) for d in runs)
        summaries.append(summarise(label, batch, longest_seeds(runs), cost, simulations)[1])
    print(
        table(
            summaries,
            [
                ("folder", "CMA-ES run"),
                ("batch", "roads per candidate"),
                ("budget_ratio", "budget / target's simulations"),
                ("crossed", "seeds that crossed"),
                ("min", "fewest (ratio)"),
                ("median", "median ratio"),
                ("at_10x", "as low at 10×"),
            ],
        )
    )
    print()
    print(
        table(
            all_rows,
            [
                ("folder", "CMA-ES run"),
                ("seed", "seed"),
                ("budget", "budget"),
                ("best", "lowest held-out score"),
                ("crossed", "first crossing (simulations)"),
                ("ratio", "ratio"),
                ("at", "as low at 10×"),
                *(
                    [
                        ("repeats", "repeats --prefix-of's run"),
                        ("lowest_then", "lowest within its budget"),
                    ]
                    if earlier is not None
                    else []
                ),
            ],
        )
    )


if __name__ == "__main__":
    main()
