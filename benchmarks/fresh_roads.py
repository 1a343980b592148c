"""Score a tune run's fuzzy controllers on basins.py's fresh roads, paired.

Reads ``DIR/params.json`` (a ``python -m suspjax.tune`` run of configs/front_axle.yaml's
closed loop, such as run 36's) and scores every FLC in it (not the faulted or
preview-wrapped ones) on ``--fresh-batches`` × 16 roads × 3 s drawn as basins.py draws its
fresh roads (``fold_in(PRNGKey(777), i)`` through the config's training-road sampler: roads
neither tuner trained on), with each one's mean cost minus ``--against``'s (default
``flc_tuned``) on the same roads and that paired difference's standard error. The same
test basins.py applies to say whether an end is in the lower region (0.010 or more below
the config's tuned FLC). Prints the table and writes ``fresh_roads.json`` (in
benchmarks/results/, or ``SUSPJAX_BENCHMARK_RESULTS``: run 36 set it to the run's folder).

    python benchmarks/fresh_roads.py DIR [--against NAME] [--fresh-batches N]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from _common import COMMON_OPTIONS, int_option, setup  # noqa: I001

ARGS = sys.argv[1:]
OPTIONS = {"--against": 1, "--fresh-batches": 1}
_valued = {
    i + 1 + k for i, a in enumerate(ARGS) for k in range({**COMMON_OPTIONS, **OPTIONS}.get(a, 0))
}
_folder = {i for i, a in enumerate(ARGS) if i not in _valued and not a.startswith("-")}
# the options to setup (it refuses what it does not know), the folder apart
OPTS = setup([a for i, a in enumerate(ARGS) if i not in _folder], doc=__doc__, options=OPTIONS)
AGAINST = ARGS[ARGS.index("--against") + 1] if "--against" in ARGS else "flc_tuned"
FRESH_BATCHES = int_option(ARGS, "--fresh-batches") or 32
DIRS = [Path(ARGS[i]) for i in sorted(_folder)]
if len(DIRS) != 1 or not all((DIRS[0] / f).is_file() for f in ("params.json", "config.json")):
    raise SystemExit(
        f"give one folder that holds a tune run (params.json, config.json); got {ARGS}"
    )
RUN = DIRS[0]

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import machine, table, write_json  # noqa: E402
from tuning import FRESH_KEY, fresh_road_batches, road_costs, setup_config  # noqa: E402

from suspjax.build import construction  # noqa: E402
from suspjax.params_file import params_like  # noqa: E402


def main():
    s = setup_config()
    saved = json.loads((RUN / "params.json").read_text())
    run_cfg = json.loads((RUN / "config.json").read_text())
    if run_cfg["model"] != json.loads(json.dumps(s["cfg"]["model"])):
        raise SystemExit(f"{RUN}: another model than configs/front_axle.yaml's")
    specs = {c["name"]: c for c in run_cfg["controllers"]}
    # the FLCs built as the config's "flc" is, parameters apart (its inputs, no fault, no
    # preview: suspjax.build.construction); a tuned one by its seed's entry
    plain = construction(specs["flc"])
    names = [
        n
        for n, e in saved.items()
        if e["type"] == "fuzzy" and construction(specs[e.get("seed", n)]) == plain
    ]
    if AGAINST not in names:
        raise SystemExit(f"--against {AGAINST!r}: not a plain FLC of {RUN}; it has {names}")
    roads = fresh_road_batches(s, FRESH_BATCHES)

    @jax.jit  # one program for a batch of 16 roads, every controller
    def costs(params, roads):
        return road_costs(s, params, roads)

    template = jax.tree.map(lambda x: jnp.asarray(x, s["setup"].dtype), s["seed"].params)
    scored = {}
    for n in names:
        params = params_like(template, saved[n]["params"])
        scored[n] = np.concatenate([np.asarray(costs(params, r)) for r in roads])
    reference = scored[AGAINST]
    rows = []
    for n in names:
        diff = scored[n] - reference
        rows.append(
            {
                "controller": n,
                "fresh_mean": float(scored[n].mean()),
                "minus_reference": float(diff.mean()),
                "difference_sem": float(diff.std(ddof=1) / np.sqrt(diff.size)),
            }
        )
    write_json(
        "fresh_roads",
        {
            "machine": machine(),
            "options": {
                **OPTS,
                "run": str(RUN),
                "against": AGAINST,
                "fresh_batches": FRESH_BATCHES,
                "fresh_roads": int(reference.size),
                "fresh_key": FRESH_KEY,
            },
            "controllers": rows,
        },
    )
    shown = [
        {
            "controller": r["controller"],
            "fresh_mean": f"{r['fresh_mean']:.4f}",
            "difference": f"{r['minus_reference']:+.4f} ± {r['difference_sem']:.4f}",
        }
        for r in rows
    ]
    print(
        table(
            shown,
            [
                ("controller", "controller"),
                ("fresh_mean", f"fresh roads ({reference.size} × 3 s)"),
                ("difference", f"minus {AGAINST}'s (± s.e.)"),
            ],
        )
    )


if __name__ == "__main__":
    main()
