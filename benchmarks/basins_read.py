"""Read basins.py's runs (nothing simulated): every row's end, the deflection input's middle
membership set in metres, and for a hand-off its simulations against CMA-ES alone.

For each ``DIR/basins.json`` prints one table. The set's σ in metres of suspension
deflection is its width over the deflection's input scaling (suspjax.parameterise's
``to_params`` of the row's ``raw``; the widths act on the scaled input). A hand-off's
simulations are CMA-ES's before it plus the config's training batch × the tuner's steps;
"CMA-ES alone" is where CMA-ES's own mean first scored as low on the held-out roads
(``–``: not within its budget). docs/PERFORMANCE.md's run 35 reads these tables.

``--params-json FILE`` also writes every row's controller, in the constrained values
``python -m suspjax.tune`` writes, as a params.json (entries ``DIRNAME/row``, the row's name
in lower case with ``_`` for every run of other characters), so that a config can start
from one of them (``params_from``, docs/TUNING.md).

A DIR that holds a ``python -m suspjax.tune`` run instead (params.json and metrics.json,
such as run 36's) gets a table of its fuzzy controllers: the held-out cost
(``iso_c_heldout``), steps and stop, every deflection set's σ and centre in cm (from
params.json), and, where its history.csv has ``flc_tuned``, the mean training cost over the
controller's last :data:`LAST_STEPS` steps minus ``flc_tuned``'s on the same steps (every
tuned controller of a run draws the same training batches, so this is a paired
difference: run 37's screen ranks its seeds by it).

    python benchmarks/basins_read.py DIR [DIR ...] [--params-json FILE]
"""

from __future__ import annotations

import csv
import json
import operator
import re
import statistics
import sys
from pathlib import Path

from _common import first_reaching, setup  # noqa: I001

# before JAX (benchmarks/tuning.py sets it up too, from sys.argv, which holds folders here)
setup([a for a in sys.argv[1:] if a in ("-h", "--help")], doc=__doc__, options={})
ARGS = sys.argv[1:]
PARAMS_JSON = None
if "--params-json" in ARGS:
    at = ARGS.index("--params-json")
    if at + 1 >= len(ARGS):
        raise SystemExit("--params-json needs a file name")
    PARAMS_JSON = Path(ARGS[at + 1])
    ARGS = ARGS[:at] + ARGS[at + 2 :]
DIRS = [Path(a) for a in ARGS]


def _tune_run(d: Path) -> bool:
    return (d / "params.json").is_file() and (d / "metrics.json").is_file()


if not DIRS or not all((d / "basins.json").is_file() or _tune_run(d) for d in DIRS):
    raise SystemExit(
        "give folders that hold basins.json (basins.py's runs) or params.json and "
        f"metrics.json (a tune run's); got {ARGS}"
    )

import jax.numpy as jnp  # noqa: E402
from _common import table  # noqa: E402
from tuning import setup_config  # noqa: E402

from suspjax import params_file  # noqa: E402
from suspjax.io import write_json  # noqa: E402


def row_params(s, raw_json):
    """A row's FLC parameters, from its ``raw`` through the config's Tunable."""
    raw = {
        k: tuple(jnp.asarray(x, v[0].dtype) for x in raw_json[k])
        if isinstance(v, tuple)
        else jnp.asarray(raw_json[k], v.dtype)
        for k, v in s["tunable"].raw.items()
    }
    return s["tunable"].to_params(raw, s["vehicle"])[1]


def entry_name(folder: Path, row: str) -> str:
    """``DIRNAME/row``: the row's name in lower case, ``_`` for runs of other characters."""
    return f"{folder.name}/{re.sub(r'[^a-z0-9]+', '_', row.lower()).strip('_')}"


def middle_sigma_m(s, raw_json) -> float:
    """σ of the deflection input's middle set, in metres of deflection, for a row's ``raw``."""
    params = row_params(s, raw_json)
    widths = params.widths[0]  # input 0: the suspension deflection
    return float(widths[widths.shape[0] // 2] / params.input_scaling[0])


def rows_of(s, run: dict) -> list[dict]:
    batch = s["train"]["batch"]  # the config's gradient tuner's roads per step
    out = []
    for r in run["controllers"]:
        row = {
            "controller": r["controller"],
            "steps": r.get("steps"),
            "stopped": r.get("stopped"),
            "start": f"{r['start_heldout_cost']:.4f}" if "start_heldout_cost" in r else None,
            "heldout": f"{r['heldout_cost']:.4f}",
            "difference": f"{r['fresh_minus_gradient']:+.4f} ± {r['difference_sem']:.4f}",
            "sigma_cm": f"{100 * middle_sigma_m(s, r['raw']):.1f}" if "raw" in r else None,
        }
        if "handoff_simulations" in r:
            row["simulations"] = r["handoff_simulations"] + batch * r["steps"]
            row["cma_alone"] = first_reaching(run["cma_history"], r["heldout_cost"])
        out.append(row)
    return out


#: The steps at the end of each controller's tune over which tune_rows compares its training
#: cost with flc_tuned's.
LAST_STEPS = 20


def training_costs(d: Path) -> dict[str, dict[int, float]]:
    """``controller -> {step: training cost}`` from a tune run's history.csv (``{}``
    without one)."""
    path = d / "history.csv"
    if not path.is_file():
        return {}
    out: dict[str, dict[int, float]] = {}
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            out.setdefault(row["controller"], {})[int(row["step"])] = float(row["cost"])
    return out


def last_steps_against(costs: dict[int, float], reference: dict[int, float] | None):
    """The mean of ``costs`` minus ``reference`` over the last LAST_STEPS steps of
    ``costs`` that both have (``None`` without a reference or a common step)."""
    if not reference:
        return None
    steps = [k for k in sorted(costs)[-LAST_STEPS:] if k in reference]
    return sum(costs[k] - reference[k] for k in steps) / len(steps) if steps else None


def tune_rows(d: Path) -> list[dict]:
    """A tune run's fuzzy controllers: held-out cost, steps, stop, deflection sets' σ and
    centres, and the last steps' training cost against ``flc_tuned``'s."""
    params = json.loads((d / "params.json").read_text())
    metrics = json.loads((d / "metrics.json").read_text())
    history = training_costs(d)
    out = []
    for name, entry in params.items():
        if entry["type"] != "fuzzy" or "centres" not in entry["params"]:
            continue  # (a preview-wrapped FLC keeps its sets under "base")
        p = entry["params"]
        sigma = [100 * w / p["input_scaling"][0] for w in p["widths"][0]]
        centres = [100 * c / p["input_scaling"][0] for c in p["centres"][0]]
        last = last_steps_against(history.get(name, {}), history.get("flc_tuned"))
        out.append(
            {
                "controller": name,
                "heldout": f"{metrics[name]['iso_c_heldout']['cost']:.4f}",
                "steps": entry.get("steps"),
                "stopped": entry.get("stopped"),
                "sigma_cm": ", ".join(f"{v:.1f}" for v in sigma),
                "centres_cm": ", ".join(f"{v:.1f}" for v in centres),
                "last_steps": None if last is None else f"{last:+.4f}",
            }
        )
    return out


def screen_rows(d: Path) -> list[dict]:
    """A screened tune run's starts (screen.json, screen.csv): each start's ranked cost over
    the kept one's, its tuning's wall time, and over the ranked window the step-to-step
    (sample) standard deviation of its training cost and of its paired difference from the
    seed start's (the noise the ranking has to see through); the plain ``flc_tuned``'s wall
    time where the run has one."""
    screens = json.loads((d / "screen.json").read_text())
    walls: dict[str, float] = {}
    costs: dict[str, dict[int, float]] = {}
    with (d / "screen.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            walls[row["controller"]] = float(row["wall_time"])  # the start's last step's
            costs.setdefault(row["controller"], {})[int(row["step"])] = float(row["cost"])
    out = []
    for name, screen in screens.items():
        lo, hi = screen["window"]
        kept = next(x for x in screen["starts"] if x["label"] == screen["winner"])

        def window_of(label, lo=lo, hi=hi):
            # None where the start stopped before the window's end (ranked last, null)
            steps = costs[label]
            return (
                [steps[k] for k in range(lo, hi)]
                if all(k in steps for k in range(lo, hi))
                else None
            )

        seed = window_of(f"{name}.seed")
        for start in screen["starts"]:
            label = f"{name}.{start['label']}"
            window = window_of(label)
            ranked = start["window_cost"]
            sd = paired = None
            if window is not None and len(window) > 1:
                sd = f"{statistics.stdev(window):.4f}"
                if seed is not None:
                    paired = f"{statistics.stdev(map(operator.sub, window, seed)):.4f}"
            out.append(
                {
                    "start": label + (" (kept)" if start is kept else ""),
                    "above": None
                    if ranked is None or kept["window_cost"] is None
                    else f"{ranked - kept['window_cost']:+.4f}",
                    "wall": walls[label],
                    "sd": sd,
                    "paired_sd": paired,
                }
            )
        labels = [f"{name}.{x['label']}" for x in screen["starts"]]
        out.append({"start": f"{name}: every start", "wall": sum(walls[x] for x in labels)})
    with (d / "history.csv").open(newline="") as f:
        plain = [float(r["wall_time"]) for r in csv.DictReader(f) if r["controller"] == "flc_tuned"]
    if plain and "flc_tuned" not in screens:
        out.append({"start": "flc_tuned (no screen, history.csv)", "wall": plain[-1]})
    return out


def main():
    s = setup_config()
    saved = {}
    for d in DIRS:
        if not (d / "basins.json").is_file():
            print(f"\n{d}")
            columns = [
                ("controller", "controller"),
                ("heldout", "held-out cost"),
                ("steps", "steps"),
                ("stopped", "stopped by"),
                ("sigma_cm", "deflection's sets σ (cm)"),
                ("centres_cm", "their centres (cm)"),
                ("last_steps", f"training cost, last {LAST_STEPS} steps, minus flc_tuned's"),
            ]
            print(table(tune_rows(d), columns))
            if (d / "screen.json").is_file():
                print()
                print(
                    table(
                        screen_rows(d),
                        [
                            ("start", "screen's start"),
                            ("above", "ranked cost minus the kept start's"),
                            ("wall", "its tuning's wall time (s)"),
                            ("sd", "training cost's s.d., ranked steps"),
                            ("paired_sd", "s.d. of its difference from the seed start's"),
                        ],
                    )
                )
            continue
        run = json.loads((d / "basins.json").read_text())
        for r in run["controllers"]:
            if "raw" in r:
                name = entry_name(d, r["controller"])
                if name in saved:  # two rows that differ only in punctuation, or a folder twice
                    raise SystemExit(f"--params-json: two rows would both be named {name!r}")
                saved[name] = {
                    "type": "fuzzy",
                    "params": params_file.to_json(row_params(s, r["raw"])),
                    "heldout_cost": r["heldout_cost"],
                }
        print(f"\n{d}")
        print(
            table(
                rows_of(s, run),
                [
                    ("controller", "controller"),
                    ("steps", "steps or generations"),
                    ("stopped", "stopped by"),
                    ("start", "start's held-out cost"),
                    ("heldout", "held-out cost"),
                    ("difference", "fresh roads, minus the config's tuned FLC (± s.e.)"),
                    ("sigma_cm", "deflection's middle set σ (cm)"),
                    ("simulations", "hand-off: simulations in all"),
                    ("cma_alone", "CMA-ES alone as low after"),
                ],
            )
        )
    if PARAMS_JSON is not None:
        write_json(PARAMS_JSON, saved)
        print(f"\nwrote {PARAMS_JSON} ({len(saved)} controllers)")


if __name__ == "__main__":
    main()
