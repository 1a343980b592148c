"""The tuning loss under several option sets of one checkout, alternated in one process.

``gradient_inprocess.py`` compares two checkouts; this script compares option sets of one:
each ``--variant NAME=KEYWORDS`` compiles ``gradient.py``'s tuning loss (the thesis FLC on the
front axle, every group free) with ``KEYWORDS`` (a Python dict literal of
``suspjax.fast.make_loss`` / ``suspjax.fast.simulate`` keywords, e.g. ``'{"unroll": 2}'``)
passed to ``fast.make_loss``, next to a ``default`` variant (``{}``) that is always run. The
forwards and value-and-gradients of all variants are called in turn, ``--calls`` rounds
after a warm-up (``_common.alternate``, process CPU time), so what a process's placement
and the machine's state do to one does to all. It prints each variant's fastest forward
and gradient, the gradient over its own forward, both over the default variant's, and the
loss and Σ|gradient| (equal where an option does not change the arithmetic).

    python benchmarks/loss_options.py --variant NAME=KEYWORDS [--variant ...]
           [--roads 1024] [--duration 1] [--calls 11] [--store-stages]
           [--cpu-threads N] [--retain-memory] [--flag]

``--store-stages``: every variant with ``fast.front_axle(store_stages=True)``.
"""

from __future__ import annotations

import argparse
import ast
import sys
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

from _common import alternate, machine, table, threads_suffix, write_json  # noqa: E402
from gradient import roads  # noqa: E402
from gradient_inprocess import (  # noqa: E402
    SUMS,
    TIMING_COLUMNS,
    check_loss_arguments,
    loss_arguments,
    programs,
    timing_row,
)


def variant(text: str) -> tuple[str, dict]:
    """``NAME=KEYWORDS`` as ``(name, keywords)``; a clear error for anything else."""
    name, sep, keywords = text.partition("=")
    if not sep or not name.isidentifier() or name == "default":
        raise argparse.ArgumentTypeError(
            f"--variant {text!r}: expected NAME=KEYWORDS, NAME an identifier other than "
            "'default' (which always runs with no keywords)"
        )
    try:
        options = ast.literal_eval(keywords)
    except (ValueError, SyntaxError) as err:
        raise argparse.ArgumentTypeError(
            f"--variant {name}: KEYWORDS {keywords!r} is not a Python literal ({err})"
        ) from None
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise argparse.ArgumentTypeError(
            f"--variant {name}: KEYWORDS {keywords!r} must be a dict with string keys, "
            "e.g. '{\"unroll\": 2}'"
        )
    return name, options


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--variant", type=variant, action="append", required=True)
    loss_arguments(parser, "fast.front_axle(store_stages=True)")
    args = parser.parse_args()
    check_loss_arguments(parser, args)
    variants = dict([("default", {})] + args.variant)
    if len(variants) != len(args.variant) + 1:
        parser.error("each --variant needs a name of its own")
    batch = roads(args.roads, args.duration)
    compiled = {}
    for name, options in variants.items():
        try:
            forward, gradient, raw = programs(
                "suspjax",
                batch,
                store_stages=True if args.store_stages else None,
                loss_options=options,
            )
        except (TypeError, ValueError) as err:
            raise SystemExit(f"--variant {name} {options}: {err}") from None
        compiled[name, "forward"] = forward, (raw, batch)
        compiled[name, "gradient"] = gradient, (raw, batch)
    best, outputs = alternate(compiled, args.calls, clock=time.process_time)
    rows = [
        {
            "variant": name,
            "options": repr(options),
            **timing_row(args, best, outputs, name),
            "forward_over_default": best[name, "forward"] / best["default", "forward"],
            "gradient_over_default": best[name, "gradient"] / best["default", "gradient"],
        }
        for name, options in variants.items()
    ]
    columns = [("variant", "variant"), ("options", "options"), *TIMING_COLUMNS]
    columns += [
        ("forward_over_default", "forward / default's"),
        ("gradient_over_default", "gradient / default's"),
    ]
    print(table(rows, columns + SUMS))
    write_json(
        "loss_options" + threads_suffix() + ("_stored" if args.store_stages else ""),
        {"machine": machine(), "calls": args.calls, "rows": rows},
    )


if __name__ == "__main__":
    main()
