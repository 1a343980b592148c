"""How XLA's CPU runtime compiles and runs a program: its thread pool, its compile options.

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

:func:`fast_compile_options` gives the per-program compile options of the tuning step: a
program compiled once per tune and run a few hundred times, whose compile is most of a
short tune's first seconds (docs/PERFORMANCE.md, attempt 48).

:func:`retain_freed_memory` sets glibc's allocator to keep the memory a program frees, so a
large program's temporaries are not faulted in afresh at every call (docs/PERFORMANCE.md,
attempt 84). :func:`wide_batch_compile_options` gives the per-program options of a wide batch:
its kernels vectorised 512 bits wide (attempt 85).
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


# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_M_ARENA_MAX = -8
_INT_MAX = 2**31 - 1


def _glibc():
    """The process's C library when it is glibc (which has ``mallopt``), else ``None``."""
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # noqa: B018 (only glibc has it)
    except (OSError, AttributeError, TypeError):  # not glibc (macOS, musl, Windows)
        return None
    return libc


def retain_freed_memory() -> bool:
    """Keep the memory a program frees for the next call instead of returning it to the OS.

    XLA:CPU allocates a program's temporaries at every call. Above glibc's mmap threshold
    (at most 32 MiB) each allocation is a fresh mapping, whose pages the kernel faults in
    and zeroes on first touch, and unmaps when it is freed: the adjoint gradient of
    1 024 roads × 1 s (42 MiB of temporaries) takes ≈ 10 700 page faults, ≈ 25 ms of
    system time, per call (docs/PERFORMANCE.md, attempt 84). This sets glibc's allocator to
    serve every size from its heap (``M_MMAP_MAX`` 0), to keep freed memory there
    (``M_TRIM_THRESHOLD`` 2 GiB) and to give every thread the one heap (``M_ARENA_MAX`` 1:
    XLA's worker threads would otherwise allocate from their own arenas, which map anything
    above 64 MiB afresh) — what ``MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=2147483647
    MALLOC_ARENA_MAX=1`` in the environment do.

    The price: the process keeps its peak memory until it exits. Worth it for a job that
    calls one large program many times (a wide-batch gradient, a sweep); small batches
    already reuse their memory (glibc's threshold adapts up to 32 MiB). Call it before the
    first JAX computation, so XLA's threads take the shared heap.

    Returns:
        ``True`` where the settings were applied; ``False`` where the C library is not glibc
        (nothing is changed: other allocators have their own settings).

    Raises:
        RuntimeError: JAX's backends have already started, or glibc refused a setting.
    """
    if backend_started():
        raise RuntimeError(
            "JAX's backends have already started, so XLA's threads may hold their own "
            "arenas; retain freed memory before the first JAX computation"
        )
    libc = _glibc()
    if libc is None:
        return False
    for name, option, value in (
        ("M_ARENA_MAX", _M_ARENA_MAX, 1),
        ("M_MMAP_MAX", _M_MMAP_MAX, 0),
        ("M_TRIM_THRESHOLD", _M_TRIM_THRESHOLD, _INT_MAX),
    ):
        if libc.mallopt(option, value) != 1:
            raise RuntimeError(f"glibc's mallopt refused {name}={value}")
    return True


#: XLA:CPU options for a program whose compile time matters more than a few per cent of its
#: run time: XLA's classic LLVM IR emitters instead of its MLIR fusion emitters. The tuning
#: step (16 roads × 3 s, value and gradient, adam) compiles 1.3× faster
#: (``benchmarks/gradient.py``: 5.8 → 4.4 s) and runs up to ≈ 4 % slower
#: (docs/PERFORMANCE.md, attempt 48).
FAST_COMPILE_CPU = {"xla_cpu_use_fusion_emitters": False}

#: XLA:CPU options for a wide-batch program (hundreds of roads or more, run many times):
#: its kernels vectorised 512 bits wide instead of XLA's 256. On this project's AVX-512
#: machine the closed loop over 1 024 / 8 192 roads ran 0.89× / 0.83× its time, the tuning
#: loss over 1 024 roads 0.87× (forward) and 0.89× (gradient); no gain at 16 roads
#: (``benchmarks/compile_options.py`` on one thread, docs/PERFORMANCE.md, attempt 85; with the
#: default two-thread pool not resolved: 0.92× on the closed loop, 1.03× / 1.09× on the
#: loss, between variants whose timings swung 0.76–1.27×). Results agree to
#: float32 rounding, not bit for bit. Where the CPU has no 512-bit vectors LLVM splits
#: them into the widths it has.
WIDE_BATCH_CPU = {"xla_cpu_prefer_vector_width": 512}


def _cpu_options(options: dict) -> dict | None:
    """``options`` where the default backend is CPU, ``XLA_FLAGS`` names none of them (the
    user's choice then applies to every program) and this JAX accepts them (checked by
    compiling a one-operation program with them); else ``None``."""
    import jax

    if jax.default_backend() != "cpu":
        return None
    flags = os.environ.get("XLA_FLAGS", "")
    if any(name in flags for name in options):
        return None
    options = dict(options)
    try:
        jax.jit(lambda x: x + 1.0, compiler_options=options).lower(0.0).compile()
    except (TypeError, RuntimeError):  # no compiler_options in jit; an unknown option
        return None
    return options


def fast_compile_options() -> dict | None:
    """Compile options (``jax.jit(..., compiler_options=...)``) that shorten the compile of
    the default backend at a small cost in run time: :data:`FAST_COMPILE_CPU` on CPU.

    Returns:
        The options, or ``None`` where there are none: a backend other than CPU, an
        ``XLA_FLAGS`` that names the option (the user's choice then applies to every
        program), or a JAX that does not know them (checked by compiling a one-operation
        program with them).
    """
    return _cpu_options(FAST_COMPILE_CPU)


def wide_batch_compile_options() -> dict | None:
    """Compile options (``jax.jit(..., compiler_options=...)``) for a wide-batch program
    on the default backend: :data:`WIDE_BATCH_CPU` on CPU.

    Not for small batches (16 roads × 3 s: forward 0.995×, gradient 1.01×), such as the
    tuning step's, which :func:`fast_compile_options` compiles with XLA's classic emitters.

    Returns:
        The options, or ``None`` as :func:`fast_compile_options`.
    """
    return _cpu_options(WIDE_BATCH_CPU)
