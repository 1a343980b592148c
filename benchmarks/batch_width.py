"""The tuning loss's time per road and step against the batch's width, unpadded.

Each width's forward and value-and-gradient of ``gradient.py``'s tuning loss (the thesis
FLC on the front axle, every group free; ``gradient_inprocess.programs``) compiled
``--copies`` times with ``block_size=None`` (the batch as it is: ``block_size="auto"``
would pad 1 024 roads to 1 040), every program alternating in one process
(``_common.alternate``, the fastest of ``--calls``), so that what the machine does between
processes cancels and the copies show what one program's placement does. Per road and
step: the median over the copies, and the gradient over the forward. How attempt 93
(docs/PERFORMANCE.md) was found: widths whose float32 arrays span a multiple of 4 KiB
(1 024, 2 048 roads) cost the gradient 12-25 % more per road and step than their
neighbours (run 20).

    taskset -c 0 python benchmarks/batch_width.py --cpu-threads 1 --retain-memory
           [--widths 1008,1024,1040] [--copies 2] [--calls 5] [--duration 1]
           [--store-stages]
"""

from __future__ import annotations

import argparse
import statistics
import sys

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

from _common import alternate, machine, table, threads_suffix, write_json  # noqa: E402
from gradient import DT, roads  # noqa: E402
from gradient_inprocess import programs  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--widths", default="1008,1024,1040", help="roads, comma-separated")
    parser.add_argument("--copies", type=int, default=2)
    parser.add_argument("--calls", type=int, default=5)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--store-stages", action="store_true")
    parser.add_argument("--cpu-threads", default=None)
    parser.add_argument("--retain-memory", action="store_true", help="as the other benchmarks")
    args = parser.parse_args()
    try:
        widths = [int(w) for w in args.widths.split(",")]
    except ValueError:
        widths = []
    if not widths or min(widths) < 1:
        raise SystemExit(f"--widths: whole numbers >= 1, comma-separated (got {args.widths!r})")
    if args.copies < 1 or args.calls < 1 or args.duration <= 0:
        raise SystemExit("--copies and --calls: whole numbers >= 1; --duration: seconds > 0")
    compiled, batches = {}, {width: roads(width, args.duration) for width in widths}
    for copy in range(args.copies):
        for width in widths:
            batch = batches[width]
            forward, gradient, raw = programs(
                "suspjax",
                batch,
                store_stages=True if args.store_stages else None,
                loss_options={"block_size": None},
            )
            compiled[width, copy, "forward"] = forward, (raw, batch)
            compiled[width, copy, "gradient"] = gradient, (raw, batch)
    best, _ = alternate(compiled, args.calls)
    steps = round(args.duration / DT)
    rows = []
    for width in widths:
        per = {
            kind: [best[width, c, kind] / (width * steps) * 1e9 for c in range(args.copies)]
            for kind in ("forward", "gradient")
        }
        fwd, grad = statistics.median(per["forward"]), statistics.median(per["gradient"])
        rows.append(
            {
                "width": width,
                "array_bytes": width * batches[width].dtype.itemsize,
                "forward_ns_per_road_step": fwd,
                "gradient_ns_per_road_step": grad,
                "ratio": grad / fwd,
                "forward_copies_ns": per["forward"],
                "gradient_copies_ns": per["gradient"],
            }
        )
    print(
        table(
            rows,
            [
                ("width", "roads"),
                ("array_bytes", "bytes per array"),
                ("forward_ns_per_road_step", "forward ns / road-step"),
                ("gradient_ns_per_road_step", "gradient ns / road-step"),
                ("ratio", "grad / forward"),
            ],
        )
    )
    write_json(
        "batch_width" + threads_suffix() + ("_stored" if args.store_stages else ""),
        {
            "machine": machine(),
            "duration_s": args.duration,
            "copies": args.copies,
            "calls": args.calls,
            "store_stages": args.store_stages,
            "rows": rows,
        },
    )


if __name__ == "__main__":
    main()
