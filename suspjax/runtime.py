"""How many threads XLA's CPU runtime runs a compiled program on.

XLA:CPU executes the independent kernels of one program concurrently on a thread pool sized,
when JAX's backend starts, from the CPUs the process may run on. Each step of the batched
closed loop is ≈ 80–230 small kernels; on this project's 2-core machines handing them between
two threads costs more than it gains: one thread ran the 16-road forward 1.7× and its
gradient 1.5× faster, the 1024-road forward 1.46× (wall time, docs/PERFORMANCE.md,
attempt 43), but compiles are slower on one thread. JAX has no
option for the pool's size; its maintainers point to the process's CPU affinity
(jax-ml/jax#1539), which is what :func:`limit_cpu_threads` sets — only while the backend
starts, so the pool's threads keep the mask and the calling thread gets its CPUs back.

Linux only (``os.sched_setaffinity``). Host devices (``--xla_force_host_platform_device_count``)
share the one pool: a sharded run over N host devices wants N threads.
"""

from __future__ import annotations

import os


def backend_started() -> bool:
    """Whether JAX has created its backends (after which the pool's size is fixed)."""
    from jax._src import xla_bridge  # no public equivalent

    return bool(xla_bridge.backends_are_initialized())


def limit_cpu_threads(threads: int) -> int:
    """Start JAX's backends with a CPU thread pool of ``threads`` threads.

    Call it before the first JAX computation (importing suspjax computes nothing). It starts
    JAX's backends itself, so ``jax.distributed.initialize`` cannot follow it (pin each
    process instead, as ``benchmarks/closed_loop.py --processes``). The pool's threads run on
    the *first* ``threads`` CPUs the process may use — two such processes started side by
    side share them; give each its own CPUs (``taskset -c``) to use the others. The calling
    thread keeps all of its CPUs.

    Args:
        threads: whole number ≥ 1; more than the CPUs available means all of them.

    Returns:
        The number of CPUs the pool was given.

    Raises:
        ValueError: ``threads`` is not a whole number ≥ 1.
        RuntimeError: the backends have already started, or the platform cannot set CPU
            affinity (not Linux).
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads={threads!r}: give a whole number >= 1")
    if not hasattr(os, "sched_setaffinity"):
        raise RuntimeError("limiting the CPU threads needs os.sched_setaffinity (Linux)")
    if backend_started():
        raise RuntimeError(
            "JAX's backends have already started, so its CPU thread pool is sized; limit the "
            "threads before the first JAX computation"
        )
    import jax

    allowed = sorted(os.sched_getaffinity(0))
    chosen = set(allowed[: min(threads, len(allowed))])
    os.sched_setaffinity(0, chosen)
    try:
        jax.devices()  # creates the clients: the pool's threads inherit the mask
    finally:
        os.sched_setaffinity(0, set(allowed))
    return len(chosen)
