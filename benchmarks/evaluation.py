"""Scoring every controller of a config: one compile per controller object, or per entry.

``suspjax.evaluate.evaluate`` (what ``python -m suspjax.simulate`` runs, and the scoring
step of ``python -m suspjax.tune``) compiles one simulation per controller *object*, and
``suspjax.build.build_all`` gives the entries of a config that differ only in parameters
one object (attempt 70). This measures what that saves on ``configs/front_axle.yaml``'s 10
controllers plus three "tuned" entries that keep their seed's controller (flc, passive,
lqr_physical: the tune job's 13), against the previous behaviour, one compile per entry
(each entry built on its own), each mode in a fresh process (no compile cache carried over),
alternating for ``--rounds N`` (default 2; 1 with ``--quick``). Reported: evaluate's wall
and CPU seconds, the programs XLA compiled during it and their compile seconds
(``jax.monitoring``), and whether the two modes' metrics are identical.

    python benchmarks/evaluation.py [--quick] [--rounds N] [--cpu-threads N]
"""

from __future__ import annotations

import hashlib
import json
import sys
import time

from _common import ROOT, exit_on_help, int_option, setup, table, without, worker, write_json  # noqa: I001

ARGS = sys.argv[1:]
exit_on_help(ARGS, __doc__, {"--rounds": 1, "--worker": 1})  # before the launcher starts any worker
WORKER = "--worker" in ARGS
ROUNDS = int_option(ARGS, "--rounds") or (1 if "--quick" in ARGS else 2)
MODES = ("per entry", "per controller object")
CONFIG = ROOT / "configs" / "front_axle.yaml"
#: The controllers configs/front_axle.yaml tunes (their tuned twins keep the seed's object).
TUNED = ("flc", "passive", "lqr_physical")


def _launch() -> int:
    passed = without(ARGS, "--rounds")
    results: dict[str, list[dict]] = {m: [] for m in MODES}
    for _ in range(ROUNDS):
        for mode in MODES:
            result = worker([sys.executable, __file__, *passed, "--worker", mode])
            if result is None:
                return 1
            results[mode].append(result)
    rows = []
    for mode in MODES:
        best = min(results[mode], key=lambda r: r["wall_s"])
        rows.append({"mode": mode, **best})
    base = rows[0]["wall_s"]
    for row in rows:
        row["speedup"] = base / row["wall_s"]
    identical = len({r["metrics_sha256"] for runs in results.values() for r in runs}) == 1
    print(
        table(
            rows,
            [
                ("mode", "compiled"),
                ("entries", "entries"),
                ("controller_objects", "controller objects"),
                ("compiles", "XLA compiles"),
                ("compile_s", "XLA compile s"),
                ("wall_s", "evaluate s"),
                ("cpu_s", "CPU s"),
                ("speedup", "speed-up"),
            ],
        )
    )
    print(f"metrics identical in every run: {'yes' if identical else 'NO'}")
    first = results[MODES[0]][0]
    write_json(
        "evaluation" + first["threads_suffix"],
        {
            "machine": first["machine"],
            "config": str(CONFIG.relative_to(ROOT)),
            "rounds": ROUNDS,
            "runs": results,
            "rows": rows,
            "metrics_identical": identical,
        },
    )
    return 0 if identical else 1


if __name__ == "__main__" and not WORKER:  # the launcher: no JAX here
    sys.exit(_launch())

OPTS = setup(ARGS)

from _common import compile_durations, machine, threads_suffix  # noqa: E402

from suspjax.build import BuiltController, build_all, build_controller  # noqa: E402
from suspjax.config import load_config  # noqa: E402
from suspjax.evaluate import evaluate  # noqa: E402


def main():
    mode = ARGS[ARGS.index("--worker") + 1]
    if mode not in MODES:
        raise SystemExit(f"--worker {mode!r}: allowed are {MODES}")
    cfg = load_config(CONFIG)
    sim = cfg["simulation"]
    model, vehicle, scenarios, controllers = build_all(cfg)
    by_name = {c.name: c for c in controllers}
    entries = controllers + [
        BuiltController(f"{n}_tuned", by_name[n].controller, by_name[n].params, by_name[n].spec)
        for n in TUNED
    ]
    if mode == "per entry":  # every entry its own controller object: one compile each
        entries = [
            e._replace(controller=build_controller(e.spec, model, vehicle, sim["dt"]).controller)
            for e in entries
        ]
    compiles = compile_durations()
    c0, t0 = time.process_time(), time.perf_counter()
    result = evaluate(
        model,
        vehicle,
        entries,
        scenarios,
        sim["dt"],
        travel_limit=sim["travel_limit"],
        skip=sim["metrics_skip"],
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    metrics = json.dumps(result.metrics, sort_keys=True).encode()
    print(
        json.dumps(
            {
                "entries": len(entries),
                "controller_objects": len({id(e.controller) for e in entries}),
                "compiles": len(compiles),
                "compile_s": sum(compiles),
                "wall_s": wall,
                "cpu_s": cpu,
                "metrics_sha256": hashlib.sha256(metrics).hexdigest(),
                "machine": machine(),
                "threads_suffix": threads_suffix(),
            }
        )
    )


if __name__ == "__main__":
    main()
