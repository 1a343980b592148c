"""A strict test environment (like diffrax's): float64 available, implicit rank promotion raises.

Tests that check float32 behaviour pass float32 arrays explicitly.

The suite is compile-bound (most tests run short simulations of programs compiled for them),
so it compiles cheaply, for this process and for the xdist workers and subprocesses (the
CLI, the shipped configs, the notebooks, the examples), which inherit the environment:

- ``JAX_DISABLE_MOST_OPTIMIZATIONS=1``: XLA's HLO passes (fusion, simplification) still run;
  LLVM generates the code at optimisation level 0, without its expensive passes. Results
  agree with the optimised programs' to rounding, and the tests' tolerances are unchanged.
  Tests about what the optimised programs do bit for bit set it back to 0 for their own
  subprocess (tests/test_sharding.py). ``JAX_DISABLE_MOST_OPTIMIZATIONS=0 python -m pytest``
  runs the whole suite on the programs users run.
- One persistent compilation cache for the run: the workers and subprocesses compile many
  of the same programs, and one compiled once is then loaded, not compiled again. JAX keys
  an entry on the program, the compile options and the backend, so a hit runs the same
  executable. The folder is made for the run and removed after it; a
  ``JAX_COMPILATION_CACHE_DIR`` already set is used as it is.

What each saves, measured on the 2-core machine: docs/PERFORMANCE.md, attempt 113.
"""

import os
import shutil
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

_CACHE = "JAX_COMPILATION_CACHE_DIR"
_OWNER = "SUSPJAX_TEST_CACHE_OWNER"  # the folder's maker (the controller's pid) removes it

# jax read the environment when it was imported: what is set here from now on reaches this
# process through jax.config and the processes it starts through os.environ.
if "JAX_DISABLE_MOST_OPTIMIZATIONS" not in os.environ:
    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "1"
    jax.config.update("jax_disable_most_optimizations", True)
if _CACHE not in os.environ:
    os.environ[_CACHE] = tempfile.mkdtemp(prefix="suspjax-test-xla-")
    os.environ[_OWNER] = str(os.getpid())
# Cache every program, however small or quick: most of the suite's are.
for _name in ("MIN_COMPILE_TIME_SECS", "MIN_ENTRY_SIZE_BYTES"):
    os.environ.setdefault(f"JAX_PERSISTENT_CACHE_{_name}", "0")
jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE])
jax.config.update(
    "jax_persistent_cache_min_compile_time_secs",
    float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]),
)
jax.config.update(
    "jax_persistent_cache_min_entry_size_bytes",
    int(os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"]),
)


def pytest_unconfigure(config):
    if os.environ.get(_OWNER) == str(os.getpid()):
        shutil.rmtree(os.environ[_CACHE], ignore_errors=True)
