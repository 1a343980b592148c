"""The tuning loss's forward and gradient on two checkouts of suspjax, in one process.

``benchmarks/gradient_scaling.py --against`` alternates fresh processes, which needs many
rounds on a machine whose timings swing by up to 30 % between processes of one program
(docs/PERFORMANCE.md, run 16). This script imports this checkout's ``suspjax`` and another
checkout's, copied into a temporary folder as the package ``suspjax_against`` (its imports
renamed), compiles each one's forward and value-and-gradient of ``gradient.py``'s tuning
loss (the thesis FLC on the front axle, every group free) on the same roads, and alternates
their calls in one process, so what a process's placement and the machine's state do to
both cancels. It prints each program's minimum over ``--calls`` calls (process CPU time),
the gradient over its own forward, the gradient of this checkout over the other's, and the
loss and gradient sums (equal where the change is exact).

    python benchmarks/gradient_inprocess.py --against DIR [--roads 1024] [--duration 1]
           [--calls 11] [--cpu-threads N] [--retain-memory] [--store-stages] [--flag]

``--store-stages``: both checkouts' gradients with ``fast.front_axle(store_stages=True)``
(the other checkout must have the option: 3460222 or later).
"""

from __future__ import annotations

import argparse
import importlib
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _common import (  # noqa: E402
    abs_sum,
    against_option,
    alternate,
    commit_of,
    machine,
    table,
    threads_suffix,
    write_json,
)
from gradient import DT, SPEC, roads  # noqa: E402

RENAMED = "suspjax_against"


def renamed_copy(checkout: str, folder: str, name: str = RENAMED) -> str:
    """``checkout``'s ``suspjax`` copied into ``folder`` as the package ``name``."""
    target = Path(folder) / name
    shutil.copytree(
        Path(checkout) / "suspjax", target, ignore=shutil.ignore_patterns("__pycache__")
    )
    for path in target.rglob("*.py"):
        path.write_text(re.sub(r"\bsuspjax\b", name, path.read_text()))
    return name


def programs(
    package: str,
    batch,
    compiler_options: dict | None = None,
    store_stages: bool | str | None = None,
    loss_options: dict | None = None,
):
    """The compiled forward and value-and-gradient of ``package``'s tuning loss (the one
    ``gradient.py`` and ``gradient_scaling.py`` time), and its raw parameters;
    ``compiler_options`` as ``jax.jit``'s; ``store_stages`` as ``fast.front_axle``'s (a
    checkout at 3460222 or later; ``None``: the model's default, not passed);
    ``loss_options`` go to ``fast.make_loss`` (and so to ``fast.simulate``: e.g.
    ``{"block_size": None}``)."""
    pkg = importlib.import_module(package)
    fast = importlib.import_module(f"{package}.fast")
    fuzzy = importlib.import_module(f"{package}.controllers.fuzzy")
    cost = importlib.import_module(f"{package}.cost")
    par = importlib.import_module(f"{package}.parameterise")
    tunable = par.fuzzy_tunable(fuzzy.thesis_params(dtype=jnp.float32), par.FAMILY_GROUPS["fuzzy"])
    # gradient.py's SPEC in the package's own classes
    spec = cost.CostSpec(
        cost.CostWeights(*SPEC.weights), cost.CostReferences(*SPEC.references), *SPEC[2:]
    )
    vehicle = pkg.front_axle().default_params()
    # the keyword only when asked for: an --against checkout older than 3460222 lacks it
    if store_stages is None:
        model = fast.front_axle()
    else:
        model = fast.front_axle(store_stages=store_stages)
    loss = fast.make_loss(
        model, fast.fuzzy_controller(), tunable, vehicle, DT, spec, **(loss_options or {})
    )
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), tunable.raw)
    value = jax.value_and_grad(lambda p, r: loss(p, r)[0])
    forward = jax.jit(lambda p, r: loss(p, r)[0], compiler_options=compiler_options)
    gradient = jax.jit(value, compiler_options=compiler_options)
    forward = forward.lower(raw, batch).compile()
    gradient = gradient.lower(raw, batch).compile()
    return forward, gradient, raw


def compiled_pairs(packages: dict, batch, store_stages: bool) -> dict:
    """:func:`programs` of each ``label: package`` in ``packages``, keyed ``(label,
    "forward")`` and ``(label, "gradient")`` as ``_common.alternate`` takes them;
    ``store_stages``: every model with ``store_stages=True`` (else the model's default)."""
    compiled = {}
    for label, package in packages.items():
        forward, gradient, raw = programs(
            package, batch, store_stages=True if store_stages else None
        )
        compiled[label, "forward"] = forward, (raw, batch)
        compiled[label, "gradient"] = gradient, (raw, batch)
    return compiled


def loss_arguments(parser: argparse.ArgumentParser, store_help: str) -> None:
    """The options of the scripts that time this tuning loss in one process (this one,
    ``loss_options.py`` and ``fuzzy_backward_bound.py``)."""
    parser.add_argument("--roads", type=int, default=1024)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--calls", type=int, default=11)
    parser.add_argument("--cpu-threads", default=None)
    parser.add_argument("--retain-memory", action="store_true", help="as the other benchmarks")
    parser.add_argument("--flag", action="store_true", help="as the other benchmarks")
    parser.add_argument("--store-stages", action="store_true", help=store_help)


def check_loss_arguments(parser: argparse.ArgumentParser, args) -> None:
    """:func:`loss_arguments`' values, refused by name where they cannot run."""
    if args.roads < 1 or args.duration <= 0 or args.calls < 1:
        parser.error("--roads and --calls: whole numbers >= 1; --duration: seconds > 0")
    if args.duration <= SPEC.skip:
        parser.error(f"--duration {args.duration}: must exceed the cost's skip, {SPEC.skip} s")


#: The table columns of :func:`timing_row` (the sums after a script's own columns).
TIMING_COLUMNS = [
    ("B", "B"),
    ("duration_s", "road s"),
    ("forward_cpu_s", "forward s"),
    ("gradient_cpu_s", "gradient s"),
    ("ratio", "grad / forward"),
]
SUMS = [("loss", "loss"), ("gradient_abs_sum", "Σ|gradient|")]


def timing_row(args, best: dict, outputs: dict, key) -> dict:
    """One program pair's row: the options, ``alternate``'s fastest forward and gradient
    of ``key``, their ratio, and the loss and Σ|gradient| (equal where a change is exact)."""
    value, grad = outputs[key, "gradient"]
    return {
        "B": args.roads,
        "duration_s": args.duration,
        "store_stages": args.store_stages,
        "forward_cpu_s": best[key, "forward"],
        "gradient_cpu_s": best[key, "gradient"],
        "ratio": best[key, "gradient"] / best[key, "forward"],
        "loss": f"{float(value):.7g}",
        "gradient_abs_sum": f"{abs_sum(grad):.7g}",
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--against", required=True, help="another suspjax checkout")
    loss_arguments(parser, "fast.front_axle(store_stages=True), both")
    args = parser.parse_args()
    against = against_option(sys.argv)
    check_loss_arguments(parser, args)
    batch = roads(args.roads, args.duration)
    folder = tempfile.mkdtemp(prefix="suspjax_against_")
    try:
        sys.path.insert(0, folder)
        other = f"commit {commit_of(against)}"
        labels = {"this checkout": "suspjax", other: renamed_copy(against, folder)}
        compiled = compiled_pairs(labels, batch, args.store_stages)
        best, outputs = alternate(compiled, args.calls, clock=time.process_time)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows = [
        {
            "suspjax": label,
            **timing_row(args, best, outputs, label),
            "gradient_over_against": best[label, "gradient"] / best[other, "gradient"],
        }
        for label in labels
    ]
    columns = [("suspjax", "suspjax"), *TIMING_COLUMNS]
    print(table(rows, columns + [("gradient_over_against", "gradient / other's"), *SUMS]))
    write_json(
        "gradient_inprocess" + threads_suffix() + ("_stored" if args.store_stages else ""),
        {"machine": machine(), "calls": args.calls, "against": against, "rows": rows},
    )


if __name__ == "__main__":
    main()
