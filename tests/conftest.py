"""A strict test environment (like diffrax's): float64 available, implicit rank promotion raises.

Tests that check float32 behaviour pass float32 arrays explicitly.

The suite is compile-bound (most tests run short simulations of programs compiled for them),
and its processes compile many of the same programs: this one, the xdist workers, and the
subprocesses tests start (the CLI, the notebooks, the examples, the benchmarks' option
checks), which inherit the environment. So one persistent compilation cache serves the run,
and a program compiled once is then loaded, not compiled again. JAX keys an entry on the
program, the compile options and the backend, so a hit runs the same executable: the numbers
do not change. The folder is made for the run, caches every program and is removed after
the run; a ``JAX_COMPILATION_CACHE_DIR`` already set is used as it is, with its own
thresholds. What it saves: docs/PERFORMANCE.md, attempt 113.
"""

import os
import shutil
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

_CACHE = "JAX_COMPILATION_CACHE_DIR"
_OWNER = "SUSPJAX_TEST_CACHE_OWNER"  # the folder's maker (the controller's pid) removes it

# jax read the environment when it was imported (a folder and thresholds the user set are
# already in effect); what is set here reaches this process through jax.config and the
# processes it starts through os.environ.
if _CACHE not in os.environ:
    _settings = {
        "jax_compilation_cache_dir": tempfile.mkdtemp(prefix="suspjax-test-xla-"),
        # every program, however small or quick: most of the suite's are
        "jax_persistent_cache_min_compile_time_secs": 0.0,
        "jax_persistent_cache_min_entry_size_bytes": 0,
    }
    for _name, _value in _settings.items():
        jax.config.update(_name, _value)
        os.environ[_name.upper()] = str(_value)
    os.environ[_OWNER] = str(os.getpid())


def pytest_unconfigure(config):
    if os.environ.get(_OWNER) == str(os.getpid()):
        shutil.rmtree(os.environ[_CACHE], ignore_errors=True)
