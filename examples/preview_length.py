"""Ride vs preview length: tune a skyhook with 0 … 0.4 s of road preview, score held out.

    python examples/preview_length.py [--config configs/preview.yaml] [--out out/preview_length]
                                      [--horizons 0 0.05 0.1 0.2 0.4] [--steps N]

For every horizon this runs the whole ``python -m suspjax.tune`` job on the config's model,
roads, cost and optimiser, with one tuned controller: the config's ``skyhook`` entry with
``preview.horizon`` set to the horizon (0: no preview — the plain tuned skyhook), its sky
damping, passive rates and (for a horizon > 0) the preview gains all free. It prints a
Markdown table of the held-out results (read back from each run's ``metrics.json``): cost
and Wk RMS body acceleration on the random held-out roads, relative to no preview, plus
peak body acceleration on the first step scenario. docs/PREVIEW_ROBUST.md holds the table
this command printed.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _mean(row: dict, base: str) -> float:
    values = [v for k, v in row.items() if k == base or k.startswith(base + "_")]
    return float(np.mean(values))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "preview.yaml"))
    parser.add_argument("--out", default="out/preview_length")
    parser.add_argument("--horizons", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.2, 0.4])
    parser.add_argument("--steps", type=int, default=None, help="optimiser steps (config's)")
    parser.add_argument("--base", default="skyhook", help="the controllers[] entry to extend")
    args = parser.parse_args(argv)

    from suspjax._cli import enable_dtype
    from suspjax.config import load_config, read_yaml
    from suspjax.tune import run

    data = read_yaml(args.config)
    base = next(c for c in data["controllers"] if c["name"] == args.base)
    rows = []
    for horizon in args.horizons:
        cfg = copy.deepcopy(data)
        name = f"{args.base}_h{round(1000 * horizon):03d}ms"
        step = (base.get("preview") or {}).get("step", 0.01)
        spec = {**{k: v for k, v in base.items() if k != "preview"}, "name": name}
        loaded = dict(base.get("params_from") or {})
        if loaded.get("file") and not loaded.get("controller"):
            # renamed here: still load the file's entry of the base's name
            spec["params_from"] = {**loaded, "controller": args.base}
        if horizon > 0:
            spec["preview"] = {"horizon": horizon, "step": step}
        cfg["controllers"] = [{"name": "passive", "type": "passive"}, spec]
        cfg["tuning"]["tune"] = [{"controller": name}]
        if args.steps is not None:
            cfg["tuning"]["optimiser"]["steps"] = args.steps
        cfg = load_config(cfg, base_dir=Path(args.config).parent)  # params_from paths
        enable_dtype(cfg["simulation"]["dtype"])
        out = Path(args.out) / name
        out.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        run(cfg, out)
        wall = time.perf_counter() - started
        metrics = json.loads((out / "metrics.json").read_text())[f"{name}_tuned"]
        scenarios = cfg["scenarios"]
        random = next(s["name"] for s in scenarios if s["road"]["type"] == "iso8608")
        steps = [s["name"] for s in scenarios if s["road"]["type"] != "iso8608"]
        row = metrics[random]
        rows.append(
            {
                "horizon": horizon,
                "points": round(horizon / step) if horizon > 0 else 0,
                "cost": row["cost"],
                "ride": _mean(row, "rms_body_acc_wk"),
                "tire": _mean(row, "rms_tire_load_ratio"),
                "travel": _mean(row, "rms_susp_travel"),
                "peak": _mean(metrics[steps[0]], "peak_body_acc") if steps else float("nan"),
                "wall": wall,
            }
        )
    ref = rows[0]
    print(
        f"| preview [s] | points | held-out cost | Wk RMS acc [m/s²] | ride vs "
        f"{ref['horizon']:g} s | RMS tire load ratio | RMS travel [m] | peak acc on the "
        "step [m/s²] | wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        change = 100 * (r["ride"] / ref["ride"] - 1)
        print(
            f"| {r['horizon']:g} | {r['points']} | {r['cost']:.4f} | {r['ride']:.4f} | "
            f"{change:+.1f} % | {r['tire']:.4f} | {r['travel']:.4f} | {r['peak']:.3f} | "
            f"{r['wall']:.0f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
