"""Forward closed loop: road-steps per second, compile time, FLOPs per step, memory.

The closed loop of issue 7: front axle (thesis nonlinear model), two thesis FLCs, RK4,
dt = 1e-3, 5 s roads, float32, every metric accumulated. Rows:

* ``fast`` — :func:`suspjax.fast.simulate` (the batched core) at B = 1, 64, 1024, 8192;
* ``per-road vmap`` — :func:`suspjax.simulate_batch` + :func:`suspjax.metrics_batch` (the
  per-road code under ``vmap``; it stores trajectories to compute metrics, so not at 8192),
  and the same without metrics (final state only);
* attempts at B = 1024 (and 8192): each change of docs/PERFORMANCE.md switched off or on;
* ``--devices N`` runs the batch sharded over N host devices (one per core) instead;
  a batch that divides over the devices is laid out on them before the timed calls
  (``layout_s``: the layout's time on its own; ``copy_s``: ``jax.device_put``'s copy of the
  one-device batch, which these rows timed in each call until session 29), as the one-device
  rows time roads already on their device; one that does not (B = 1) pads, lays out and
  drops its padding inside each call, as a user's call does;
* ``--processes N`` runs it sharded over N local processes (``jax.distributed``, gloo CPU
  collectives), each pinned to one CPU (one XLA thread), one device each: the script
  re-launches itself as the workers (``--worker I --port P``); a barrier before and after
  each timed call, so the wall time covers every process; worker 0 writes the rows. Its
  roads are laid out as with ``--devices``, each process its own devices' slices.

    python benchmarks/closed_loop.py [--quick] [--flag] [--devices N | --processes N]
                                     [--cpu-threads N] [--tag NAME]
"""

from __future__ import annotations

import sys

from _common import exit_on_help, int_option  # noqa: I001  (imports no JAX)


def _arg(name: str, minimum: int = 1):
    return int_option(ARGS, name, minimum)


def run_workers(script: str, argv: list[str], processes: int, timeout_s: float = 3600) -> int:
    """Run ``script argv --worker I --port P`` as ``processes`` local processes (a
    ``jax.distributed`` coordinator on 127.0.0.1:P); worker 0's output is shown. If one fails
    the others are killed (they would wait at the next barrier) and every worker's stderr is
    printed. Returns 0 when all succeeded, else 1."""
    import socket
    import subprocess
    import tempfile
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    logs = [tempfile.TemporaryFile(mode="w+") for _ in range(processes)]
    procs = [
        subprocess.Popen(
            [sys.executable, script, *argv, "--worker", str(i), "--port", str(port)],
            stdout=None if i == 0 else subprocess.DEVNULL,
            stderr=logs[i],
        )
        for i in range(processes)
    ]
    deadline = time.monotonic() + timeout_s
    while True:
        codes = [p.poll() for p in procs]
        if all(c == 0 for c in codes):
            return 0
        if any(c not in (None, 0) for c in codes) or time.monotonic() > deadline:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
            for i, (p, log) in enumerate(zip(procs, logs, strict=True)):
                log.seek(0)
                print(f"--- worker {i} (exit {p.returncode}) stderr ---", file=sys.stderr)
                print(log.read()[-4000:], file=sys.stderr)
            return 1
        time.sleep(0.2)


ARGS = sys.argv[1:]
OPTIONS = {"--devices": 1, "--processes": 1, "--tag": 1, "--worker": 1, "--port": 1}
if __name__ == "__main__":  # not with the argv of a benchmark that imports this one
    exit_on_help(ARGS, __doc__, OPTIONS)  # before the launcher starts any worker
DEVICES, PROCESSES, WORKER = _arg("--devices"), _arg("--processes"), _arg("--worker", minimum=0)
if PROCESSES and (DEVICES or "--cpu-threads" in ARGS):
    sys.exit(
        "--processes N: one device and one CPU thread per process; drop --devices and --cpu-threads"
    )
if WORKER is not None and not PROCESSES:
    sys.exit("--worker I is set by the --processes N launcher, not by hand")
if PROCESSES and WORKER is None:  # the launcher: no JAX here
    sys.exit(run_workers(__file__, ARGS, PROCESSES))

from _common import pin_to_cpu, setup, threads_suffix  # noqa: E402, I001  (before JAX)

if WORKER is not None:
    pin_to_cpu(WORKER)  # before JAX starts: XLA's CPU pool gets one thread
OPTS = setup(ARGS, devices=DEVICES)
if PROCESSES:
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=f"127.0.0.1:{_arg('--port')}",
        num_processes=PROCESSES,
        process_id=WORKER,
        initialization_timeout=120,
    )
    OPTS.update(processes=PROCESSES, worker_cpus="one each (os.sched_setaffinity)")
LEAD = WORKER in (None, 0)  # the process that prints and writes
TAG = (
    ARGS[ARGS.index("--tag") + 1]
    if "--tag" in ARGS
    else (
        "closed_loop"
        + ("_flag" if OPTS["xla_flag"] else "")
        + (f"_{DEVICES}dev" if DEVICES else "")
        + (f"_{PROCESSES}proc" if PROCESSES else "")
        + threads_suffix()
    )
)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import (  # noqa: E402
    compile_timed,
    machine,
    peak_rss_mib,
    table,
    timed,
    timed_together,
    write_json,
)

from suspjax import fast, front_axle, metrics_batch, sharding, simulate_batch  # noqa: E402
from suspjax.controllers import fuzzy  # noqa: E402

DT, DURATION = 1e-3, 5.0
N_STEPS = int(round(DURATION / DT))
BATCHES = (1, 64, 1024) if OPTS["quick"] else (1, 64, 1024, 8192)
REPEATS = 3


def make_roads(n: int) -> jnp.ndarray:
    """``n`` class-C roads at 20 m/s (correlated tracks): 1024 distinct ones, tiled beyond
    (the speed does not depend on the road's content)."""
    distinct = min(n, 1024)
    roads = fast.iso8608_batch(
        jax.random.PRNGKey(0),
        DURATION,
        DT,
        distinct,
        road_class="C",
        speed=20.0,
        tracks="correlated",
        correlation=0.5,
        dtype=jnp.float32,
    )
    reps = -(-n // distinct)
    return jnp.tile(roads, (reps, 1, 1))[:n]


VEHICLE = front_axle().default_params()
PARAMS = fuzzy.thesis_params(dtype=jnp.float32)


def block_width(n: int) -> int:
    """The roads one pass of the compiled loop body covers for ``n`` roads: the block width
    ``simulate``'s ``block_size="auto"`` runs them at (``checkpoint="step"``: unpadded)."""
    plan = fast.core._resolve_block("auto", n, 4, "step")
    return n if plan is None else plan[1]


def fast_forward(**options):
    trig = options.pop("trig", None)
    model = fast.front_axle() if trig is None else fast.front_axle(trig=trig)
    controller = fast.fuzzy_controller()

    def run(roads):
        result = fast.simulate(model, VEHICLE, controller, PARAMS, roads, DT, **options)
        return result.metrics, result.diverged

    return run


def per_road(metrics: bool):
    model, controller = front_axle(), fuzzy.fuzzy_controller()

    def run(roads):
        result = simulate_batch(model, VEHICLE, controller, PARAMS, roads, DT)
        if not metrics:
            return result.final_state
        return metrics_batch(result, model=model, vehicle=VEHICLE, dt=DT)

    return run


def measure(label: str, fn, roads, flops_batch=None, **extra) -> dict:
    """``flops_batch``: the batch one pass of the compiled loop body covers (a block when the
    batch runs block after block; XLA's cost analysis counts a loop body once)."""
    n = roads.shape[0]
    timer = timed_together if PROCESSES else timed
    layout = copy = None
    if DEVICES or PROCESSES:
        # A batch that divides over the devices is laid out on them once, as the one-device
        # rows time roads already on their device; a call given one device's array used to
        # copy all of it onto the devices (78 MiB at B = 1 024), so until session 29 these
        # rows timed that copy as well as the closed loop (docs/PERFORMANCE.md, attempt
        # 107). The layout's time is reported on its own (layout_s, each process's own, no
        # barrier). A batch that does not divide (B = 1) is timed as a user's call runs it:
        # padded, laid out, and the padding dropped on the host, inside the call.
        mesh = sharding.batch_mesh()
        if sharding.padded_size(n, mesh) == n:
            layout = timed(sharding.put_batch, roads, mesh, repeats=REPEATS)["wall_s"]
            if DEVICES:  # what the rows used to time in each call: JAX's device-to-device copy
                to_devices = sharding.batch_sharding(mesh)
                copy = timed(jax.device_put, roads, to_devices, repeats=REPEATS)["wall_s"]
            roads = sharding.put_batch(roads, mesh)
        call = sharding.sharded(fn)
        t_compile = timer(call, roads, repeats=1, warmup=0)["wall_s"]  # first call compiles
        flops = None
        memory = None
    else:
        compiled, t_compile = compile_timed(jax.jit(fn), roads)
        call = compiled
        cost = compiled.cost_analysis()
        flops = {
            "flops_per_road_step": float(cost.get("flops", 0.0)) / (flops_batch or n),
            "transcendentals_per_road_step": float(cost.get("transcendentals", 0.0))
            / (flops_batch or n),
        }
        mem = compiled.memory_analysis()
        memory = {
            "argument_MiB": mem.argument_size_in_bytes / 2**20,
            "output_MiB": mem.output_size_in_bytes / 2**20,
            "temp_MiB": mem.temp_size_in_bytes / 2**20,
        }
    t = timer(call, roads, repeats=REPEATS)
    row = {
        "row": label,
        "B": n,
        "compile_s": t_compile,
        "wall_s": t["wall_s"],
        "cpu_s": t["cpu_s"],
        "road_steps_per_s": n * N_STEPS / t["wall_s"],
        "road_steps_per_cpu_s": n * N_STEPS / t["cpu_s"],
        **(flops or {}),
        **({"memory": memory} if memory else {}),
        **({"layout_s": layout} if layout is not None else {}),
        **({"copy_s": copy} if copy is not None else {}),
        **({"walls": t["walls"], "cpus": t["cpus"]} if PROCESSES else {}),
        **extra,
    }
    if not LEAD:
        return row
    print(
        f"{label:44s} B={n:5d} compile {t_compile:5.2f} s  "
        f"{row['road_steps_per_s'] / 1e6:7.3f} M/s wall  "
        f"{row['road_steps_per_cpu_s'] / 1e6:7.3f} M/cpu-s"
        + (f"  (laying out the roads: {layout * 1e3:.1f} ms)" if layout is not None else "")
        + (f" (jax.device_put's copy: {copy * 1e3:.0f} ms)" if copy is not None else ""),
        flush=True,
    )
    return row


def main():
    rows = []
    roads_all = make_roads(max(BATCHES))
    for b in BATCHES:
        rows.append(
            measure(
                "fast",
                fast_forward(),
                roads_all[:b],
                flops_batch=block_width(b),
                section="forward",
            )
        )
    if DEVICES:
        payload = {"machine": machine(), "options": OPTS, "rows": rows}
        write_json(TAG, payload)
        print()
        print(table(rows, COLUMNS))
        return
    if PROCESSES:
        # what the barrier closing each timed call costs by itself (a no-op timed)
        barrier_s = timed_together(lambda: 0, repeats=5)["wall_s"]
        if LEAD:
            payload = {
                "machine": machine(),
                "options": OPTS,
                "closed_loop": "front axle (nonlinear), 2 thesis FLCs, RK4, dt=1e-3, 5 s, float32",
                "n_steps": N_STEPS,
                "barrier_s": barrier_s,
                "peak_rss_MiB_worker0": peak_rss_mib(),
                "rows": rows,
            }
            write_json(TAG, payload)
            print(f"\nbarrier alone: {barrier_s * 1e3:.2f} ms\n")
            print(table(rows, COLUMNS))
        return
    for b in BATCHES:
        if b <= 1024:
            rows.append(
                measure("per-road vmap + metrics", per_road(True), roads_all[:b], section="forward")
            )
        rows.append(
            measure("per-road vmap, no metrics", per_road(False), roads_all[:b], section="forward")
        )
    r1024 = roads_all[:1024]
    attempts = [
        ("fast, fence=False", dict(fence=False)),
        ("fast, trig=increment", dict(trig="increment")),
        ("fast, trig=xla", dict(trig="xla")),
        ("fast, fence=False, trig=xla", dict(fence=False, trig="xla")),
        ("fast, chunk=25", dict(chunk=25)),
        ("fast, chunk=500", dict(chunk=500)),
        ("fast, unroll=2", dict(unroll=2)),
        ("fast, metrics=False", dict(metrics=False)),
    ]
    if OPTS["quick"]:
        attempts = attempts[:3]
    for label, options in attempts:
        rows.append(measure(label, fast_forward(**options), r1024, section="attempt"))
    if 8192 in BATCHES:
        for size in (None, 256, 512, 2048):
            rows.append(
                measure(
                    f"fast, block_size={size}",
                    fast_forward(block_size=size),
                    roads_all,
                    flops_batch=size,
                    section="attempt",
                )
            )
        # memory of the 8192 x 5 s batch: metrics only vs one full trajectory on request
        traj = (
            jax.jit(
                lambda r: (
                    fast.simulate(
                        fast.front_axle(),
                        VEHICLE,
                        fast.fuzzy_controller(),
                        PARAMS,
                        r,
                        DT,
                        outputs=("body_acc",),
                    ).outputs
                )
            )
            .lower(roads_all)
            .compile()
            .memory_analysis()
        )
        rows.append(
            {
                "row": "fast + outputs=('body_acc',) (compiled only)",
                "B": 8192,
                "section": "memory",
                "memory": {
                    "argument_MiB": traj.argument_size_in_bytes / 2**20,
                    "output_MiB": traj.output_size_in_bytes / 2**20,
                    "temp_MiB": traj.temp_size_in_bytes / 2**20,
                },
            }
        )
    payload = {
        "machine": machine(),
        "options": OPTS,
        "closed_loop": "front axle (nonlinear), 2 thesis FLCs, RK4, dt=1e-3, 5 s, float32",
        "n_steps": N_STEPS,
        "peak_rss_MiB": peak_rss_mib(),
        "rows": rows,
    }
    write_json(TAG, payload)
    print()
    print(table(rows, COLUMNS))


COLUMNS = [
    ("row", "implementation"),
    ("B", "B"),
    ("compile_s", "compile s"),
    ("road_steps_per_s", "road-steps/s"),
    ("road_steps_per_cpu_s", "road-steps/CPU-s"),
    ("flops_per_road_step", "flops/step"),
    ("layout_s", "roads laid out s"),
    ("copy_s", "jax.device_put s"),
]


if __name__ == "__main__":
    main()
    if PROCESSES:
        jax.distributed.shutdown()
