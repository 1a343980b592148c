"""Shared plumbing of the ``python -m suspjax.*`` entry points: errors and exit codes.

Exit status: 0 success, 2 bad config or arguments (one line naming the key, the
value and what is allowed; no traceback unless ``--debug``), 3 a run diverged
(outputs for every other run are still written), 130 interrupted.
"""

from __future__ import annotations

import os
import sys
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path

from suspjax.io import remove_stale_temporaries
from suspjax.schema import ConfigError

EXIT_CONFIG = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


def run_main(main: Callable[[], int], debug: bool) -> int:
    """Call ``main`` and map failures to exit statuses and one-line messages."""
    try:
        return main()
    except ConfigError as err:
        if debug:
            traceback.print_exc()
        print(f"config error: {err}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


CPU_THREADS_ENV = "SUSPJAX_CPU_THREADS"


def add_cpu_threads_arg(parser) -> None:
    """The ``--cpu-threads`` option of the entry points (see :func:`apply_cpu_threads`)."""
    parser.add_argument(
        "--cpu-threads",
        default=os.environ.get(CPU_THREADS_ENV),
        metavar="N",
        help="threads XLA's CPU runtime runs each program on, on the first N CPUs (default: "
        f"every CPU; env {CPU_THREADS_ENV}); 1 runs this project's small batches faster on "
        "2 cores but compiles slower (docs/PERFORMANCE.md)",
    )


def apply_cpu_threads(value) -> None:
    """Size XLA's CPU thread pool (:func:`suspjax.runtime.limit_cpu_threads`) when asked.

    A value that is not a whole number >= 1, a platform without CPU affinity, or a JAX that
    has already started (the pool is sized then) is a usage error naming ``--cpu-threads``.
    """
    if value is None or value == "":
        return
    from suspjax import runtime

    key = f"--cpu-threads (or {CPU_THREADS_ENV})"
    allowed = "a whole number >= 1 (threads of XLA's CPU pool)"
    try:
        threads = int(str(value).strip())
    except ValueError:
        raise ConfigError(key, value, allowed) from None
    if threads < 1:
        raise ConfigError(key, value, allowed)
    try:
        runtime.limit_cpu_threads(threads)
    except RuntimeError as err:
        raise ConfigError(key, value, str(err)) from None


RETAIN_MEMORY_ENV = "SUSPJAX_RETAIN_MEMORY"
_TRUE = ("1", "true", "yes", "on")
_FALSE = ("", "0", "false", "no", "off")


def add_retain_memory_arg(parser) -> None:
    """The ``--retain-memory`` option of the entry points (see :func:`apply_retain_memory`)."""
    parser.add_argument(
        "--retain-memory",
        action="store_const",
        const="1",
        default=os.environ.get(RETAIN_MEMORY_ENV),
        help="keep the memory programs free instead of returning it to the OS (glibc), so "
        "a large program's temporaries are not faulted in again at every call; the process "
        f"keeps its peak memory (default: off; env {RETAIN_MEMORY_ENV}=1; docs/PERFORMANCE.md)",
    )


def apply_retain_memory(value) -> None:
    """Set glibc to retain freed memory (:func:`suspjax.runtime.retain_freed_memory`) when
    asked; before :func:`apply_cpu_threads`, which starts JAX.

    A value other than 1/0 (true/false, yes/no, on/off), or a JAX that has already started,
    is a usage error naming ``--retain-memory``; on a C library other than glibc it says
    so on stderr and goes on.
    """
    key = f"--retain-memory (or {RETAIN_MEMORY_ENV})"
    text = "" if value is None else str(value).strip().lower()
    if text in _FALSE:
        return
    if text not in _TRUE:
        raise ConfigError(key, value, "1 or 0 (true/false, yes/no, on/off)")
    from suspjax import runtime

    try:
        applied = runtime.retain_freed_memory()
    except RuntimeError as err:
        raise ConfigError(key, value, str(err)) from None
    if not applied:
        print(f"note: {key} needs glibc; this C library keeps its own settings", file=sys.stderr)


def enable_dtype(dtype: str) -> None:
    """Switch JAX to 64-bit before any array is made, when the config asks for float64."""
    if dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)


def prepare_out_dir(path: str | Path, option: str = "--out") -> Path:
    """Create the output folder and prove it writable before any work is done.

    A folder that cannot be created or written is a usage error (exit 2), reported with
    the option, the path and the operating system's reason, not a traceback at the end of
    a long run. Temporary files that a killed earlier run left there are removed
    (:func:`suspjax.io.remove_stale_temporaries`).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(option, str(path), "is a file; give a folder (created if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
        remove_stale_temporaries(path)
    except OSError as err:
        raise ConfigError(
            option, str(path), f"cannot be written ({err.strerror}); give a writable folder"
        ) from None
    return path
