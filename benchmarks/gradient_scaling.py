"""The gradient's cost over the forward pass against the batch size: measured and counted.

For the tuning loss of ``benchmarks/gradient.py`` (front axle, thesis FLC, every group free)
with ``suspjax.fast.make_loss``'s defaults (what ``python -m suspjax.tune`` runs), at
B = 16, 64, 128, 256, 1024 roads × 3 s: the forward (cost only) and the value-and-gradient,
timed alternately (minimum CPU s, whose ratio is ``measured_ratio``; the minimum wall s
beside it, ``wall_ratio``), and for each program what XLA's optimised HLO executes per
call — kernel launches, elementwise operations and bytes moved (each kernel's operands
read and output written, ``hlo_profile.Hlo.traffic``: an upper bound on memory traffic),
loop bodies weighted by their trip counts (a loop's condition is not counted) — and its XLA
temporaries (MiB). The counted ratios say what bounds the measured one: at small batches
the step is bound by launches; at wide ones the time ratio stays above the operations ratio
(the gradient's kernels cost more per operation) and near the bytes ratio with XLA's
default fusion (XLA's fusion decisions change the counts: attempt 65; docs/PERFORMANCE.md,
runs 10 and 14).

``--devices N`` runs both programs sharded over N host devices in one process (one per
core, ``sharding.sharded``; the roads laid out on the devices before the timed calls, as
``closed_loop.py --devices`` does): each device returns its slice's mean cost (and its
gradient), averaged on the host (the slices are equal), so neither program holds a
collective. The rows then time wall seconds (``measured_ratio`` is the wall ratio; the CPU
seconds sum both cores), check that the averaged cost and gradient equal one device's
(float32, relative 1e-4 of each leaf's largest entry) and leave the counted columns out (the
per-device programs are compiled inside ``sharding.sharded``). Every batch must divide over
the N devices (N = 2 or 4 with the batches above).

``--xla-flags "A;B"`` repeats the whole measurement in fresh processes with each extra
``XLA_FLAGS`` setting (XLA reads its flags once per process), alternating with the default.
``--against DIR`` also runs every variant on another checkout of suspjax (``DIR`` first on
``PYTHONPATH``, e.g. a ``git worktree`` of an earlier commit), alternating process by
process. With several rounds the table gives, beside the fastest round's row, the median of
each round's gradient / forward (both timed in one process, so a process that runs slow
slows both: on a noisy machine the steadier comparison; docs/PERFORMANCE.md, run 14).

    python benchmarks/gradient_scaling.py [--quick] [--cpu-threads N] [--devices N] [--rounds N]
                                          [--xla-flags "FLAGS;FLAGS"] [--against DIR]
"""

from __future__ import annotations

import json
import re
import statistics
import sys
import time

from _common import (  # noqa: I001
    against_option,
    checkout_worker,
    commit_of,
    exit_on_help,
    int_option,
    setup,
    table,
    without,
    write_json,
    xla_flags_env,
    xla_flags_option,
)

ARGS = sys.argv[1:]
# before the launcher starts any worker
exit_on_help(
    ARGS, __doc__, {"--rounds": 1, "--xla-flags": 1, "--against": 1, "--devices": 1, "--worker": 0}
)
WORKER = "--worker" in ARGS
DEVICES = int_option(ARGS, "--devices")
ROUNDS = int_option(ARGS, "--rounds") or 1
EXTRA = xla_flags_option(ARGS)
AGAINST = against_option(ARGS)


def _launch() -> int:
    """Run the default and each ``--xla-flags`` variant as workers, on this checkout and on
    ``--against``'s, alternating."""
    passed = without(without(without(ARGS, "--xla-flags"), "--rounds"), "--against")
    codes = {"this checkout": None} | ({f"commit {commit_of(AGAINST)}": AGAINST} if AGAINST else {})
    variants = [(code, flags) for code in codes for flags in [""] + EXTRA]
    results: dict[tuple, list[dict]] = {v: [] for v in variants}
    for _ in range(ROUNDS):
        for code, flags in variants:
            result = checkout_worker(
                [sys.executable, __file__, *passed, "--worker"], codes[code], xla_flags_env(flags)
            )
            if result is None:
                return 1
            results[(code, flags)].append(result)
    _report(variants, results)
    return 0


def _report(variants, results):
    rows = []
    for code, flags in variants:
        runs = results[(code, flags)]
        for i in range(len(runs[0]["rows"])):
            # the round whose gradient ran fastest at this batch
            clock = "gradient_wall_s" if DEVICES else "gradient_cpu_s"
            best = min((r["rows"][i] for r in runs), key=lambda r: r[clock])
            median = statistics.median(r["rows"][i]["measured_ratio"] for r in runs)
            rows.append(
                {"suspjax": code, "xla_flags": flags or "(defaults)", **best, "median": median}
            )
    print(
        table(
            rows,
            [
                ("suspjax", "suspjax"),
                ("xla_flags", "XLA_FLAGS"),
                ("B", "B"),
                ("forward_wall_s", "forward wall s"),
                ("gradient_wall_s", "gradient wall s"),
                ("forward_cpu_s", "forward s"),
                ("gradient_cpu_s", "gradient s"),
                ("measured_ratio", "measured"),
                ("median", "median of rounds"),
                ("wall_ratio", "wall ratio"),
                ("launches_ratio", "launches"),
                ("ops_ratio", "operations"),
                ("traffic_ratio", "traffic"),
                ("forward_ns_per_launch", "fwd ns/launch"),
                ("gradient_ns_per_launch", "grad ns/launch"),
                ("gradient_temp_MiB", "grad temp MiB"),
            ],
        )
    )
    first = results[variants[0]][0]
    write_json(
        "gradient_scaling" + (f"_{DEVICES}dev" if DEVICES else "") + first["threads_suffix"],
        {
            "machine": first["machine"],
            "options": first["options"],
            "rounds": ROUNDS,
            "variants": {
                f"{code}: {flags or '(defaults)'}": results[(code, flags)]
                for code, flags in variants
            },
            "rows": rows,
        },
    )


if __name__ == "__main__" and not WORKER:  # the launcher: no JAX here
    sys.exit(_launch())

OPTS = setup(ARGS, devices=DEVICES)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import alternate_clocks, block, machine, threads_suffix  # noqa: E402
from gradient import DT, SPEC, TUNABLE, VEHICLE, roads  # noqa: E402
from hlo_profile import _FREE, _KERNELS, INSTRUCTION, Hlo, _elements  # noqa: E402

import suspjax  # noqa: E402
from suspjax import fast, sharding  # noqa: E402

BATCHES = (16, 256, 1024) if OPTS["quick"] else (16, 64, 128, 256, 1024)
DURATION = 3.0
REPEATS = 5


def _trip_count(line: str) -> int:
    match = re.search(r'known_trip_count":\{"n":"(\d+)"', line)
    if not match:
        raise RuntimeError(f"a while loop without a known trip count: {line[:200]}")
    return int(match.group(1))


def counted(hlo: Hlo, comp: str) -> tuple[int, int, int]:
    """(kernel launches, elementwise operations, bytes moved) of one execution of ``comp``,
    each while loop's body counted as many times as it runs (bytes: each kernel's reads and
    writes, :meth:`hlo_profile.Hlo.traffic`)."""
    launches = ops = moved = 0
    for line in hlo.comps.get(comp, []):
        m = INSTRUCTION.match(line)
        if not m:
            continue
        op = m.group(2)
        if op == "while":
            body = re.search(r"body=%?([\w.\-]+)", line).group(1)
            n = _trip_count(line)
            k, w, b = counted(hlo, body)
            launches, ops, moved = launches + n * k, ops + n * w, moved + n * b
        elif op in ("call", "conditional"):
            for callee in re.findall(r"(?:to_apply|branch_computations)=\{?%?([\w.\-]+)", line):
                k, w, b = counted(hlo, callee)
                launches, ops, moved = launches + k, ops + w, moved + b
        elif op in _KERNELS:
            launches += 1
            moved += sum(hlo.traffic(comp, line))
            if op == "fusion":
                ops += hlo.work(re.search(r"calls=%?([\w.\-]+)", line).group(1))
            elif op not in _FREE:
                ops += _elements(m.group(1))
    return launches, ops, moved


def _entry(text: str) -> str:
    return re.search(r"^ENTRY %?([\w.\-]+)", text, re.M).group(1)


def _lead(tree):
    return jax.tree_util.tree_map(lambda x: x[None], tree)


def measure_sharded(batch_size: int, loss, raw, batch) -> dict:
    """``--devices``: the forward and the value-and-gradient sharded over the host devices
    (module docstring), timed alternately in wall seconds, and the gradient checked against
    one device's."""
    mesh = sharding.batch_mesh()
    if sharding.padded_size(batch_size, mesh) != batch_size:
        raise SystemExit(f"--devices {DEVICES}: B = {batch_size} does not divide over them")
    value_and_grad = jax.value_and_grad(lambda p, r: loss(p, r)[0])
    forward = sharding.sharded(lambda r, p: _lead(loss(p, r)[0]))
    gradient = sharding.sharded(lambda r, p: _lead(value_and_grad(p, r)))
    laid_out = sharding.put_batch(batch, mesh)
    programs = {"forward": (forward, (laid_out, raw)), "gradient": (gradient, (laid_out, raw))}
    row = {"B": batch_size, "duration_s": DURATION, "devices": DEVICES}
    for name, (fn, args) in programs.items():
        t0 = time.perf_counter()
        block(fn(*args))  # compiles
        row[f"{name}_compile_s"] = time.perf_counter() - t0
    (best, cpu), out = alternate_clocks(programs, REPEATS, (time.perf_counter, time.process_time))
    # the devices' costs and gradients averaged on the host against one device's whole batch
    # (an all-zero leaf is compared on the scale of the whole gradient)
    averaged = jax.tree_util.tree_map(lambda g: g.mean(axis=0), sharding.to_host(out["gradient"]))
    one = jax.device_get(jax.jit(value_and_grad)(raw, batch))
    largest = max(float(abs(b).max()) for b in jax.tree_util.tree_leaves(one[1]))
    for a, b in zip(
        jax.tree_util.tree_leaves(averaged), jax.tree_util.tree_leaves(one), strict=True
    ):
        scale = max(float(abs(b).max()), 1e-6 * largest, 1e-30)
        # not "> tolerance": a NaN difference (a diverged road's infinite cost) must fail too
        if not float(abs(a - b).max()) <= 1e-4 * scale:
            raise SystemExit(
                f"B = {batch_size}: the sharded cost or gradient differs from one device's "
                "or is not finite"
            )
    row.update(
        forward_wall_s=best["forward"],
        gradient_wall_s=best["gradient"],
        forward_cpu_s=cpu["forward"],
        gradient_cpu_s=cpu["gradient"],
        measured_ratio=best["gradient"] / best["forward"],
        wall_ratio=best["gradient"] / best["forward"],
        cpu_ratio=cpu["gradient"] / cpu["forward"],
        forward_road_steps_per_s=batch_size * DURATION / DT / best["forward"],
    )
    print(row, file=sys.stderr, flush=True)
    return row


def measure(batch_size: int) -> dict:
    batch = roads(batch_size, DURATION)
    loss = fast.make_loss(fast.front_axle(), fast.fuzzy_controller(), TUNABLE, VEHICLE, DT, SPEC)
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), TUNABLE.raw)
    if DEVICES:
        return measure_sharded(batch_size, loss, raw, batch)
    programs = {
        "forward": jax.jit(lambda p, r: loss(p, r)[0]),
        "gradient": jax.jit(jax.value_and_grad(lambda p, r: loss(p, r)[0])),
    }
    row = {"B": batch_size, "duration_s": DURATION}
    compiled = {}
    for name, fn in programs.items():
        t0 = time.perf_counter()
        compiled[name] = fn.lower(raw, batch).compile()
        row[f"{name}_compile_s"] = time.perf_counter() - t0
        text = compiled[name].as_text()
        launches, ops, moved = counted(Hlo(text), _entry(text))
        row[f"{name}_launches"], row[f"{name}_ops"] = launches, ops
        row[f"{name}_MiB_moved"] = moved / 2**20
        # XLA's temporaries: for the gradient, mostly what the adjoint stores per step
        row[f"{name}_temp_MiB"] = compiled[name].memory_analysis().temp_size_in_bytes / 2**20
    (wall, best), _ = alternate_clocks(
        {name: (f, (raw, batch)) for name, f in compiled.items()},
        REPEATS,
        (time.perf_counter, time.process_time),
    )
    row.update(
        forward_wall_s=wall["forward"],
        gradient_wall_s=wall["gradient"],
        wall_ratio=wall["gradient"] / wall["forward"],
        forward_cpu_s=best["forward"],
        gradient_cpu_s=best["gradient"],
        measured_ratio=best["gradient"] / best["forward"],
        launches_ratio=row["gradient_launches"] / row["forward_launches"],
        ops_ratio=row["gradient_ops"] / row["forward_ops"],
        traffic_ratio=row["gradient_MiB_moved"] / row["forward_MiB_moved"],
        forward_ns_per_launch=best["forward"] / row["forward_launches"] * 1e9,
        gradient_ns_per_launch=best["gradient"] / row["gradient_launches"] * 1e9,
    )
    print(row, file=sys.stderr, flush=True)
    return row


if __name__ == "__main__":
    print(
        json.dumps(
            {
                "machine": machine(),
                "options": OPTS,
                "threads_suffix": threads_suffix(),
                "suspjax": suspjax.__file__,
                "rows": [measure(b) for b in BATCHES],
            }
        )
    )
