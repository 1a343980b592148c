"""How much of the wide tuning gradient the FLC's backward costs: a timing bound, in one process.

The question it answers: would a faster fuzzy backward (fewer kernels, a native kernel)
bring the gradient of ``gradient.py``'s tuning loss (the thesis FLC on the front axle, every
group free) under 3x its forward at wide batches? It compiles the exact gradient of this
checkout's loss next to two stand-ins, each a renamed copy of the package
(``gradient_inprocess.renamed_copy``) whose wide-batch fuzzy backward
(``fast.controllers._centre_average_sunk``, what the adjoint's re-run differentiates above
``STACK_BELOW`` roads) is replaced, in that copy only, by one that does almost nothing:

* ``no_fuzzy_backward``: the input cotangents are ``ct x scaling`` (a linear map of the
  force's cotangent, the cheapest stand-in that keeps the state's adjoint flowing), and the
  centres, widths, scalings and rule table get zero cotangents (the output gain, outside
  this rule, still gets its own), which lets XLA drop the recompute of the inference
  wherever nothing else reads it;
* ``accumulators_only``: the same, and each of the 22 per-road parameter accumulators of
  the backward's carry (the centres', widths' and scalings' ``sinks``, shared by the
  corners) is fed a multiple of ``ct`` by both corners, so their additions, reads and
  writes are still paid.

Their gradients are **wrong by construction** (the printed Σ|gradient| says so); only their
times mean something: the time of a gradient whose fuzzy backward costs almost nothing,
which an implementation of the exact one can approach but not beat (beyond the machine's
noise: the three copies' forwards, one program, differed by up to 19 % in one process in
run 30). The
forwards and gradients of all three are called in turn (``_common.alternate_clocks``: wall
and process CPU time, minimum over ``--calls`` rounds after a warm-up), and each gradient
is printed over the exact forward.

    python benchmarks/fuzzy_backward_bound.py [--roads 1024] [--duration 3] [--calls 7]
           [--store-stages] [--cpu-threads N] [--retain-memory] [--flag]
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
import tempfile
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import (  # noqa: E402
    ROOT,
    abs_sum,
    alternate_clocks,
    machine,
    table,
    threads_suffix,
    write_json,
)
from gradient import roads  # noqa: E402
from gradient_inprocess import (  # noqa: E402
    check_loss_arguments,
    compiled_pairs,
    loss_arguments,
    renamed_copy,
)

from suspjax.fast.controllers import STACK_BELOW  # noqa: E402


def _zeros(tree):
    return jax.tree_util.tree_map(jnp.zeros_like, tree)


def no_fuzzy_backward(res, ct):
    """The stand-in rule of ``_centre_average_sunk``: no inference differentiated."""
    (cs, ws, rules, scales, xs, *_), sinks = res
    ct_xs = tuple(ct * scales[i] for i in range(len(xs)))
    return _zeros(cs), _zeros(ws), _zeros(rules), _zeros(scales), ct_xs, _zeros(sinks)


def accumulators_only(res, ct):
    """:func:`no_fuzzy_backward` with every per-road sink fed ``(k + 1) ct`` (``k`` its
    index: distinct values, so no two accumulators are the same), without reading the
    sinks' values, as the exact rule does not."""
    cts = no_fuzzy_backward(res, ct)
    leaves, tree = jax.tree_util.tree_flatten(res[1])
    fed = [(ct * (k + 1)).astype(s.dtype) for k, s in enumerate(leaves)]
    return (*cts[:5], jax.tree_util.tree_unflatten(tree, fed))


STAND_INS = {"no_fuzzy_backward": no_fuzzy_backward, "accumulators_only": accumulators_only}


def stand_in_copy(folder: str, name: str, rule) -> str:
    """A renamed copy of this checkout's package whose wide fuzzy backward is ``rule``."""
    target = renamed_copy(str(ROOT), folder, f"suspjax_{name}")
    importlib.invalidate_caches()  # the folder changed after the first copy's import
    controllers = importlib.import_module(f"{target}.fast.controllers")
    # the copy's own custom-VJP object: the real package is untouched
    controllers._centre_average_sunk.defvjp(controllers._cas_fwd, rule)
    return target


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    loss_arguments(parser, "fast.front_axle(store_stages=True), every variant")
    parser.set_defaults(duration=3.0, calls=7)
    args = parser.parse_args()
    check_loss_arguments(parser, args)
    if args.roads <= STACK_BELOW:
        parser.error(
            f"--roads {args.roads}: the stand-ins replace the wide backward, "
            f"> {STACK_BELOW} roads (suspjax.fast.controllers.STACK_BELOW)"
        )
    batch = roads(args.roads, args.duration)
    folder = tempfile.mkdtemp(prefix="suspjax_bound_")
    try:
        sys.path.insert(0, folder)
        packages = {"exact": "suspjax"}
        for name, rule in STAND_INS.items():
            packages[name] = stand_in_copy(folder, name, rule)
        compiled = compiled_pairs(packages, batch, args.store_stages)
        (wall, cpu), outputs = alternate_clocks(
            compiled, args.calls, (time.perf_counter, time.process_time)
        )
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows = []
    for label in packages:
        value, grad = outputs[label, "gradient"]
        rows.append(
            {
                "variant": label,
                "B": args.roads,
                "duration_s": args.duration,
                "store_stages": args.store_stages,
                "forward_wall_s": wall[label, "forward"],
                "gradient_wall_s": wall[label, "gradient"],
                "ratio_wall": wall[label, "gradient"] / wall["exact", "forward"],
                "forward_cpu_s": cpu[label, "forward"],
                "gradient_cpu_s": cpu[label, "gradient"],
                "ratio_cpu": cpu[label, "gradient"] / cpu["exact", "forward"],
                "gradient_over_exact": wall[label, "gradient"] / wall["exact", "gradient"],
                "loss": f"{float(value):.7g}",
                "gradient_abs_sum": f"{abs_sum(grad):.7g}",
            }
        )
    columns = [
        ("variant", "fuzzy backward"),
        ("B", "B"),
        ("duration_s", "road s"),
        ("forward_wall_s", "forward s"),
        ("gradient_wall_s", "gradient s"),
        ("ratio_wall", "grad / exact forward (wall)"),
        ("ratio_cpu", "(CPU)"),
        ("gradient_over_exact", "gradient / exact's"),
        ("loss", "loss"),
        ("gradient_abs_sum", "Σ|gradient|"),
    ]
    print(table(rows, columns))
    print("(the stand-ins' gradients are wrong by construction: only their times count)")
    write_json(
        "fuzzy_backward_bound" + threads_suffix() + ("_stored" if args.store_stages else ""),
        {"machine": machine(), "calls": args.calls, "rows": rows},
    )


if __name__ == "__main__":
    main()
