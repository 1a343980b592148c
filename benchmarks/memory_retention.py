"""What glibc's returning of freed memory costs the tuning loss's gradient, in one process.

XLA:CPU allocates a program's temporaries at every call; above glibc's mmap threshold (at
most 32 MiB) each is a fresh mapping whose pages the kernel faults in and zeroes on first
touch. ``suspjax.runtime.retain_freed_memory`` (``--retain-memory`` of the entry points) keeps
them in the heap instead. This script prices the difference on ``gradient.py``'s tuning loss
without comparing processes (whose timings swing by up to 30 % here): it retains memory,
then alternates calls that run on *fresh* pages (``malloc_trim(0)`` just before: glibc
hands the freed heap back to the kernel, so the call faults its temporaries in again, as a
fresh mapping does by default) with calls that run on *kept* ones. It prints, per batch,
the temporaries XLA reports, the page faults and system time per call, each program's
minimum CPU time in both conditions and the gradient over its own forward. Below 32 MiB of
temporaries glibc's adaptive threshold already keeps them after the first call; the column
"faults, default" checks that trimmed calls fault as a default process does: a child
process without retained memory counts the page faults of its gradient's later calls.

    python benchmarks/memory_retention.py [--quick] [--calls 9] [--cpu-threads N]
"""

from __future__ import annotations

import ctypes
import resource
import statistics
import sys
import time

from _common import setup  # noqa: I001

CHILD = "--child" in sys.argv  # the default process of "faults, default"
OPTS = setup(
    sys.argv[1:] if CHILD else [*sys.argv[1:], "--retain-memory"],
    doc=__doc__,
    options={"--calls": 1, "--child": 2},
)

import json  # noqa: E402
import subprocess  # noqa: E402

from _common import block, int_option, machine, table, threads_suffix, write_json  # noqa: E402
from gradient import roads  # noqa: E402
from gradient_inprocess import programs  # noqa: E402

BATCHES = ((1024, 1.0),) if OPTS["quick"] else ((1024, 1.0), (1024, 3.0))
LIBC = ctypes.CDLL(None)


def one_call(fn, args, fresh: bool) -> tuple[float, int, float]:
    """CPU seconds, minor page faults and system seconds of one call of ``fn``."""
    if fresh:
        LIBC.malloc_trim(0)  # the freed heap back to the kernel: the next touch faults
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.process_time()
    block(fn(*args))
    cpu = time.process_time() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return cpu, r1.ru_minflt - r0.ru_minflt, r1.ru_stime - r0.ru_stime


def default_faults(n_roads: int, duration: float) -> float:
    """Median page faults of a default process's gradient calls 2-4 (``--child``)."""
    cmd = [sys.executable, __file__, "--child", str(n_roads), str(duration)]
    if OPTS["cpu_threads"]:
        cmd += ["--cpu-threads", str(OPTS["cpu_threads"])]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])["faults"]


def child(n_roads: int, duration: float) -> None:
    batch = roads(n_roads, duration)
    _, gradient, raw = programs("suspjax", batch)
    counts = [one_call(gradient, (raw, batch), fresh=False)[1] for _ in range(4)]
    print(json.dumps({"faults": statistics.median(counts[1:])}))


def measure(n_roads: int, duration: float, calls: int) -> dict:
    batch = roads(n_roads, duration)
    forward, gradient, raw = programs("suspjax", batch)
    temporaries = gradient.memory_analysis().temp_size_in_bytes / 2**20
    samples = {(p, f): [] for p in ("forward", "gradient") for f in (True, False)}
    for fn in (forward, gradient):
        block(fn(raw, batch))
    for _ in range(calls):
        for name, fn in (("forward", forward), ("gradient", gradient)):
            for fresh in (True, False):
                samples[name, fresh].append(one_call(fn, (raw, batch), fresh))

    def best(name, fresh):
        return min(s[0] for s in samples[name, fresh])

    def faults(name, fresh):
        return statistics.median(s[1] for s in samples[name, fresh])

    def system(name, fresh):
        return statistics.mean(s[2] for s in samples[name, fresh])

    return {
        "B": n_roads,
        "duration_s": duration,
        "gradient_temporaries_MiB": temporaries,
        "gradient_faults_default": default_faults(n_roads, duration),
        "gradient_faults_fresh": faults("gradient", True),
        "gradient_faults_kept": faults("gradient", False),
        "gradient_sys_s_fresh": system("gradient", True),
        "gradient_sys_s_kept": system("gradient", False),
        "forward_cpu_s_fresh": best("forward", True),
        "forward_cpu_s_kept": best("forward", False),
        "gradient_cpu_s_fresh": best("gradient", True),
        "gradient_cpu_s_kept": best("gradient", False),
        "ratio_fresh": best("gradient", True) / best("forward", True),
        "ratio_kept": best("gradient", False) / best("forward", False),
        "gradient_kept_over_fresh": best("gradient", False) / best("gradient", True),
    }


def main():
    if CHILD:
        i = sys.argv.index("--child")
        return child(int(sys.argv[i + 1]), float(sys.argv[i + 2]))
    calls = int_option(sys.argv, "--calls") or 9
    rows = [measure(b, d, calls) for b, d in BATCHES]
    print(
        table(
            rows,
            [
                ("B", "B"),
                ("duration_s", "road s"),
                ("gradient_temporaries_MiB", "temporaries MiB"),
                ("gradient_faults_default", "faults / call, default"),
                ("gradient_faults_fresh", "fresh"),
                ("gradient_faults_kept", "kept"),
                ("gradient_sys_s_fresh", "system s / call, fresh"),
                ("gradient_sys_s_kept", "kept"),
                ("gradient_cpu_s_fresh", "gradient s, fresh"),
                ("gradient_cpu_s_kept", "kept"),
                ("ratio_fresh", "grad / forward, fresh"),
                ("ratio_kept", "kept"),
                ("gradient_kept_over_fresh", "gradient kept / fresh"),
            ],
        )
    )
    write_json(
        "memory_retention" + threads_suffix(),
        {"machine": machine(), "calls": calls, "rows": rows},
    )


if __name__ == "__main__":
    main()
