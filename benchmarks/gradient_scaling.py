"""The gradient's cost over the forward pass against the batch size: measured and counted.

For the tuning loss of ``benchmarks/gradient.py`` (front axle, thesis FLC, every group free)
with ``suspjax.fast.make_loss``'s defaults (what ``python -m suspjax.tune`` runs), at
B = 16, 64, 128, 256, 1024 roads × 3 s: the forward (cost only) and the value-and-gradient,
timed alternately (minimum CPU s), and for each program what XLA's optimised HLO executes
per call — kernel launches, elementwise operations and bytes moved (each kernel's operands
read and output written, ``hlo_profile.Hlo.traffic``: an upper bound on memory traffic),
loop bodies weighted by their trip counts (a loop's condition is not counted) — and its XLA
temporaries (MiB). The counted ratios say what bounds the measured one: at small batches
the step is bound by launches; at wide ones the time ratio stays above the operations ratio
(the gradient's kernels cost more per operation) and near the bytes ratio with XLA's
default fusion (XLA's fusion decisions change the counts: attempt 65; docs/PERFORMANCE.md,
runs 10 and 14).

``--xla-flags "A;B"`` repeats the whole measurement in fresh processes with each extra
``XLA_FLAGS`` setting (XLA reads its flags once per process), alternating with the default.
``--against DIR`` also runs every variant on another checkout of suspjax (``DIR`` first on
``PYTHONPATH``, e.g. a ``git worktree`` of an earlier commit), alternating process by
process. With several rounds the table gives, beside the fastest round's row, the median of
each round's gradient / forward (both timed in one process, so a process that runs slow
slows both: on a noisy machine the steadier comparison; docs/PERFORMANCE.md, run 14).

    python benchmarks/gradient_scaling.py [--quick] [--cpu-threads N] [--rounds N]
                                          [--xla-flags "FLAGS;FLAGS"] [--against DIR]
"""

from __future__ import annotations

import json
import os
import re
import statistics
import sys
import time

from _common import (  # noqa: I001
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
exit_on_help(ARGS, __doc__, {"--rounds": 1, "--xla-flags": 1, "--against": 1, "--worker": 0})
WORKER = "--worker" in ARGS
ROUNDS = int_option(ARGS, "--rounds") or 1
if "--xla-flags" in ARGS and ARGS.index("--xla-flags") + 1 >= len(ARGS):
    sys.exit('--xla-flags: give the extra XLA_FLAGS of each variant, ";"-separated')
EXTRA = (
    [f.strip() for f in ARGS[ARGS.index("--xla-flags") + 1].split(";") if f.strip()]
    if "--xla-flags" in ARGS
    else []
)
AGAINST = against_option(ARGS)


def _launch() -> int:
    """Run the default and each ``--xla-flags`` variant as workers, on this checkout and on
    ``--against``'s, alternating."""
    passed = without(without(without(ARGS, "--xla-flags"), "--rounds"), "--against")
    codes = {"this checkout": None} | ({f"commit {commit_of(AGAINST)}": AGAINST} if AGAINST else {})
    variants = [(code, flags) for code in codes for flags in [""] + EXTRA]
    results: dict[tuple, list[dict]] = {v: [] for v in variants}
    for _ in range(ROUNDS):
        for code, flags in variants:
            env = dict(os.environ)
            env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + flags).strip()
            result = checkout_worker(
                [sys.executable, __file__, *passed, "--worker"], codes[code], env
            )
            if result is None:
                return 1
            results[(code, flags)].append(result)
    _report(variants, results)
    return 0


def _report(variants, results):
    rows = []
    for code, flags in variants:
        runs = results[(code, flags)]
        for i in range(len(runs[0]["rows"])):
            # the round whose gradient ran fastest at this batch
            best = min((r["rows"][i] for r in runs), key=lambda r: r["gradient_cpu_s"])
            median = statistics.median(r["rows"][i]["measured_ratio"] for r in runs)
            rows.append(
                {"suspjax": code, "xla_flags": flags or "(defaults)", **best, "median": median}
            )
    print(
        table(
            rows,
            [
                ("suspjax", "suspjax"),
                ("xla_flags", "XLA_FLAGS"),
                ("B", "B"),
                ("forward_cpu_s", "forward s"),
                ("gradient_cpu_s", "gradient s"),
                ("measured_ratio", "measured"),
                ("median", "median of rounds"),
                ("launches_ratio", "launches"),
                ("ops_ratio", "operations"),
                ("traffic_ratio", "traffic"),
                ("forward_ns_per_launch", "fwd ns/launch"),
                ("gradient_ns_per_launch", "grad ns/launch"),
                ("gradient_temp_MiB", "grad temp MiB"),
            ],
        )
    )
    first = results[variants[0]][0]
    write_json(
        "gradient_scaling" + first["threads_suffix"],
        {
            "machine": first["machine"],
            "options": first["options"],
            "rounds": ROUNDS,
            "variants": {
                f"{code}: {flags or '(defaults)'}": results[(code, flags)]
                for code, flags in variants
            },
            "rows": rows,
        },
    )


if __name__ == "__main__" and not WORKER:  # the launcher: no JAX here
    sys.exit(_launch())

OPTS = setup(ARGS)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import block, machine, threads_suffix  # noqa: E402
from gradient import DT, SPEC, TUNABLE, VEHICLE, roads  # noqa: E402
from hlo_profile import _FREE, _KERNELS, INSTRUCTION, Hlo, _elements  # noqa: E402

import suspjax  # noqa: E402
from suspjax import fast  # noqa: E402

BATCHES = (16, 256, 1024) if OPTS["quick"] else (16, 64, 128, 256, 1024)
DURATION = 3.0
REPEATS = 5


def _trip_count(line: str) -> int:
    match = re.search(r'known_trip_count":\{"n":"(\d+)"', line)
    if not match:
        raise RuntimeError(f"a while loop without a known trip count: {line[:200]}")
    return int(match.group(1))


def counted(hlo: Hlo, comp: str) -> tuple[int, int, int]:
    """(kernel launches, elementwise operations, bytes moved) of one execution of ``comp``,
    each while loop's body counted as many times as it runs (bytes: each kernel's reads and
    writes, :meth:`hlo_profile.Hlo.traffic`)."""
    launches = ops = moved = 0
    for line in hlo.comps.get(comp, []):
        m = INSTRUCTION.match(line)
        if not m:
            continue
        op = m.group(2)
        if op == "while":
            body = re.search(r"body=%?([\w.\-]+)", line).group(1)
            n = _trip_count(line)
            k, w, b = counted(hlo, body)
            launches, ops, moved = launches + n * k, ops + n * w, moved + n * b
        elif op in ("call", "conditional"):
            for callee in re.findall(r"(?:to_apply|branch_computations)=\{?%?([\w.\-]+)", line):
                k, w, b = counted(hlo, callee)
                launches, ops, moved = launches + k, ops + w, moved + b
        elif op in _KERNELS:
            launches += 1
            moved += sum(hlo.traffic(comp, line))
            if op == "fusion":
                ops += hlo.work(re.search(r"calls=%?([\w.\-]+)", line).group(1))
            elif op not in _FREE:
                ops += _elements(m.group(1))
    return launches, ops, moved


def _entry(text: str) -> str:
    return re.search(r"^ENTRY %?([\w.\-]+)", text, re.M).group(1)


def measure(batch_size: int) -> dict:
    batch = roads(batch_size, DURATION)
    loss = fast.make_loss(fast.front_axle(), fast.fuzzy_controller(), TUNABLE, VEHICLE, DT, SPEC)
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), TUNABLE.raw)
    programs = {
        "forward": jax.jit(lambda p, r: loss(p, r)[0]),
        "gradient": jax.jit(jax.value_and_grad(lambda p, r: loss(p, r)[0])),
    }
    row = {"B": batch_size, "duration_s": DURATION}
    compiled = {}
    for name, fn in programs.items():
        t0 = time.perf_counter()
        compiled[name] = fn.lower(raw, batch).compile()
        row[f"{name}_compile_s"] = time.perf_counter() - t0
        text = compiled[name].as_text()
        launches, ops, moved = counted(Hlo(text), _entry(text))
        row[f"{name}_launches"], row[f"{name}_ops"] = launches, ops
        row[f"{name}_MiB_moved"] = moved / 2**20
        # XLA's temporaries: for the gradient, mostly what the adjoint stores per step
        row[f"{name}_temp_MiB"] = compiled[name].memory_analysis().temp_size_in_bytes / 2**20
    best = {name: float("inf") for name in compiled}
    for f in compiled.values():
        block(f(raw, batch))
    for _ in range(REPEATS):
        for name, f in compiled.items():
            c0 = time.process_time()
            block(f(raw, batch))
            best[name] = min(best[name], time.process_time() - c0)
    row.update(
        forward_cpu_s=best["forward"],
        gradient_cpu_s=best["gradient"],
        measured_ratio=best["gradient"] / best["forward"],
        launches_ratio=row["gradient_launches"] / row["forward_launches"],
        ops_ratio=row["gradient_ops"] / row["forward_ops"],
        traffic_ratio=row["gradient_MiB_moved"] / row["forward_MiB_moved"],
        forward_ns_per_launch=best["forward"] / row["forward_launches"] * 1e9,
        gradient_ns_per_launch=best["gradient"] / row["gradient_launches"] * 1e9,
    )
    print(row, file=sys.stderr, flush=True)
    return row


if __name__ == "__main__":
    print(
        json.dumps(
            {
                "machine": machine(),
                "options": OPTS,
                "threads_suffix": threads_suffix(),
                "suspjax": suspjax.__file__,
                "rows": [measure(b) for b in BATCHES],
            }
        )
    )
