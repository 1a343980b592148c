"""Store a residual or recompute it? The price of one stored ``(B,)`` array per time step.

A reverse-mode time loop either keeps a value of every step for the backward pass or
recomputes it there. This times both on a loop shaped like the adjoint's
(``suspjax.fast.adjoint``: a forward scan writing into one ``(n_steps, ...)`` buffer, then a
reverse scan reading it back), for ``K`` Gaussian memberships per step (the FLC's
``exp(-(x - c)² / 2σ²)``, 20 per step on the front axle): ``store`` writes the ``K``
values in the forward and reads them in the backward; ``recompute`` stores only the input
``x`` and evaluates the ``K`` exponentials again. Each program runs forward and backward
once per call (minimum of 5 calls, µs per step). Where ``store`` is the slower, keeping the
values the backward needs costs more memory traffic than recomputing them
(docs/PERFORMANCE.md, attempt 75).

    python benchmarks/store_or_recompute.py [--cpu-threads N] [--quick]
"""

from __future__ import annotations

import sys

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={})

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import machine, table, threads_suffix, timed, write_json  # noqa: E402

N_STEPS = 3000  # 3 s at dt = 1e-3, as benchmarks/gradient_scaling.py
BATCHES = (64, 1024) if OPTS["quick"] else (16, 64, 256, 1024)
K = 20


def memberships(x):
    return [jnp.exp(-0.5 * ((x - 0.1 * j) * (1.0 + 0.01 * j)) ** 2) for j in range(K)]


def store(x0):
    buf = jnp.zeros((N_STEPS, K, x0.shape[0]), x0.dtype)

    def forward(carry, k):
        x, buf = carry
        e = memberships(x)
        buf = jax.lax.dynamic_update_index_in_dim(buf, jnp.stack(e), k, 0)
        return (x + 1e-3 * sum(e), buf), None

    (x, buf), _ = jax.lax.scan(forward, (x0, buf), jnp.arange(N_STEPS))

    def backward(acc, k):
        e = jax.lax.dynamic_index_in_dim(buf, k, 0, keepdims=False)
        return 0.999 * acc + jnp.sum(e, axis=0), None

    return jax.lax.scan(backward, x, jnp.arange(N_STEPS), reverse=True)[0]


def recompute(x0):
    xs = jnp.zeros((N_STEPS, x0.shape[0]), x0.dtype)

    def forward(carry, k):
        x, xs = carry
        e = memberships(x)
        xs = jax.lax.dynamic_update_index_in_dim(xs, x, k, 0)
        return (x + 1e-3 * sum(e), xs), None

    (x, xs), _ = jax.lax.scan(forward, (x0, xs), jnp.arange(N_STEPS))

    def backward(acc, k):
        e = memberships(jax.lax.dynamic_index_in_dim(xs, k, 0, keepdims=False))
        return 0.999 * acc + sum(e), None

    return jax.lax.scan(backward, x, jnp.arange(N_STEPS), reverse=True)[0]


def per_step_us(fn, x0) -> float:
    compiled = jax.jit(fn).lower(x0).compile()
    return min(timed(compiled, x0, repeats=5)["walls"]) / N_STEPS * 1e6


def main() -> None:
    rows = []
    for batch in BATCHES:
        x0 = jnp.linspace(-1.0, 1.0, batch, dtype=jnp.float32)
        row = {"B": batch, "K": K, "stored_KiB_per_step": K * batch * 4 / 1024}
        row["store_us"] = per_step_us(store, x0)
        row["recompute_us"] = per_step_us(recompute, x0)
        row["store_over_recompute"] = row["store_us"] / row["recompute_us"]
        rows.append(row)
        print(row, file=sys.stderr, flush=True)
    print(
        table(
            rows,
            [
                ("B", "B"),
                ("stored_KiB_per_step", "stored KiB / step"),
                ("store_us", "store µs / step"),
                ("recompute_us", "recompute µs / step"),
                ("store_over_recompute", "store / recompute"),
            ],
        )
    )
    write_json(
        "store_or_recompute" + threads_suffix(),
        {"machine": machine(), "options": OPTS, "n_steps": N_STEPS, "rows": rows},
    )


if __name__ == "__main__":
    main()
