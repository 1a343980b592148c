"""Building a config: the model, its dt check, the scenarios and the controllers (LQR designs).

``suspjax.build.build_all`` runs before anything else in ``python -m suspjax.simulate`` and
``python -m suspjax.tune``, and in every test that builds a shipped config. Since attempt 73
each model's ``linearise`` is one jitted program per model object and an LQR design's
array part (weights; Riccati solution and gain) one program per shape, where a design was
≈ 20 small programs and every linearisation compiled again. This times ``build_all`` on
each shipped config in a fresh process (no compile cache carried over), alternating for
``--rounds N`` (default 2; 1 with ``--quick``), and with ``--against DIR`` also the
``suspjax`` found in ``DIR`` (e.g. a ``git worktree`` of an earlier commit) in the same run.
Reported: wall and CPU seconds, the programs XLA compiled and their compile seconds
(``jax.monitoring``), and a SHA-256 of the LQR gains; with ``--against``, the largest
relative difference of the two checkouts' gains (float32 designs: since attempt 73 the
vehicle parameters enter the linearisation as float32 arguments, where Python-float
arithmetic on them was folded into its constants before).

    python benchmarks/build.py [--quick] [--rounds N] [--against DIR] [--cpu-threads N]
"""

from __future__ import annotations

import hashlib
import json
import sys
import time

from _common import (  # noqa: I001
    ROOT,
    against_option,
    checkout_worker,
    commit_of,
    exit_on_help,
    int_option,
    setup,
    table,
    without,
    write_json,
)

ARGS = sys.argv[1:]
# before the launcher starts any worker
exit_on_help(ARGS, __doc__, {"--rounds": 1, "--against": 1, "--worker": 1})
WORKER = "--worker" in ARGS
ROUNDS = int_option(ARGS, "--rounds") or (1 if "--quick" in ARGS else 2)
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


def _launch() -> int:
    against = against_option(ARGS)
    passed = without(without(ARGS, "--rounds"), "--against")
    codes = {"this checkout": None}
    if against is not None:
        codes[f"commit {commit_of(against)}"] = against
    runs: dict[str, dict[str, list[dict]]] = {c: {} for c in codes}
    for _ in range(ROUNDS):
        for config in CONFIGS:
            for code, path in codes.items():
                cmd = [sys.executable, __file__, *passed, "--worker", str(config)]
                result = checkout_worker(cmd, path)
                if result is None:
                    return 1
                runs[code].setdefault(config.name, []).append(result)
    rows = []
    for config in CONFIGS:
        for code in codes:
            best = min(runs[code][config.name], key=lambda r: r["wall_s"])
            rows.append({"config": config.name, "code": code, **best})
    print(
        table(
            rows,
            [
                ("config", "config"),
                ("code", "suspjax"),
                ("lqr_designs", "LQR designs"),
                ("compiles", "XLA compiles"),
                ("compile_s", "XLA compile s"),
                ("wall_s", "build_all s"),
                ("cpu_s", "CPU s"),
            ],
        )
    )
    if against is not None:
        import numpy as np

        for config in CONFIGS:
            gains = [runs[c][config.name][0]["gains"] for c in codes]
            worst = 0.0
            for name, k in gains[0].items():
                a, b = np.asarray(k), np.asarray(gains[1][name])
                worst = max(worst, float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-30)))
            print(f"{config.name}: LQR gains differ by at most {worst:.1e} (relative)")
    first = rows[0]
    write_json(
        "build" + first["threads_suffix"],
        {
            "machine": first["machine"],
            "rounds": ROUNDS,
            "codes": list(codes),
            "runs": runs,
            "rows": rows,
        },
    )
    return 0


if __name__ == "__main__" and not WORKER:  # the launcher: no JAX here
    sys.exit(_launch())

OPTS = setup(ARGS)

import numpy as np  # noqa: E402
from _common import compile_durations, machine, threads_suffix  # noqa: E402

import suspjax  # noqa: E402
from suspjax.build import build_all  # noqa: E402
from suspjax.config import load_config  # noqa: E402


def main():
    cfg = load_config(ARGS[ARGS.index("--worker") + 1])
    compiles = compile_durations()
    c0, t0 = time.process_time(), time.perf_counter()
    _, _, _, controllers = build_all(cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    gains = {}
    for c in controllers:
        if c.spec["type"] == "lqr":
            params = getattr(c.params, "base", c.params)  # a preview wraps the LQR's params
            gains[c.name] = np.asarray(params.gain).tolist()
    print(
        json.dumps(
            {
                "lqr_designs": sum(
                    c.spec["type"] == "lqr" and c.spec["weights"] != "printed_gain"
                    for c in controllers
                ),
                "compiles": len(compiles),
                "compile_s": sum(compiles),
                "wall_s": wall,
                "cpu_s": cpu,
                "gains": gains,
                "suspjax": suspjax.__file__,
                "gains_sha256": hashlib.sha256(json.dumps(gains).encode()).hexdigest(),
                "machine": machine(),
                "threads_suffix": threads_suffix(),
            }
        )
    )


if __name__ == "__main__":
    main()
