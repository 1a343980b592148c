"""XLA:CPU compile options against XLA's defaults, each program compiled both ways in one process.

``suspjax.runtime.wide_batch_compile_options`` (kernels vectorised 512 bits wide) and, as a
stand-in for a CPU without AVX-512 as far as XLA's option restricts its code, the same with
``xla_cpu_max_isa=AVX2``. Two workloads: ``closed_loop.py``'s batched forward (the front
axle, the thesis FLC, metrics, 5 s roads) at B = 1 024 and 8 192, and ``gradient.py``'s
tuning loss (forward and value-and-gradient) at 16 roads × 3 s and 1 024 roads × 1 s.
Every variant of a workload is compiled in this process and their calls alternate (minimum
of ``--calls``), so what the machine does to all of them cancels; the outputs' sums show
that they compute the same (to float32 rounding).

    python benchmarks/compile_options.py [--quick] [--calls N] [--cpu-threads N]
"""

from __future__ import annotations

import sys

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={"--calls": 1})

import closed_loop  # noqa: E402
import jax  # noqa: E402
from _common import (  # noqa: E402
    abs_sum,
    alternate,
    int_option,
    machine,
    table,
    threads_suffix,
    write_json,
)
from gradient import roads as loss_roads  # noqa: E402
from gradient_inprocess import programs  # noqa: E402

from suspjax.runtime import WIDE_BATCH_CPU  # noqa: E402

VARIANTS = {
    "XLA's defaults": None,
    "wide batch (512-bit)": dict(WIDE_BATCH_CPU),
    "AVX2": {"xla_cpu_max_isa": "AVX2"},
    "AVX2, 512-bit": {"xla_cpu_max_isa": "AVX2", **WIDE_BATCH_CPU},
}
CLOSED_LOOP = (1024,) if OPTS["quick"] else (1024, 8192)
LOSS = ((1024, 1.0),) if OPTS["quick"] else ((16, 3.0), (1024, 1.0))


def closed_loop_rows(calls: int) -> list[dict]:
    rows = []
    for n in CLOSED_LOOP:
        roads = closed_loop.make_roads(n)
        run = closed_loop.fast_forward()
        compiled = {
            name: (jax.jit(run, compiler_options=o).lower(roads).compile(), (roads,))
            for name, o in VARIANTS.items()
        }
        best, out = alternate(compiled, calls)
        base = best["XLA's defaults"]
        for name in VARIANTS:
            rows.append(
                {
                    "program": "closed loop (forward, metrics)",
                    "B": n,
                    "duration_s": closed_loop.DURATION,
                    "options": name,
                    "seconds": best[name],
                    "M_road_steps_per_s": n * closed_loop.N_STEPS / best[name] / 1e6,
                    "time_over_default": best[name] / base,
                    "output_abs_sum": f"{abs_sum(out[name][0]):.7g}",
                }
            )
    return rows


def loss_rows(calls: int) -> list[dict]:
    rows = []
    for n, duration in LOSS:
        batch = loss_roads(n, duration)
        compiled = {}
        for name, o in VARIANTS.items():
            forward, gradient, raw = programs("suspjax", batch, compiler_options=o)
            compiled[name, "forward"] = forward, (raw, batch)
            compiled[name, "gradient"] = gradient, (raw, batch)
        best, out = alternate(compiled, calls)
        for name in VARIANTS:
            for part in ("forward", "gradient"):
                rows.append(
                    {
                        "program": f"tuning loss ({part})",
                        "B": n,
                        "duration_s": duration,
                        "options": name,
                        "seconds": best[name, part],
                        "time_over_default": best[name, part] / best["XLA's defaults", part],
                        "grad_over_forward": (
                            best[name, "gradient"] / best[name, "forward"]
                            if part == "gradient"
                            else None
                        ),
                        "output_abs_sum": f"{abs_sum(out[name, part]):.7g}",
                    }
                )
    return rows


def main():
    calls = int_option(sys.argv, "--calls") or 5
    rows = closed_loop_rows(calls) + loss_rows(calls)
    print(
        table(
            rows,
            [
                ("program", "program"),
                ("B", "B"),
                ("duration_s", "road s"),
                ("options", "compile options"),
                ("seconds", "s (wall, min)"),
                ("M_road_steps_per_s", "M road-steps/s"),
                ("time_over_default", "time / XLA's defaults"),
                ("grad_over_forward", "grad / forward"),
                ("output_abs_sum", "Σ|output|"),
            ],
        )
    )
    write_json(
        "compile_options" + threads_suffix(),
        {"machine": machine(), "calls": calls, "variants": VARIANTS, "rows": rows},
    )


if __name__ == "__main__":
    main()
