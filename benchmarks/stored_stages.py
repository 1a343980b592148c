"""The tuning gradient with the RK4 stages' values stored (``fast.front_axle(store_stages=True)``)
against recomputed (``store_stages=False``), in one process.

Compiles the forward and value-and-gradient of ``gradient.py``'s tuning loss (the thesis
FLC on the front axle, every group free) both ways at each batch, alternates their calls
(``_common.alternate``, minimum process CPU time over ``--calls``) and prints each
gradient over its own forward and over the default's forward, the stored gradient over the
default one, XLA's temporaries and the loss and gradient sums (equal: the change is exact).
The default (``"auto"``) stores them at batches of at most ``STACK_BELOW`` (64) roads and
recomputes them above (attempt 101), so there the default is the recomputed row; the stored
values are 64 B per road and step, which glibc maps afresh at every call unless freed memory
is kept (``--retain-memory``, docs/PERFORMANCE.md attempts 84, 86).

    taskset -c 0 python benchmarks/stored_stages.py --cpu-threads 1 [--retain-memory]
           [--roads 256,1024] [--duration 1] [--calls 9]
"""

from __future__ import annotations

import argparse
import sys
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

from _common import abs_sum, alternate, machine, table, threads_suffix, write_json  # noqa: E402
from gradient import roads  # noqa: E402
from gradient_inprocess import programs  # noqa: E402

VARIANTS = {"recomputed": False, "stored": True}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--roads", default="256,1024", help="batch sizes, comma-separated")
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--calls", type=int, default=9)
    parser.add_argument("--cpu-threads", default=None)
    parser.add_argument("--retain-memory", action="store_true", help="as the other benchmarks")
    args = parser.parse_args()
    try:
        batches = [int(b) for b in args.roads.split(",")]
    except ValueError:
        raise SystemExit(f"--roads {args.roads!r}: comma-separated whole numbers") from None
    if min(batches) < 1 or args.duration <= 0 or args.calls < 1:
        raise SystemExit("--roads and --calls: whole numbers >= 1; --duration: seconds > 0")
    rows = []
    for n in batches:
        batch = roads(n, args.duration)
        compiled, temp = {}, {}
        for label, store in VARIANTS.items():
            forward, gradient, raw = programs("suspjax", batch, store_stages=store)
            compiled[label, "forward"] = forward, (raw, batch)
            compiled[label, "gradient"] = gradient, (raw, batch)
            temp[label] = gradient.memory_analysis().temp_size_in_bytes / 2**20
        best, outputs = alternate(compiled, args.calls, clock=time.process_time)
        base = best["recomputed", "forward"]
        for label in VARIANTS:
            value, grad = outputs[label, "gradient"]
            rows.append(
                {
                    "stages": label,
                    "B": n,
                    "duration_s": args.duration,
                    "forward_cpu_s": best[label, "forward"],
                    "gradient_cpu_s": best[label, "gradient"],
                    "ratio": best[label, "gradient"] / best[label, "forward"],
                    "ratio_default_forward": best[label, "gradient"] / base,
                    "gradient_over_recomputed": best[label, "gradient"]
                    / best["recomputed", "gradient"],
                    "gradient_temp_MiB": temp[label],
                    "loss": f"{float(value):.7g}",
                    "gradient_abs_sum": f"{abs_sum(grad):.7g}",
                }
            )
    print(
        table(
            rows,
            [
                ("stages", "RK4 stages"),
                ("B", "B"),
                ("duration_s", "road s"),
                ("forward_cpu_s", "forward s"),
                ("gradient_cpu_s", "gradient s"),
                ("ratio", "grad / own forward"),
                ("ratio_default_forward", "grad / default forward"),
                ("gradient_over_recomputed", "gradient / recomputed's"),
                ("gradient_temp_MiB", "grad temp MiB"),
                ("loss", "loss"),
                ("gradient_abs_sum", "Σ|gradient|"),
            ],
        )
    )
    suffix = threads_suffix() + ("_retain" if "--retain-memory" in sys.argv else "")
    write_json("stored_stages" + suffix, {"machine": machine(), "calls": args.calls, "rows": rows})


if __name__ == "__main__":
    main()
