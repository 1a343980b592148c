"""Gradient of the tuning cost relative to the forward pass, and compile times.

The tuning cost of configs/front_axle.yaml (every thesis-FLC group free) on the config's
training batch (16 class-C roads × 3 s) and on 1024 roads × 5 s; for the batched core
(``suspjax.fast.make_loss``) and the per-road code (``suspjax.tuning.make_loss``). Rows
report value-and-gradient time / forward (cost only) time, both from the same process,
compile times, and XLA's temporary memory. Attempts vary the checkpoint mode and the
fuzzy backward; an interleaved section times the forward and the gradients alternately
(minimum CPU s), and the tuning step's compile is measured for each gradient path.

    python benchmarks/gradient.py [--quick] [--flag] [--cpu-threads N]
"""

from __future__ import annotations

import os
import sys
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={})

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import (  # noqa: E402
    block,
    compile_timed_cpu,
    machine,
    table,
    threads_suffix,
    timed,
    write_json,
)

from suspjax import fast, front_axle  # noqa: E402
from suspjax.controllers import fuzzy  # noqa: E402
from suspjax.cost import CostReferences, CostSpec, CostWeights  # noqa: E402
from suspjax.parameterise import FAMILY_GROUPS, fuzzy_tunable  # noqa: E402
from suspjax.tuning import make_loss  # noqa: E402

DT = 1e-3
VEHICLE = front_axle().default_params()
SEED = fuzzy.thesis_params(dtype=jnp.float32)
TUNABLE = fuzzy_tunable(SEED, FAMILY_GROUPS["fuzzy"])
# references of the order of the passive suspension's on class C (their values do not
# change the cost of a gradient; the tuning benchmark computes the config's own)
SPEC = CostSpec(
    CostWeights(),
    CostReferences(0.35, 0.035, 0.006),
    travel_limit=0.1,
    force_limit=3000.0,
    skip=0.5,
)


def roads(n, duration):
    return fast.iso8608_batch(
        jax.random.PRNGKey(7),
        duration,
        DT,
        n,
        road_class="C",
        speed=20.0,
        tracks="correlated",
        correlation=0.5,
        dtype=jnp.float32,
    )


def losses(kind, **options):
    if kind == "fast":
        controller = fast.fuzzy_controller(
            custom_gradient=options.pop("custom_gradient", True),
            stack_corners=options.pop("stack_corners", "auto"),
            # explicit: the rows are labelled by it (run 3's default was False)
            pack_params=options.pop("pack_params", False),
        )
        # explicit too: make_loss's default is "adjoint" since run 7, the rows' is "step"
        options.setdefault("checkpoint", "step")
        return fast.make_loss(
            fast.front_axle(
                trig=options.pop("trig", "poly"),
                adjoint=options.pop("adjoint", False),
                # the model's default (attempt 101: stored at small adjoint batches)
                store_stages=options.pop("store_stages", "auto"),
            ),
            controller,
            TUNABLE,
            VEHICLE,
            DT,
            SPEC,
            **options,
        )
    return make_loss(front_axle(), fuzzy.fuzzy_controller(), TUNABLE, VEHICLE, DT, SPEC)


def measure(label, kind, road_batch, repeats=3, **options):
    loss = losses(kind, **options)
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), TUNABLE.raw)
    fwd, t_fwd_compile, _ = compile_timed_cpu(jax.jit(lambda p, r: loss(p, r)[0]), raw, road_batch)
    grad, t_grad_compile, c_grad_compile = compile_timed_cpu(
        jax.jit(jax.value_and_grad(lambda p, r: loss(p, r)[0])), raw, road_batch
    )
    t_f = timed(fwd, raw, road_batch, repeats=repeats)
    t_g = timed(grad, raw, road_batch, repeats=repeats)
    row = {
        "row": label,
        "B": road_batch.shape[0],
        "duration_s": (road_batch.shape[1] - 1) / 2 * DT,
        "forward_cpu_s": t_f["cpu_s"],
        "grad_cpu_s": t_g["cpu_s"],
        "forward_wall_s": t_f["wall_s"],
        "grad_wall_s": t_g["wall_s"],
        "grad_over_forward": t_g["cpu_s"] / t_f["cpu_s"],
        "forward_compile_s": t_fwd_compile,
        "grad_compile_s": t_grad_compile,
        "grad_compile_cpu_s": c_grad_compile,
        "load_average_1min": os.getloadavg()[0],
        "grad_temp_MiB": grad.memory_analysis().temp_size_in_bytes / 2**20,
    }
    print(row, flush=True)
    return row


def interleaved(road_batch, variants, repeats=7):
    """Forward and gradients timed alternately in one process (minimum CPU s of ``repeats``):
    the steadier ratio on a loaded machine."""
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), TUNABLE.raw)
    loss = losses("fast")
    fns = {"forward": jax.jit(lambda p, r: loss(p, r)[0]).lower(raw, road_batch).compile()}
    for label, options in variants:
        lo = losses("fast", **options)
        fns[label] = (
            jax.jit(jax.value_and_grad(lambda p, r, lo=lo: lo(p, r)[0]))
            .lower(raw, road_batch)
            .compile()
        )
    load_start = os.getloadavg()[0]
    best = {k: float("inf") for k in fns}
    for f in fns.values():
        block(f(raw, road_batch))
    for _ in range(repeats):
        for k, f in fns.items():
            c0 = time.process_time()
            block(f(raw, road_batch))
            best[k] = min(best[k], time.process_time() - c0)
    row = {
        "B": road_batch.shape[0],
        "duration_s": (road_batch.shape[1] - 1) / 2 * DT,
        "repeats": repeats,
        "min_cpu_s": best,
        "grad_over_forward": {k: v / best["forward"] for k, v in best.items()},
        "load_start": load_start,
        "load_end": os.getloadavg()[0],
    }
    print(row, flush=True)
    return row


def tuning_step_compile(kind, compiler_options="auto", **loss_options):
    """Compile of the whole jitted tuning step of ``suspjax.tuning.make_step`` (16 roads × 3 s
    sampled inside it by the fast generator, value and gradient, adam), as ``tune`` runs it
    (``compiler_options="auto"``: XLA:CPU's classic emitters, ``None``: XLA's defaults), and
    the step's run time (minimum of 10 calls, wall s)."""
    from suspjax.tune_setup import road_sampler
    from suspjax.tuning import OptimiserSpec, make_optimiser, make_step

    options = dict(road_class="C", speed=20.0, n_wheels=2, tracks="correlated")
    sample = road_sampler(3.0, DT, 16, dict(options, correlation=0.5), jnp.float32)
    optimiser = make_optimiser(OptimiserSpec("adam", 0.05, "cosine", 1.0, 150, 40, 0.0))
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), TUNABLE.raw)
    step = make_step(
        losses(kind, **loss_options), optimiser, sample, compiler_options=compiler_options
    )
    args = (raw, optimiser.init(raw), jax.random.PRNGKey(0), jnp.asarray(0, jnp.int32))
    compiled, wall, cpu = compile_timed_cpu(step, *args)
    block(compiled(*args))
    run = []
    for _ in range(10):
        t0 = time.perf_counter()
        block(compiled(*args))
        run.append(time.perf_counter() - t0)
    label = kind + "".join(f", {k}={v}" for k, v in loss_options.items())
    row = {
        "loss": label,
        "compiler_options": compiler_options,
        "compile_s": wall,
        "compile_cpu_s": cpu,
        "step_s": min(run),
        "load": os.getloadavg()[0],
    }
    print(row, flush=True)
    return row


def main():
    rows = []
    small = roads(16, 3.0)
    rows.append(measure("fast (checkpoint=step)", "fast", small))
    rows.append(measure("per-road vmap (jax.checkpoint per step)", "per-road", small))
    packed = dict(pack_params=True)
    # what python -m suspjax.tune runs (suspjax.fast.make_loss's defaults)
    defaults = dict(pack_params=True, checkpoint="adjoint")
    adjoints = dict(pack_params=True, adjoint=True, checkpoint="adjoint")
    attempts = [
        ("fast, pack_params + checkpoint=adjoint (make_loss's defaults)", defaults),
        ("fast, packed FLC parameters (pack_params)", packed),
        ("fast, pack_params + plant adjoint + checkpoint=adjoint", adjoints),
        ("fast, corners not stacked", dict(stack_corners=False)),
        ("fast, no cotangent fences", dict(grad_fence=False)),
        ("fast, checkpoint=both", dict(checkpoint="both")),
        ("fast, checkpoint=chunk", dict(checkpoint="chunk")),
        ("fast, checkpoint=None", dict(checkpoint=None)),
        ("fast, autodiff fuzzy backward", dict(custom_gradient=False)),
        ("fast, fence=False", dict(fence=False)),
    ]
    for label, options in attempts[: 3 if OPTS["quick"] else None]:
        rows.append(measure(label, "fast", small, **options))
    ab = [
        interleaved(
            small,
            [
                ("split", {}),
                ("pack_params", packed),
                ("pack_params + checkpoint=adjoint (defaults)", defaults),
                ("pack_params + adjoints", adjoints),
            ],
        )
    ]
    # the target's own pair (issue 7: gradient <= 3x forward), alone: the five-program
    # rotation above also measures each program after a different one (run 8)
    ab.append(interleaved(small, [("make_loss defaults", defaults)], repeats=11))
    steps = [tuning_step_compile(kind) for kind in ("fast", "per-road")]
    # XLA's defaults against the classic emitters (make_step's "auto"), alternately
    for options in ("auto", None, "auto", None):
        steps.append(tuning_step_compile("fast", compiler_options=options, **defaults))
    steps.append(tuning_step_compile("fast", **adjoints))
    if not OPTS["quick"]:
        big = roads(1024, 5.0)
        rows.append(measure("fast (checkpoint=both)", "fast", big, repeats=2, checkpoint="both"))
        # make_loss's defaults at this batch (the split parameters of pack_params="auto")
        rows.append(
            measure(
                "fast, checkpoint=adjoint (make_loss's defaults)",
                "fast",
                big,
                repeats=2,
                checkpoint="adjoint",
            )
        )
        rows.append(
            measure(
                "fast, pack_params (checkpoint=both)",
                "fast",
                big,
                repeats=2,
                checkpoint="both",
                pack_params=True,
            )
        )
        rows.append(measure("per-road vmap (jax.checkpoint per step)", "per-road", big, repeats=2))
    fast_forward = {r["B"]: r["forward_cpu_s"] for r in rows if r["row"].startswith("fast (")}
    for r in rows:
        r["grad_over_fast_forward"] = r["grad_cpu_s"] / fast_forward[r["B"]]
    write_json(
        "gradient" + threads_suffix(),
        {
            "machine": machine(),
            "options": OPTS,
            "rows": rows,
            "tuning_step_compile": steps,
            "interleaved": ab,
            "n_params": sum(x.size for x in jax.tree_util.tree_leaves(TUNABLE.raw)),
        },
    )
    print(
        table(
            rows,
            [
                ("row", "implementation"),
                ("B", "B"),
                ("duration_s", "s"),
                ("grad_over_forward", "grad / own forward"),
                ("grad_over_fast_forward", "grad / fast forward"),
                ("grad_compile_s", "grad compile s"),
                ("grad_compile_cpu_s", "compile CPU s"),
                ("grad_temp_MiB", "temp MiB"),
            ],
        )
    )


if __name__ == "__main__":
    main()
