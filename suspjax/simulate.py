"""``python -m suspjax.simulate CONFIG [--out DIR]``: simulate and score, no tuning.

Runs every configured controller on every configured scenario (one batched call per
controller), prints a table, and writes into DIR:

* ``metrics.json`` — controller -> scenario -> metric -> number (mean over the
  scenario's roads; see ``docs/METRICS.md``); a diverged run is recorded as
  ``{"diverged": true, "divergence_time": t}`` and reported on stderr;
* ``<scenario>.png`` — one time-response figure per scenario, controllers overlaid;
* ``config.json`` — the validated config with every default filled in;
* ``run.json`` — package versions, platform, seeds and the config (:mod:`suspjax.provenance`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from suspjax import _cli
from suspjax._cli import EXIT_DIVERGED, enable_dtype, prepare_out_dir, run_main
from suspjax.config import load_config
from suspjax.io import save_figure, write_json
from suspjax.provenance import run_record

TABLE_COLUMNS = {
    "full_car": (
        "rms_body_acc_wk_front_left",
        "rms_body_acc_wk_rear_left",
        "max_susp_travel_front_left",
        "rms_pitch",
        "rms_roll",
        "peak_force_front_left",
        "settling_time_front_left",
    ),
    "front_axle": (
        "rms_body_acc_wk_left",
        "peak_body_acc_left",
        "max_susp_travel_left",
        "rms_roll",
        "peak_force_left",
        "settling_time_left",
    ),
    "quarter_car": (
        "rms_body_acc_wk",
        "peak_body_acc",
        "max_susp_travel",
        "rms_tire_load_ratio",
        "peak_force",
        "overshoot",
        "settling_time",
    ),
}


def parse_args(argv=None):
    parser = argparse.ArgumentParser(prog="python -m suspjax.simulate", description=__doc__)
    parser.add_argument("config", help="YAML config (see docs/CONFIG.md)")
    parser.add_argument("--out", default=None, help="output folder (default: out/<config name>)")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    _cli.add_cpu_threads_arg(parser)
    _cli.add_retain_memory_arg(parser)
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)

    def body() -> int:
        _cli.apply_retain_memory(args.retain_memory)
        _cli.apply_cpu_threads(args.cpu_threads)
        cfg = load_config(args.config)
        enable_dtype(cfg["simulation"]["dtype"])
        # Imports that touch JAX arrays come after the dtype switch.
        from suspjax.evaluate import evaluate_config, metrics_table
        from suspjax.plots import time_response_figure

        out = prepare_out_dir(args.out if args.out else Path("out") / Path(args.config).stem)
        built = evaluate_config(cfg)
        model, result = built.model, built.evaluation
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "config.json", cfg)
        write_json(out / "run.json", run_record(cfg, "suspjax.simulate"))
        write_json(out / "metrics.json", result.metrics)
        if cfg["figures"]:
            for scenario, by_controller in result.samples.items():
                if by_controller:
                    fig = time_response_figure(
                        scenario, result.time, by_controller, model.corner_names
                    )
                    save_figure(fig, out / f"{scenario}.png")
        print(metrics_table(result.metrics, TABLE_COLUMNS[model.name]))
        print(f"\nwrote {out}/metrics.json" + (" and figures" if cfg["figures"] else ""))
        for div in result.divergences:
            print("diverged: " + div.message(), file=sys.stderr)
        return EXIT_DIVERGED if result.divergences else 0

    return run_main(body, args.debug)


if __name__ == "__main__":
    sys.exit(main())
