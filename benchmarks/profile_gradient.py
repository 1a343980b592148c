"""Where the tuning loss's gradient spends its time, sampled with Linux ``perf``.

Compiles ``gradient.py``'s tuning loss (value and gradient, or with ``--forward`` the forward
alone) over ``--roads`` × ``--duration`` roads, calls it once, then samples this process with
``perf record -F 999 -p PID`` for ``--seconds`` while calling it in a loop (so the compile is
not in the samples). Prints the samples' shares by shared object — XLA's compiled kernels
appear as ``[JIT] tid N``, XLA's runtime (the thunk executor) as ``libjax_common.so``, the
operating system (page faults, zeroing fresh pages) as ``[kernel.kallsyms]`` — and the
most sampled symbols (docs/PERFORMANCE.md, run 17). Needs ``perf`` and permission to attach
to one's own process (``kernel.perf_event_paranoid`` ≤ 2).

    python benchmarks/profile_gradient.py [--roads 1024] [--duration 1] [--seconds 8]
           [--forward] [--top 12] [--cpu-threads N] [--retain-memory]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

from _common import block, machine, table, threads_suffix, write_json  # noqa: E402
from gradient import roads  # noqa: E402
from gradient_inprocess import programs  # noqa: E402


def shares(data: Path, sort: str) -> list[tuple[float, str]]:
    """``(percent, what)`` rows of ``perf report --sort SORT``, largest first."""
    report = subprocess.run(
        ["perf", "report", "-i", str(data), "--sort", sort, "--stdio"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = []
    for line in report.splitlines():
        head, _, rest = line.strip().partition("%")
        if line.lstrip().startswith("#") or not rest:
            continue
        try:
            rows.append((float(head), " ".join(rest.split())))
        except ValueError:
            continue
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--roads", type=int, default=1024)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--forward", action="store_true", help="the forward, not the gradient")
    parser.add_argument("--top", type=int, default=12, help="symbols shown")
    parser.add_argument("--cpu-threads", default=None)
    parser.add_argument("--retain-memory", action="store_true", help="as the other benchmarks")
    args = parser.parse_args()
    if args.roads < 1 or args.top < 1 or args.duration <= 0 or args.seconds <= 0:
        raise SystemExit("--roads, --top: whole numbers >= 1; --duration, --seconds: > 0")
    if shutil.which("perf") is None:
        raise SystemExit("needs Linux perf (`perf record`) on PATH")
    n_roads, duration, seconds, top = args.roads, args.duration, args.seconds, args.top
    part = "forward" if args.forward else "gradient"
    batch = roads(n_roads, duration)
    forward, gradient, raw = programs("suspjax", batch)
    fn = forward if part == "forward" else gradient
    block(fn(raw, batch))
    folder = Path(tempfile.mkdtemp(prefix="suspjax_perf_"))
    data = folder / "perf.data"
    try:
        record = subprocess.Popen(
            ["perf", "record", "-F", "999", "-p", str(os.getpid()), "-o", str(data)]
            + ["--", "sleep", str(seconds)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        calls = 0
        while record.poll() is None:
            block(fn(raw, batch))
            calls += 1
        if record.returncode or not data.exists():
            raise SystemExit("perf record failed (is kernel.perf_event_paranoid <= 2?)")
        by_object = shares(data, "dso")
        by_symbol = shares(data, "dso,sym")[:top]
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows = [{"percent": p, "shared_object": what} for p, what in by_object]
    print(f"{part}, {n_roads} roads x {duration:g} s, {calls} calls sampled")
    print(table(rows, [("percent", "% of samples"), ("shared_object", "shared object")]))
    symbols = [{"percent": p, "symbol": what} for p, what in by_symbol]
    print(table(symbols, [("percent", "% of samples"), ("symbol", "shared object, symbol")]))
    write_json(
        f"profile_{part}" + threads_suffix(),
        {
            "machine": machine(),
            "B": n_roads,
            "duration_s": duration,
            "seconds": seconds,
            "calls": calls,
            "by_shared_object": rows,
            "top_symbols": symbols,
        },
    )


if __name__ == "__main__":
    main()
