"""The tuning step's compile, phase by phase, in fresh processes (issue 7's "compile ≤ 5 s").

The step is the one ``python -m suspjax.tune configs/front_axle.yaml`` compiles for the FLC:
``suspjax.tuning.make_step`` over ``suspjax.fast.make_loss``'s defaults (the thesis FLC,
every group free), 16 roads × 3 s sampled inside it by the fast generator, adam,
``compiler_options="auto"`` (as ``benchmarks/gradient.py``'s "Compile of the whole tuning
step" rows). Each worker is a fresh process (nothing cached) that times JAX's tracing
(``jit(...).trace``), lowering to StableHLO, and XLA's compile separately, then the step's
run time (minimum of 10 calls); the trace's time inside ``jax.closure_convert`` (the
adjoint's traces of the step) and ``jax.eval_shape`` is reported on its own, and after the
step's figures the road sampler is compiled alone (its XLA time). Workers alternate for
``--rounds N`` (default 3; 1 with ``--quick``); with ``--against DIR`` the ``suspjax`` found
in ``DIR`` (e.g. a ``git worktree`` of an earlier commit) alternates with this checkout in the
same run (each round switching which goes first; every worker checks which ``suspjax`` it
imported), and the largest relative difference of the two steps' updated parameters is
printed. Each checkout is labelled by its commit; the JSON holds every process's figures.
``--xla-flags "A;B"`` also runs each checkout with each extra ``XLA_FLAGS`` setting (XLA reads
its flags once per process: a process-wide option such as one of XLA:CPU's
``--xla_backend_extra_options``, which ``jax.jit``'s ``compiler_options`` cannot set): the
variants take turns process by process (their order reversed each round), and the script
prints how far each variant's updated parameters are from the first variant's.

    python benchmarks/tuning_compile.py [--quick] [--rounds N] [--against DIR]
                                        [--xla-flags "FLAGS;FLAGS"] [--cpu-threads N]
"""

from __future__ import annotations

import json
import os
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
exit_on_help(ARGS, __doc__, {"--rounds": 1, "--against": 1, "--xla-flags": 1, "--worker": 0})
WORKER = "--worker" in ARGS
ROUNDS = int_option(ARGS, "--rounds") or (1 if "--quick" in ARGS else 3)
EXTRA = xla_flags_option(ARGS)
PHASES = ("trace_s", "lower_s", "xla_s", "total_s")
PARTS = ("closure_convert_s", "eval_shape_s", "sampler_xla_s")


def _launch() -> int:
    against = against_option(ARGS)
    passed = without(without(without(ARGS, "--rounds"), "--against"), "--xla-flags")
    # this checkout: the suspjax this interpreter imports (an editable install when the
    # benchmarks run from a copy), located without importing it
    import importlib.util

    here = os.path.dirname(os.path.dirname(importlib.util.find_spec("suspjax").origin))
    codes = {f"this checkout ({commit_of(here)})": here}
    if against is not None:
        codes[f"commit {commit_of(against)}"] = against
    # each checkout with XLA's defaults, then with each --xla-flags setting
    variants = {
        (f"{code}, XLA_FLAGS {flags}" if flags else code): (path, flags)
        for code, path in codes.items()
        for flags in [""] + EXTRA
    }
    runs: dict[str, list[dict]] = {v: [] for v in variants}
    for i in range(ROUNDS):
        # alternate which variant goes first, so none always runs on a cooler machine
        order = list(variants.items())[:: 1 if i % 2 == 0 else -1]
        for variant, (path, flags) in order:
            env = xla_flags_env(flags)
            result = checkout_worker([sys.executable, __file__, *passed, "--worker"], path, env)
            if result is None:
                return 1
            runs[variant].append(result)
    rows = []
    for code, results in runs.items():
        row = {"code": code, "rounds": len(results)}
        for key in (*PHASES, "step_s", *PARTS):
            values = [r[key] for r in results]
            row[key] = statistics.median(values)
            row[key.removesuffix("_s") + "_range"] = f"{min(values):.2f}–{max(values):.2f}"
        rows.append(row)
    print(
        table(
            rows,
            [
                ("code", "suspjax"),
                ("rounds", "processes"),
                ("trace_s", "trace s (median)"),
                ("lower_s", "lower s"),
                ("xla_s", "XLA s"),
                ("total_s", "total s"),
                ("total_range", "total s (range)"),
                ("step_s", "step s (min of 10)"),
                ("closure_convert_s", "of the trace: closure_convert s"),
                ("eval_shape_s", "eval_shape s"),
                ("sampler_xla_s", "sampler alone: XLA s"),
            ],
        )
    )
    names = list(runs)
    differences = {}
    if len(names) > 1:
        import numpy as np

        a = runs[names[0]][0]["updated"]
        for name in names[1:]:
            b = runs[name][0]["updated"]
            differences[name] = max(
                float(np.max(np.abs(np.subtract(b[k], a[k]))) / max(np.max(np.abs(a[k])), 1e-30))
                for k in a
            )
            print(
                f"{name}: updated parameters differ from {names[0]}'s by at most "
                f"{differences[name]:.1e} (relative)"
            )
    first = runs[names[0]][0]
    write_json(
        "tuning_compile" + first["threads_suffix"],
        {
            "machine": first["machine"],
            "rounds": ROUNDS,
            "xla_flags": EXTRA,
            "runs": runs,
            "rows": rows,
            "updated_relative_difference": differences,
        },
    )
    return 0


if __name__ == "__main__" and not WORKER:  # the launcher: no JAX here
    sys.exit(_launch())

OPTS = setup(ARGS)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import block, machine, threads_suffix  # noqa: E402
from gradient import DT, SPEC, TUNABLE, VEHICLE  # noqa: E402

import suspjax  # noqa: E402
from suspjax import fast  # noqa: E402
from suspjax.runtime import fast_compile_options  # noqa: E402
from suspjax.tune_setup import road_sampler  # noqa: E402
from suspjax.tuning import OptimiserSpec, make_optimiser, make_step  # noqa: E402


def main() -> dict:
    loss = fast.make_loss(fast.front_axle(), fast.fuzzy_controller(), TUNABLE, VEHICLE, DT, SPEC)
    options = dict(road_class="C", speed=20.0, n_wheels=2, tracks="correlated", correlation=0.5)
    sample = road_sampler(3.0, DT, 16, options, jnp.float32)
    optimiser = make_optimiser(OptimiserSpec("adam", 0.05, "cosine", 1.0, 150, 40, 0.0))
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), TUNABLE.raw)
    step = make_step(loss, optimiser, sample, compiler_options="auto")
    args = (raw, optimiser.init(raw), jax.random.PRNGKey(0), jnp.asarray(0, jnp.int32))
    inside = {"closure_convert": 0.0, "eval_shape": 0.0}

    def clocked(name, fn):
        def wrapper(*a, **k):
            start = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                inside[name] += time.perf_counter() - start

        return wrapper

    originals = {name: getattr(jax, name) for name in inside}
    for name, fn in originals.items():
        setattr(jax, name, clocked(name, fn))
    t0 = time.perf_counter()
    try:
        traced = step.trace(*args)
    finally:
        for name, fn in originals.items():
            setattr(jax, name, fn)
    t1 = time.perf_counter()
    lowered = traced.lower()
    t2 = time.perf_counter()
    compiled = lowered.compile()
    t3 = time.perf_counter()
    updated, _, _ = block(compiled(*args))
    runs = []
    for _ in range(10):
        s0 = time.perf_counter()
        block(compiled(*args))
        runs.append(time.perf_counter() - s0)
    # after the step's figures, so that they are a fresh process's
    sampler = jax.jit(sample, compiler_options=fast_compile_options()).lower(args[2])
    s0 = time.perf_counter()
    sampler.compile()
    sampler_xla = time.perf_counter() - s0
    return {
        "machine": machine(),
        "threads_suffix": threads_suffix(),
        "suspjax": suspjax.__file__,
        "trace_s": t1 - t0,
        "lower_s": t2 - t1,
        "xla_s": t3 - t2,
        "total_s": t3 - t0,
        "step_s": min(runs),
        "closure_convert_s": inside["closure_convert"],
        "eval_shape_s": inside["eval_shape"],
        "sampler_xla_s": sampler_xla,
        "load": os.getloadavg()[0],
        "updated": {k: np.asarray(v).tolist() for k, v in updated.items()},
    }


if __name__ == "__main__":
    print(json.dumps(main()))
