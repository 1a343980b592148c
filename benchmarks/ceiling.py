"""The machine's ceiling: float32 matrix-product FLOP/s and elementwise exp/FMA rates.

python benchmarks/ceiling.py [--quick] [--flag]
"""

from __future__ import annotations

import sys

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={})

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import machine, timed, write_json  # noqa: E402


def main():
    rows = []
    for n in (1024, 2048) if OPTS["quick"] else (1024, 2048, 4096):
        a = jax.random.normal(jax.random.PRNGKey(0), (n, n), jnp.float32)
        b = jax.random.normal(jax.random.PRNGKey(1), (n, n), jnp.float32)
        f = jax.jit(lambda x, y: x @ y)
        t = timed(f, a, b, repeats=5)
        rows.append(
            {
                "row": f"matmul {n}x{n} float32",
                "GFLOP_per_s": 2 * n**3 / t["wall_s"] / 1e9,
                "GFLOP_per_cpu_s": 2 * n**3 / t["cpu_s"] / 1e9,
            }
        )
        print(rows[-1], flush=True)
    x = jax.random.uniform(jax.random.PRNGKey(2), (1 << 22,), jnp.float32)
    t = timed(jax.jit(jnp.exp), x, repeats=5)
    rows.append({"row": "exp, 4M float32", "G_per_s": x.size / t["wall_s"] / 1e9})
    f = jax.jit(lambda v: jax.lax.fori_loop(0, 64, lambda i, y: y * 0.999 + 0.001, v))
    t = timed(f, x[: 1 << 16], repeats=5)
    rows.append(
        {
            "row": "multiply-add chain, 64K float32 x 64",
            "GFLOP_per_s": 2 * 64 * (1 << 16) / t["wall_s"] / 1e9,
        }
    )
    for r in rows[-2:]:
        print(r, flush=True)
    best = max(r.get("GFLOP_per_s", 0.0) for r in rows if r["row"].startswith("matmul"))
    write_json(
        "ceiling", {"machine": machine(), "options": OPTS, "rows": rows, "matmul_GFLOP_per_s": best}
    )


if __name__ == "__main__":
    main()
