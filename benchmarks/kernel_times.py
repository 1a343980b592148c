"""Where the time of the tuning loss goes: each kernel's measured time, by source line.

``hlo_profile.py`` counts what each kernel of the loss's forward and gradient executes and
moves; this script measures how long each one runs. It compiles ``gradient.py``'s tuning
loss (the thesis FLC on the front axle, every group free) with XLA:CPU's per-kernel trace
annotations (``compiler_options={"xla_cpu_enable_xprof_traceme": True}``), times each
program untraced (the fastest of ``--calls`` calls, the two alternating after a warm-up:
``_common.alternate``), then records one call of each under ``jax.profiler`` and
sums the trace's kernel events by kernel, attributed (as ``hlo_profile.py`` does) to the
loop body — the forward's step loop, the gradient's forward step loop, its backward step
loop, or outside them — and to the source line of the kernel's root.

Tracing costs time of its own in every kernel event. The script reports it as the
*inflation per kernel call*: the traced kernels' summed time less the fastest untraced
call's, over the number of kernel calls — a lower bound, since the executor's own time
between kernels is in the untraced call but in no kernel event. ``corrected`` subtracts it
from every line (never below zero), so a corrected line is an upper bound on its kernels'
time: a line of many small kernels shrinks but stays uncertain, a few large kernels keep
their time and are the ones to trust (docs/PERFORMANCE.md, run 19). At a few hundred roads
the inflation is several times the kernels' own time and the corrected lines say little:
measure 1 024 roads or more.

    taskset -c 0 python benchmarks/kernel_times.py --cpu-threads 1 [--retain-memory]
           [--roads 1024] [--duration 1] [--store-stages] [--calls 5] [--top 25]
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import shutil
import sys
import tempfile

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

import jax  # noqa: E402
from _common import alternate, block, machine, table, threads_suffix, write_json  # noqa: E402
from gradient import DT, roads  # noqa: E402
from gradient_inprocess import programs  # noqa: E402
from hlo_profile import Hlo  # noqa: E402

#: The profiler's trace holds at most this many events; a call with more loses some.
TRACE_EVENTS = 1_000_000
#: A loop body of at least this many kernels is a time step (the front axle's: 111–253).
STEP_KERNELS = 60


def kernel_sites(compiled) -> dict:
    """``{kernel name: (loop, source line, bytes moved)}`` of a compiled program, ``loop``
    one of ``"forward steps"`` / ``"backward steps"`` (a ``while`` body of at least
    :data:`STEP_KERNELS` kernels: the time steps, backward where any kernel is a
    transpose), ``"chunk loops"`` (the other loops: 31 kernels per chunk of 100 steps on
    the front axle) or ``"outside loops"``."""
    hlo = Hlo(compiled.as_text())
    step_loops = {}
    for body in hlo.bodies:
        kernels, _, _ = hlo.profile(body)
        if sum(kernels.values()) >= STEP_KERNELS:
            backward = any(side == "bwd" for side, _, _ in kernels)
            step_loops[body] = "backward steps" if backward else "forward steps"
    sites = {}
    for comp in hlo.comps:
        loop = step_loops.get(comp, "chunk loops" if comp in hlo.bodies else "outside loops")
        for name, _, side, where, line in hlo.kernels(comp):
            sites[name] = (loop, f"{side} {where}", sum(hlo.traffic(comp, line)))
    return sites


def traced_kernels(fn, args) -> tuple[collections.Counter, collections.Counter, int]:
    """Summed duration (µs) and number of events per kernel name of one traced call, and
    the trace's event count."""
    folder = tempfile.mkdtemp(prefix="suspjax_trace_")
    try:
        jax.profiler.start_trace(folder, create_perfetto_trace=True)
        block(fn(*args))
        jax.profiler.stop_trace()
        (path,) = glob.glob(f"{folder}/plugins/profile/*/perfetto_trace.json.gz")
        with gzip.open(path) as f:
            events = json.load(f)["traceEvents"]
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    duration, calls = collections.Counter(), collections.Counter()
    for event in events:
        if event.get("ph") == "X":
            duration[event["name"]] += event.get("dur", 0)
            calls[event["name"]] += 1
    return duration, calls, len(events)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--roads", type=int, default=1024)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--top", type=int, default=25, help="lines shown per program")
    parser.add_argument(
        "--store-stages", action="store_true", help="fast.front_axle(store_stages=True)"
    )
    parser.add_argument("--calls", type=int, default=5, help="untraced calls (minimum)")
    parser.add_argument("--cpu-threads", default=None)
    parser.add_argument("--retain-memory", action="store_true", help="as the other benchmarks")
    args = parser.parse_args()
    if args.roads < 1 or args.duration <= 0 or args.calls < 1 or args.top < 1:
        raise SystemExit("--roads, --calls, --top: whole numbers >= 1; --duration: seconds > 0")
    batch = roads(args.roads, args.duration)
    n_steps = round(args.duration / DT)
    forward, gradient, raw = programs(
        "suspjax",
        batch,
        compiler_options={"xla_cpu_enable_xprof_traceme": True},
        store_stages=True if args.store_stages else None,
    )
    compiled = {"forward": (forward, (raw, batch)), "gradient": (gradient, (raw, batch))}
    fastest, _ = alternate(compiled, args.calls)  # untraced, wall time
    rows, summary = [], []
    for label, (fn, fn_args) in compiled.items():
        sites = kernel_sites(fn)
        untraced = fastest[label]
        duration, calls, n_events = traced_kernels(fn, fn_args)
        if n_events >= TRACE_EVENTS:
            print(f"warning: the {label}'s trace is full ({n_events} events): use --duration less")
        known = [k for k in duration if k in sites]
        traced_s = sum(duration[k] for k in known) / 1e6
        n_calls = sum(calls[k] for k in known)
        inflation = max(0.0, (traced_s - untraced) / n_calls)
        by_line = collections.defaultdict(lambda: [0.0, 0, 0.0])
        for k in known:
            loop, where, moved = sites[k]
            entry = by_line[loop, where]
            entry[0] += duration[k] / 1e6
            entry[1] += calls[k]
            entry[2] += moved * calls[k]
        corrected = {key: max(0.0, t - n * inflation) for key, (t, n, _) in by_line.items()}
        total = sum(corrected.values())
        summary.append(
            {
                "program": label,
                "untraced_s": untraced,
                "traced_kernels_s": traced_s,
                "kernel_calls": n_calls,
                "inflation_us_per_call": inflation * 1e6,
                "corrected_total_s": total,
            }
        )
        for key in sorted(corrected, key=corrected.get, reverse=True)[: args.top]:
            t, n, moved = by_line[key]
            rows.append(
                {
                    "program": label,
                    "loop": key[0],
                    "line": key[1],
                    "kernels_per_step": n / n_steps,
                    "traced_ms": t * 1e3,
                    "corrected_ms": corrected[key] * 1e3,
                    "corrected_us_per_step": corrected[key] * 1e6 / n_steps,
                    "share": corrected[key] / total if total else 0.0,
                    "KiB_per_call": moved / n / 2**10,
                }
            )
    print(
        table(
            summary,
            [
                ("program", "program"),
                ("untraced_s", "untraced s"),
                ("traced_kernels_s", "traced kernels s"),
                ("kernel_calls", "kernel calls"),
                ("inflation_us_per_call", "inflation µs / call"),
                ("corrected_total_s", "corrected total s"),
            ],
        )
    )
    print(
        table(
            rows,
            [
                ("program", "program"),
                ("loop", "loop"),
                ("line", "kernel root's line"),
                ("kernels_per_step", "kernels / step"),
                ("traced_ms", "traced ms"),
                ("corrected_ms", "corrected ms"),
                ("corrected_us_per_step", "µs / step"),
                ("share", "share"),
                ("KiB_per_call", "KiB / call"),
            ],
        )
    )
    suffix = threads_suffix() + ("_retain" if "--retain-memory" in sys.argv else "")
    suffix += "_stored" if args.store_stages else ""
    write_json(
        "kernel_times" + suffix,
        {
            "machine": machine(),
            "B": args.roads,
            "duration_s": args.duration,
            "store_stages": args.store_stages,
            "summary": summary,
            "rows": rows,
        },
    )


if __name__ == "__main__":
    main()
