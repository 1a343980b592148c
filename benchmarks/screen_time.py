"""Wall time of the screen of starts: its starts one after another against stacked in one step.

configs/front_axle_screen.yaml's FLC item, set up as ``python -m suspjax.tune`` sets it up
(benchmarks/tuning.py's ``setup_config``: that config and configs/front_axle.yaml differ only
in the screen, read here from the former): the thesis preset and the preset with each pair
of its five deflection sets at σ = 3 cm, 60 adam steps each on the same 16-road stream,
ranked on the mean training cost of the last 20. Rows, in one process:

* ``one after another`` — :func:`suspjax.screen.tune_starts` without a stacked loss: 11
  tunes sharing one compiled step (the screen before attempt 123);
* ``stacked`` — the same with :func:`suspjax.fast.make_stacked_loss`: one compiled step over
  the 11 starts × 16 roads, the roads drawn once per step (what ``python -m suspjax.tune``
  runs now).

Wall time includes each row's compile (every row builds its step afresh; no persistent
cache). Each row also gives its winner, every start's ranked cost and the kept start's cost
on the config's held-out roads (``iso_c_heldout``, 8 roads × 5 s); ``max |Δ window cost|``
is the largest difference between the rows' ranked costs (float32: the two runs round
differently). ``--rounds N`` runs both rows N times, alternating which goes first;
``--quick`` screens for 10 steps, ranked on the last 5.

    python benchmarks/screen_time.py [--rounds N] [--quick]
"""

from __future__ import annotations

import sys
import time

from _common import int_option, setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={"--rounds": 1})

import numpy as np  # noqa: E402
from _common import ROOT, machine, table, write_json  # noqa: E402
from tuning import heldout_cost, setup_config  # noqa: E402

from suspjax.config import load_config, read_yaml  # noqa: E402
from suspjax.screen import narrowed_starts, tune_starts  # noqa: E402
from suspjax.tune_setup import make_tuning_loss, make_tuning_stacked_loss  # noqa: E402

ROUNDS = int_option(sys.argv[1:], "--rounds") or 1
ROWS = ("one after another", "stacked")


def screen_settings() -> dict:
    cfg = load_config(read_yaml(ROOT / "configs" / "front_axle_screen.yaml"))
    item = next(i for i in cfg["tuning"]["tune"] if i["screen"]["sigma"] is not None)
    screen = dict(item["screen"])
    if OPTS["quick"]:
        screen.update(steps=10, rank_over=5)
    return screen


def run_row(s, screen: dict, row: str) -> dict:
    seed, vehicle = s["seed"], s["vehicle"]
    starts = narrowed_starts(
        s["tunable"],
        seed.params,
        input=screen["input"],
        sets=screen["sets"],
        sigma=screen["sigma"],
    )

    def build_loss(tunable):
        return make_tuning_loss(
            s["cfg"], s["model"], seed, tunable, vehicle, s["dt"], s["cost"], use_fast=True
        )

    def build_stacked_loss(tunable):
        return make_tuning_stacked_loss(
            s["cfg"], s["model"], seed, tunable, vehicle, s["dt"], s["cost"]
        )

    t0 = time.perf_counter()
    result, record, histories = tune_starts(
        s["tunable"],
        starts,
        build_loss,
        s["setup"].sample_roads,
        s["opt"]._replace(steps=screen["steps"]),
        rank_over=screen["rank_over"],
        batch=s["train"]["batch"],
        label="flc",
        build_stacked_loss=build_stacked_loss if row == "stacked" else None,
        key=s["key"],
        vehicle=vehicle,
    )
    wall = time.perf_counter() - t0
    # each history's wall_time counts from its own tune's start (stacked: one for all)
    walls = [h[-1]["wall_time"] for h in histories.values()]
    firsts = [h[0]["wall_time"] for h in histories.values()]
    tuning_s = max(walls) if row == "stacked" else sum(walls)
    steps = screen["steps"]
    per_step = (
        (max(walls) - max(firsts)) / max(steps - 1, 1)
        if row == "stacked"
        else sum((w - f) / max(steps - 1, 1) for w, f in zip(walls, firsts, strict=True))
    )
    return {
        "row": row,
        "wall_s": wall,
        "tuning_s": tuning_s,
        "first_step_s": max(firsts) if row == "stacked" else firsts[0],
        "per_step_all_starts_s": per_step,
        "starts": len(starts),
        "steps": steps,
        "simulations": record["simulations"],
        "winner": record["winner"],
        "window_costs": {x["label"]: x["window_cost"] for x in record["starts"]},
        "kept_heldout_cost": heldout_cost(s, result.params),
    }


def main():
    s = setup_config()
    screen = screen_settings()
    rows = []
    for r in range(ROUNDS):
        for row in ROWS if r % 2 == 0 else ROWS[::-1]:
            rows.append({"round": r, **run_row(s, screen, row)})
            print({k: v for k, v in rows[-1].items() if k != "window_costs"}, flush=True)
    by_row = {row: [x for x in rows if x["row"] == row] for row in ROWS}
    labels = list(rows[0]["window_costs"])
    diff = max(
        abs(a["window_costs"][k] - b["window_costs"][k])
        for a in by_row["one after another"]
        for b in by_row["stacked"]
        for k in labels
    )
    medians = {row: float(np.median([x["wall_s"] for x in xs])) for row, xs in by_row.items()}
    ratio = medians["one after another"] / medians["stacked"]
    summary = {
        "median_wall_s": medians,
        "speedup": ratio,
        "max_abs_window_cost_difference": diff,
        "same_winner": len({x["winner"] for x in rows}) == 1,
    }
    write_json(
        "screen_time",
        {"machine": machine(), "options": OPTS, "screen": screen}
        | {"rows": rows, "summary": summary},
    )
    print(
        table(
            rows,
            [
                ("round", "round"),
                ("row", "starts"),
                ("wall_s", "wall s"),
                ("first_step_s", "1st step (compile) s"),
                ("per_step_all_starts_s", "s/step, all starts"),
                ("simulations", "simulations"),
                ("winner", "kept"),
                ("kept_heldout_cost", "kept, held-out cost"),
            ],
        )
    )
    print(
        f"median wall: one after another {medians['one after another']:.1f} s, stacked "
        f"{medians['stacked']:.1f} s: {ratio:.2f}x; max |Δ window cost| {diff:.2e}; "
        f"same winner: {summary['same_winner']}"
    )


if __name__ == "__main__":
    main()
