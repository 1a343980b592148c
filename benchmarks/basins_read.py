"""Read basins.py's runs (nothing simulated): every row's end, the deflection input's middle
membership set in metres, and for a hand-off its simulations against CMA-ES alone.

For each ``DIR/basins.json`` prints one table. The set's σ in metres of suspension
deflection is its width over the deflection's input scaling (suspjax.parameterise's
``to_params`` of the row's ``raw``; the widths act on the scaled input). A hand-off's
simulations are CMA-ES's before it plus the config's training batch × the tuner's steps;
"CMA-ES alone" is where CMA-ES's own mean first scored as low on the held-out roads
(``–``: not within its budget). docs/PERFORMANCE.md's run 35 reads these tables.

    python benchmarks/basins_read.py DIR [DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from _common import first_reaching, setup  # noqa: I001

# before JAX (benchmarks/tuning.py sets it up too, from sys.argv, which holds folders here)
setup([a for a in sys.argv[1:] if a in ("-h", "--help")], doc=__doc__, options={})
DIRS = [Path(a) for a in sys.argv[1:]]
if not DIRS or not all((d / "basins.json").is_file() for d in DIRS):
    raise SystemExit(f"give folders that hold basins.json (basins.py's runs); got {sys.argv[1:]}")

import jax.numpy as jnp  # noqa: E402
from _common import table  # noqa: E402
from tuning import setup_config  # noqa: E402


def middle_sigma_m(s, raw_json) -> float:
    """σ of the deflection input's middle set, in metres of deflection, for a row's ``raw``."""
    raw = {
        k: tuple(jnp.asarray(x, v[0].dtype) for x in raw_json[k])
        if isinstance(v, tuple)
        else jnp.asarray(raw_json[k], v.dtype)
        for k, v in s["tunable"].raw.items()
    }
    params = s["tunable"].to_params(raw, s["vehicle"])[1]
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


def main():
    s = setup_config()
    for d in DIRS:
        run = json.loads((d / "basins.json").read_text())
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


if __name__ == "__main__":
    main()
