"""suspjax.sharding over several processes (``jax.distributed``): two local CPU processes,
one device each, give bit-identical results to one plain process.

Each worker initialises ``jax.distributed`` (a coordinator on 127.0.0.1, XLA's CPU collectives
over gloo), builds the same roads from the same keys, runs :func:`suspjax.sharding.sharded`
and :func:`suspjax.fast.sweep` over the 2-device global mesh, gathers with
:func:`suspjax.sharding.to_host` and saves what it got. The reference is the same computation
in this (pytest) process: a plain ``jax.jit`` on one device, run while the workers run.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from suspjax import sharding

N_PROCESSES = 2
TIMEOUT_S = 180

# Shared by the workers and the reference (exec'd in both): the programs of test_sharding.py.
PROGRAMS = textwrap.dedent(
    """
    import jax
    import jax.numpy as jnp
    from suspjax import fast, front_axle, quarter_car
    from suspjax.controllers import fuzzy
    from suspjax.controllers.skyhook import SkyhookParams
    from suspjax.cost import CostReferences, CostSpec, CostWeights

    VEHICLE = front_axle().default_params()
    PARAMS = fuzzy.thesis_params(dtype=jnp.float32)
    # 6 roads of 0.2 s at dt = 1e-3, float32: B = 6 divides by 2 devices, B = 5 pads to 6
    ROADS = fast.iso8608_batch(jax.random.PRNGKey(0), 0.2, 1e-3, 6, road_class="C",
                               speed=20.0, dtype=jnp.float32)
    SPEC = CostSpec(CostWeights(), CostReferences(0.5, 0.05, 0.01), skip=0.02)
    SWEEP_ROADS = 0.01 * jax.random.normal(jax.random.PRNGKey(1), (3, 101, 1))
    SWEEP_SETS = SkyhookParams(jnp.asarray([500.0, 1500.0, 2500.0]))  # 3 x 3 = 9: pads to 10
    WEIGHTINGS = (CostWeights(), CostWeights(ride=2.0, handling=0.0))

    def run(roads):
        result = fast.simulate(fast.front_axle(), VEHICLE, fast.fuzzy_controller(), PARAMS,
                               roads, 1e-3)
        return result.metrics, result.diverged

    def scale(x, s):  # s: a Python float, weakly typed as in one process
        return x * s

    def run_sweep(mesh=None):
        return fast.sweep(fast.quarter_car(), quarter_car().default_params(), fast.skyhook(),
                          SWEEP_SETS, SWEEP_ROADS, 1e-3, SPEC, WEIGHTINGS, mesh=mesh)
    """
)

WORKER = textwrap.dedent(
    """
    import os, sys
    rank, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    allowed = sorted(os.sched_getaffinity(0))  # the CPUs this process may use
    os.sched_setaffinity(0, {allowed[rank % len(allowed)]})  # one each, before JAX starts
    import jax
    jax.config.update("jax_enable_x64", True)  # as tests/conftest.py
    jax.config.update("jax_numpy_rank_promotion", "raise")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=2,
                               process_id=rank, initialization_timeout=120)
    import json
    import numpy as np
    from suspjax import sharding
    exec(sys.argv[4])

    f = sharding.sharded(run)
    six = f(ROADS)  # global arrays, half on each process
    spans = not six[1].is_fully_addressable
    chained = sharding.sharded(lambda m: m["rms_body_acc_left"] * 2.0)(six[0])  # no copy in
    six, five = sharding.to_host(six), f(ROADS[:5])  # five: padding dropped via to_host
    x32 = jnp.arange(6.0, dtype=jnp.float32)
    scaled = sharding.to_host(sharding.sharded(scale)(x32, 2.0))
    scaled_weak = sharding.to_host(sharding.sharded(scale)(x32, jnp.asarray(2.0)))
    swept = run_sweep()
    arrays = {f"six_{k}": v for k, v in six[0].items()} | {"six_diverged": six[1]}
    arrays |= {f"five_{k}": v for k, v in five[0].items()} | {"five_diverged": five[1]}
    arrays |= {"chained": sharding.to_host(chained), "scaled": scaled}
    arrays |= {"scaled_weak": scaled_weak}
    arrays |= {"sweep_cost": swept.cost, "sweep_diverged": swept.diverged}
    arrays |= {f"sweep_{k}": v for k, v in swept.metrics.items()}
    np.savez(f"{out}/rank{rank}.npz", **arrays)
    with open(f"{out}/rank{rank}.json", "w") as fh:
        json.dump({"process_index": jax.process_index(), "process_count": jax.process_count(),
                   "local_devices": len(jax.local_devices()), "devices": len(jax.devices()),
                   "platform": jax.devices()[0].platform, "spans_processes": bool(spans)}, fh)
    jax.distributed.shutdown()
    """
)


def _gloo_available() -> bool:
    try:
        from jax._src.lib import _jax  # no public way to ask
    except ImportError:
        return True  # cannot tell: the workers will say
    return hasattr(_jax, "make_gloo_tcp_collectives")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _reference() -> dict:
    """The workers' programs in this process: a plain jit on one device."""
    names: dict = {}
    exec(PROGRAMS, names)
    metrics, diverged = jax.device_get(jax.jit(names["run"])(names["ROADS"]))
    swept = names["run_sweep"](sharding.batch_mesh(jax.devices()[:1]))
    x32 = jnp.arange(6.0, dtype=jnp.float32)
    arrays = {f"six_{k}": v for k, v in metrics.items()} | {"six_diverged": diverged}
    arrays |= {f"five_{k}": v[:5] for k, v in metrics.items()} | {"five_diverged": diverged[:5]}
    arrays |= {"chained": 2.0 * metrics["rms_body_acc_left"]}
    arrays |= {"scaled": np.asarray(jax.jit(names["scale"])(x32, 2.0))}
    arrays |= {"scaled_weak": np.asarray(jax.jit(names["scale"])(x32, jnp.asarray(2.0)))}
    arrays |= {"sweep_cost": swept.cost, "sweep_diverged": swept.diverged}
    arrays |= {f"sweep_{k}": v for k, v in swept.metrics.items()}
    return arrays


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="CPU affinity is Linux-only")
def test_two_processes_give_the_results_of_one(tmp_path):
    if not _gloo_available():
        pytest.skip("this jaxlib has no gloo CPU collectives (make_gloo_tcp_collectives)")
    env = dict(os.environ)
    # one CPU device per process: no forced host device count from the caller
    env["XLA_FLAGS"] = " ".join(
        f
        for f in env.get("XLA_FLAGS", "").split()
        if not f.startswith("--xla_force_host_platform_device_count")
    )
    env["JAX_PLATFORMS"] = "cpu"
    port = _free_port()
    # output to files, not pipes: an undrained pipe could block one worker at a collective
    logs = [tmp_path / f"worker{rank}.log" for rank in range(N_PROCESSES)]
    workers = []
    for rank, log in enumerate(logs):
        with open(log, "w") as fh:
            workers.append(
                subprocess.Popen(
                    [sys.executable, "-c", WORKER, str(rank), str(port), str(tmp_path), PROGRAMS],
                    env=env,
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                )
            )
    try:
        want = _reference()  # while the workers run
        for w in workers:
            w.wait(timeout=TIMEOUT_S)
    except BaseException:
        for w in workers:
            w.kill()
            w.wait()
        for rank, log in enumerate(logs):
            print(f"--- worker {rank} output ---\n{log.read_text()[-3000:]}")
        raise
    for rank, (w, log) in enumerate(zip(workers, logs, strict=True)):
        assert w.returncode == 0, f"worker {rank} exited {w.returncode}:\n{log.read_text()[-3000:]}"

    for rank in range(N_PROCESSES):
        facts = json.loads((tmp_path / f"rank{rank}.json").read_text())
        assert facts == {
            "process_index": rank,
            "process_count": 2,
            "local_devices": 1,
            "devices": 2,
            "platform": "cpu",
            "spans_processes": True,
        }
        got = dict(np.load(tmp_path / f"rank{rank}.npz"))
        assert sorted(got) == sorted(want)
        for name, value in want.items():
            value = np.asarray(value)
            assert got[name].dtype == value.dtype, (rank, name, got[name].dtype, value.dtype)
            assert got[name].shape == value.shape, (rank, name, got[name].shape, value.shape)
            np.testing.assert_array_equal(got[name], value, err_msg=f"rank {rank}: {name}")
    # the sweep: 3 roads x 3 sets x 2 weightings; the front axle ran in float32
    assert want["sweep_cost"].shape == (3, 3, 2)
    assert want["six_rms_body_acc_left"].dtype == np.float32
    assert want["scaled"].dtype == np.float32  # a Python float stays weak, as in one process
    assert want["scaled_weak"].dtype == np.float32  # so does a weakly typed 0-d array
