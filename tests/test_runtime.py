"""suspjax.runtime: limit_cpu_threads, the entry points' --cpu-threads option,
retain_freed_memory and their --retain-memory option, and fast_compile_options."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from suspjax import runtime

ROOT = Path(__file__).resolve().parents[1]

# In a fresh process: importing suspjax must not start JAX (else the pool is sized already);
# after limit_cpu_threads(1) the calling thread keeps every CPU, some thread (the pool's) runs
# on the one chosen CPU, a program still runs, and a second call is refused.
SCRIPT = r"""
import json, os, pathlib
import suspjax, suspjax.tune, suspjax.simulate, suspjax.fast
from suspjax import runtime
started_on_import = runtime.backend_started()
before = sorted(os.sched_getaffinity(0))
used = runtime.limit_cpu_threads(1)
import jax, jax.numpy as jnp
value = float(jax.jit(lambda x: jnp.sum(x * x))(jnp.arange(4.0)))
after = sorted(os.sched_getaffinity(0))
masks = []
for task in pathlib.Path("/proc/self/task").iterdir():
    for line in (task / "status").read_text().splitlines():
        if line.startswith("Cpus_allowed_list:"):
            masks.append(line.split(":", 1)[1].strip())
try:
    runtime.limit_cpu_threads(1)
    second = "accepted"
except RuntimeError as err:
    second = str(err)
print(json.dumps(dict(started_on_import=started_on_import, before=before, after=after,
                      used=used, value=value, masks=masks, second=second)))
"""


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="CPU affinity is Linux-only")
def test_limit_cpu_threads_in_a_fresh_process():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=120
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["started_on_import"] is False
    assert out["used"] == 1
    assert out["after"] == out["before"]  # the caller keeps its CPUs
    assert out["value"] == 14.0
    chosen = str(out["before"][0])
    assert chosen in out["masks"]  # the pool's threads run on the one CPU
    assert "already started" in out["second"]


def test_limit_cpu_threads_rejects_bad_values():
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(ValueError, match="whole number >= 1"):
            runtime.limit_cpu_threads(bad)


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="CPU affinity is Linux-only")
@pytest.mark.parametrize("entry", ["suspjax.tune", "suspjax.simulate"])
@pytest.mark.parametrize(
    "value, allowed",
    [("zero", "whole number >= 1"), ("0", "whole number >= 1"), ("1", "already started")],
)
def test_cpu_threads_option_errors(entry, value, allowed, capsys, tmp_path):
    # This process has run JAX already, so even a good value is refused, with the reason.
    import jax.numpy as jnp

    jnp.zeros(1).block_until_ready()
    config = ROOT / "configs" / "front_axle.yaml"
    code = importlib.import_module(entry).main(
        [str(config), "--out", str(tmp_path / "out"), "--cpu-threads", value]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "--cpu-threads (or SUSPJAX_CPU_THREADS)" in err[0]
    assert allowed in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "function, constant, users_flag",
    [
        ("fast_compile_options", "FAST_COMPILE_CPU", "--xla_cpu_use_fusion_emitters=true"),
        ("wide_batch_compile_options", "WIDE_BATCH_CPU", "--xla_cpu_prefer_vector_width=256"),
    ],
)
def test_cpu_compile_options(function, constant, users_flag, monkeypatch):
    """On CPU the options (classic emitters; 512-bit vectors), which this jaxlib accepts;
    None where XLA_FLAGS names the option already, or for an option XLA does not know
    (instead of an error at the first compile); no options elsewhere."""
    import jax

    options = getattr(runtime, function)
    if jax.default_backend() != "cpu":
        assert options() is None
        return
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert options() == getattr(runtime, constant)
    monkeypatch.setenv("XLA_FLAGS", users_flag)  # the user's
    assert options() is None
    monkeypatch.delenv("XLA_FLAGS")
    monkeypatch.setattr(runtime, constant, {"xla_no_such_option": True})
    assert options() is None


# In a fresh process with transparent huge pages off (so pages are 4 KiB wherever this runs):
# a thread that allocates, touches and frees 80 MiB (above glibc's largest mmap threshold,
# 32 MiB, and a thread arena's 64 MiB) four times, counting the page faults of each round;
# with retain_freed_memory first, and a JAX program after it.
RETAIN_SCRIPT = r"""
import ctypes, json, resource, sys, threading
libc = ctypes.CDLL(None)
libc.prctl(41, 1, 0, 0, 0)  # PR_SET_THP_DISABLE
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
from suspjax import runtime
retained = runtime.retain_freed_memory() if sys.argv[1] == "retain" else None
SIZE = 80 * 2**20
faults = []
def churn():
    for _ in range(4):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        block = libc.malloc(SIZE)
        ctypes.memset(block, 1, SIZE)
        libc.free(block)
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
worker = threading.Thread(target=churn)
worker.start(); worker.join()
import jax.numpy as jnp
value = float(jnp.sum(jnp.arange(4.0) ** 2))
try:
    runtime.retain_freed_memory()
    second = "accepted"
except RuntimeError as err:
    second = str(err)
print(json.dumps(dict(retained=retained, faults=faults, value=value, second=second)))
"""


def _retain_run(mode: str) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    done = subprocess.run(
        [sys.executable, "-c", RETAIN_SCRIPT, mode],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(runtime._glibc() is None, reason="retain_freed_memory sets glibc")
def test_retain_freed_memory_in_a_fresh_process():
    pages = 80 * 2**20 // 4096
    plain, kept = _retain_run("plain"), _retain_run("retain")
    # By default every round maps its 80 MiB afresh: every page faults again.
    assert all(f > 0.9 * pages for f in plain["faults"]), plain["faults"]
    # Retained: the first round faults the heap in, the others reuse it.
    assert kept["retained"] is True
    assert kept["faults"][0] > 0.9 * pages
    assert all(f < 0.01 * pages for f in kept["faults"][1:]), kept["faults"]
    assert kept["value"] == 14.0  # JAX runs on the retained heap
    assert "already started" in kept["second"]


def test_retain_freed_memory_refused_after_jax_started():
    import jax.numpy as jnp

    jnp.zeros(1).block_until_ready()
    with pytest.raises(RuntimeError, match="already started"):
        runtime.retain_freed_memory()


@pytest.mark.parametrize("entry", ["suspjax.tune", "suspjax.simulate"])
@pytest.mark.parametrize(
    "flag, env, allowed",
    [(True, None, "already started"), (False, "maybe", "1 or 0 (true/false")],
)
def test_retain_memory_option_errors(entry, flag, env, allowed, capsys, tmp_path, monkeypatch):
    # JAX has started in this process, so the flag is refused with the reason; a bad value of
    # the environment variable is refused naming it.
    import jax.numpy as jnp

    jnp.zeros(1).block_until_ready()
    if env is None:
        monkeypatch.delenv("SUSPJAX_RETAIN_MEMORY", raising=False)
    else:
        monkeypatch.setenv("SUSPJAX_RETAIN_MEMORY", env)
    config = ROOT / "configs" / "front_axle.yaml"
    argv = [str(config), "--out", str(tmp_path / "out")] + (["--retain-memory"] if flag else [])
    code = importlib.import_module(entry).main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "--retain-memory (or SUSPJAX_RETAIN_MEMORY)" in err[0]
    assert allowed in err[0]
    assert not (tmp_path / "out").exists()


def test_wide_batch_compile_options_compute_the_same():
    """The batched closed loop compiled with the wide-batch options gives XLA's defaults'
    metrics to float32 rounding (vectorised differently, it need not be bit for bit)."""
    import jax
    import jax.numpy as jnp

    from suspjax import fast, front_axle
    from suspjax.controllers import fuzzy

    options = runtime.wide_batch_compile_options()
    if options is None:
        pytest.skip("no wide-batch options on this backend")
    roads = fast.iso8608_batch(
        jax.random.PRNGKey(3), 0.2, 1e-3, 40, road_class="C", dtype=jnp.float32
    )
    vehicle, params = front_axle().default_params(), fuzzy.thesis_params(dtype=jnp.float32)

    def run(r):
        res = fast.simulate(fast.front_axle(), vehicle, fast.fuzzy_controller(), params, r, 1e-3)
        return res.metrics

    default = jax.jit(run)(roads)
    wide = jax.jit(run, compiler_options=options)(roads)
    assert set(wide) == set(default)
    for name in default:
        a, b = map(np.asarray, (default[name], wide[name]))
        assert np.all(np.isfinite(b)), name
        np.testing.assert_allclose(b, a, rtol=2e-5, atol=1e-7 * np.max(np.abs(a)), err_msg=name)
