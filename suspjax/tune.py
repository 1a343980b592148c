"""``python -m suspjax.tune CONFIG [--out DIR] [--resume]``: tune, evaluate, report.

1. Builds the configured model and controllers (the seeds).
2. Tunes each controller named in ``tuning.tune`` by gradient descent (optax) on a fresh
   batch of ISO 8608 training roads every step (:mod:`suspjax.tuning`), against the
   cost of :mod:`suspjax.cost`, normalised by the seed passive suspension.
3. Scores every controller — seeds and tuned — on the configured scenarios, which the
   tuner never saw (held-out seeds and the thesis's step cases), with the same metrics
   as ``simulate`` plus the cost itself.
4. Writes into DIR: ``metrics.json``, ``params.json``, ``history.csv``, figures
   (``*.png``), ``report.md``, ``controller.fis`` and ``controller.fcl`` (the tuned fuzzy
   controller), ``config.json``, ``run.json`` (package versions, platform, seeds and the
   config: :mod:`suspjax.provenance`) and ``checkpoints/`` (for ``--resume``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import sys
import time
from pathlib import Path

from suspjax import _cli
from suspjax._cli import EXIT_DIVERGED, enable_dtype, prepare_out_dir, run_main
from suspjax.config import load_config
from suspjax.io import save_figure, write_atomic, write_json
from suspjax.provenance import run_record


def parse_args(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m suspjax.tune",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("config", help="YAML config (see docs/CONFIG.md)")
    parser.add_argument("--out", default=None, help="output folder (default: out/<config name>)")
    parser.add_argument(
        "--resume", action="store_true", help="continue from the checkpoints in DIR/checkpoints"
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    _cli.add_cpu_threads_arg(parser)
    _cli.add_retain_memory_arg(parser)
    return parser.parse_args(argv)


def _history_csv(histories: dict) -> str:
    from suspjax.tuning import HISTORY_FIELDS

    buffer = io.StringIO()
    writer = csv.DictWriter(
        buffer, fieldnames=("controller",) + HISTORY_FIELDS, lineterminator="\n"
    )
    writer.writeheader()
    for name, rows in histories.items():
        for row in rows:
            writer.writerow({"controller": name, **{k: row[k] for k in HISTORY_FIELDS}})
    return buffer.getvalue()


#: The config sections a checkpoint depends on: a resume must not change them (the
#: scenarios are only evaluated, after tuning, and may change).
RESUME_SECTIONS = ("model", "simulation", "controllers", "tuning")


def _first_difference(old, new, path: str):
    """The dotted path of the first place where two JSON trees differ, and both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in list(old) + [k for k in new if k not in old]:
            if old.get(key) != new.get(key):
                return _first_difference(old.get(key), new.get(key), f"{path}.{key}")
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            if a != b:
                return _first_difference(a, b, f"{path}[{i}]")
    return path, old, new


def _check_resumable(cfg: dict, out: Path) -> None:
    """Refuse ``--resume`` with a config whose model, simulation, controllers or tuning
    differ from the run that wrote ``out``'s checkpoints (its ``config.json``): the
    checkpoints would continue another optimisation, or fail to load."""
    import json

    from suspjax.config import ConfigError
    from suspjax.io import _jsonable

    saved = out / "config.json"
    if not saved.exists():
        return
    old = json.loads(saved.read_text())
    new = json.loads(json.dumps(_jsonable(cfg)))
    for section in RESUME_SECTIONS:
        if old.get(section) != new.get(section):
            path, was, now = _first_difference(old.get(section), new.get(section), section)
            raise ConfigError(
                path,
                now,
                f"--resume needs the checkpointed run's value, {was!r} ({saved}); "
                "use it, or run without --resume (or with another --out)",
            )


def run(cfg: dict, out: Path, *, resume: bool = False, stop_after: int | None = None) -> int:
    """The whole tune-evaluate-report job (see the module docstring); returns an exit code."""
    import jax

    from suspjax import robust as robust_lib
    from suspjax.build import BuiltController, build_all, simulation_dtype
    from suspjax.evaluate import evaluate
    from suspjax.parameterise import VEHICLE_RATE_FAMILIES
    from suspjax.report import write_report
    from suspjax.screen import tune_starts
    from suspjax.tune_setup import make_tuning_loss, make_tuning_stacked_loss, tuning_setup
    from suspjax.tuning import tune

    started = time.perf_counter()
    if resume:
        _check_resumable(cfg, out)
    model, vehicle, scenarios, controllers = build_all(cfg)
    by_name = {b.name: b for b in controllers}
    # Every item's tunable and screen starts before anything is written: a screen that does
    # not fit its seed is refused like any other bad value.
    dtype = simulation_dtype(cfg["simulation"])
    prepared = [
        _prepare(i, item, by_name, model, vehicle, dtype)
        for i, item in enumerate(cfg["tuning"]["tune"])
    ]
    # What the run is, first: a run stopped at any point has recorded how to repeat it.
    write_json(out / "config.json", cfg)
    write_json(out / "run.json", run_record(cfg, "suspjax.tune"))
    sim, tcfg = cfg["simulation"], cfg["tuning"]
    train = tcfg["train_roads"]
    # Training roads, cost (normalised by the seed passive suspension) and optimiser, shared
    # with benchmarks/tuning.py (suspjax.tune_setup).
    setup = tuning_setup(cfg, model, vehicle)
    dt, dtype, key = setup.dt, setup.dtype, setup.key
    sample_roads, cost, opt = setup.sample_roads, setup.cost, setup.optimiser

    histories, tuned, tuned_info, screens, screen_histories = {}, [], {}, {}, {}
    ckpt_dir = out / "checkpoints"
    for item, (name, seed, tunable, own, starts) in zip(tcfg["tune"], prepared, strict=True):
        free = tunable.free

        def build_loss(tunable, seed=seed, own=own, robust=item["robust"]):
            if robust:  # a fresh vehicle per training road (suspjax.robust)
                return robust_lib.make_robust_loss(model, seed.controller, tunable, own, dt, cost)
            # The batched core's loss where it has the model and controller (the same cost
            # and gradient, faster: docs/PERFORMANCE.md), else the per-road one.
            return make_tuning_loss(cfg, model, seed, tunable, own, dt, cost, use_fast=True)

        def build_stacked_loss(tunable, seed=seed, own=own, robust=item["robust"]):
            # a screen's starts in one program where the batched core has the controller
            # (a robust loss's drawn vehicles: one start after another)
            if robust:
                return None
            return make_tuning_stacked_loss(cfg, model, seed, tunable, own, dt, cost)

        if item["robust"]:
            dist = robust_lib.VehicleDistribution.from_config(tcfg["vehicle_distribution"])
            sampler = robust_lib.vehicle_sampler(sample_roads, dist, own, train["batch"])
        else:
            sampler = sample_roads
        options = dict(
            # Every tuned controller trains on the same road stream, so that two of them
            # (robust vs nominal, with and without preview) differ only in what they are.
            key=jax.random.fold_in(key, 0),
            vehicle=own,
            out_dir=ckpt_dir,
            checkpoint_every=tcfg["checkpoint_every"],
            resume=resume,
            stop_after=stop_after,
        )
        if starts is None:
            result = tune(tunable, build_loss(tunable), sampler, opt, label=name, **options)
            record = None
        else:
            screen = item["screen"]
            result, record, start_histories = tune_starts(
                tunable,
                starts,
                build_loss,
                sampler,
                opt._replace(steps=screen["steps"] or opt.steps),
                rank_over=screen["rank_over"],
                batch=train["batch"],
                label=name,
                build_stacked_loss=build_stacked_loss,
                **options,
            )
            if result is not None:
                record = {k: screen[k] for k in ("input", "sets", "sigma")} | record
                screens[name] = record
                screen_histories.update(start_histories)
                write_json(out / "screen.json", screens)
                write_atomic(out / "screen.csv", _history_csv(screen_histories))
        if result is None or result.stopped == "stop_after":
            return 130
        histories[name] = result.history
        write_atomic(out / "history.csv", _history_csv(histories))
        tuned_vehicle = (
            result.vehicle if seed.spec["type"] in VEHICLE_RATE_FAMILIES else seed.vehicle
        )
        tuned.append(
            BuiltController(name, seed.controller, result.params, seed.spec, tuned_vehicle)
        )
        tuned_info[name] = {
            "seed": seed.name,
            "family": seed.spec["type"],
            "free": list(free),
            "stopped": result.stopped,
            "steps": len(result.history),
            "robust": item["robust"],
        }
        if record is not None:
            tuned_info[name]["screen"] = record
    tune_time = time.perf_counter() - started

    everyone = controllers + tuned
    evaluation = evaluate(
        model,
        vehicle,
        everyone,
        scenarios,
        dt,
        travel_limit=sim["travel_limit"],
        skip=sim["metrics_skip"],
        cost=cost,
    )
    # Held-out vehicles (tuning.vehicle_distribution.held_out > 0): one more entry per
    # controller in metrics.json, "held_out_vehicles", and a report section.
    metrics_json, extra_sections = robust_lib.held_out_section(
        cfg, model, vehicle, everyone, scenarios, dt, cost, tuned_info, evaluation.metrics
    )
    write_json(out / "metrics.json", metrics_json)
    write_atomic(out / "history.csv", _history_csv(histories))
    write_json(out / "params.json", _params_json(everyone, tuned_info, vehicle))
    report = write_report(
        out,
        cfg=cfg,
        model=model,
        vehicle=vehicle,
        controllers=everyone,
        tuned_info=tuned_info,
        histories=histories,
        evaluation=evaluation,
        cost=cost,
        tune_time=tune_time,
        save_figure=save_figure,
        extra_sections=extra_sections,
    )
    print(report.summary)
    print(f"\nwrote {out}/ (report.md, metrics.json, params.json, history.csv, figures)")
    for div in evaluation.divergences:
        print("diverged: " + div.message(), file=sys.stderr)
    return EXIT_DIVERGED if evaluation.divergences else 0


def _prepare(i: int, item: dict, by_name: dict, model, vehicle, dtype):
    """One ``tuning.tune`` item's tuned name, seed, tunable (raw in ``dtype``), vehicle and
    screen starts (None without a screen); a screen that does not fit the seed is a
    :class:`~suspjax.config.ConfigError` naming its key."""
    import jax
    import jax.numpy as jnp

    from suspjax.config import ConfigError
    from suspjax.parameterise import family_groups, make_tunable
    from suspjax.screen import StartError, narrowed_starts

    seed = by_name[item["controller"]]
    name = item["name"] or f"{seed.name}_tuned"
    free = tuple(item["free"] or family_groups(seed.spec))
    # The seed in the simulation's dtype (a float32 config run where x64 is on, as in a
    # notebook, would otherwise mix float64 seed values into a float32 closed loop).
    seed_params = jax.tree_util.tree_map(
        lambda x: jnp.asarray(x, dtype) if jnp.issubdtype(jnp.result_type(x), jnp.floating) else x,
        seed.params,
    )
    tunable = make_tunable(seed.spec, seed_params, model, free)
    raw0 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), tunable.raw)
    tunable = tunable._replace(raw=raw0)
    # A seed loaded with its own vehicle (params_from: a tuned passive's rates) is tuned
    # from that vehicle, not the configured one.
    own = vehicle if seed.vehicle is None else seed.vehicle
    screen = item["screen"]
    starts = None
    if screen["sigma"] is not None:
        try:
            starts = narrowed_starts(
                tunable,
                seed_params,
                input=screen["input"],
                sets=screen["sets"],
                sigma=screen["sigma"],
            )
        except StartError as err:
            raise ConfigError(
                f"tuning.tune[{i}].screen.{err.key}", screen[err.key], f"{err} ({seed.name!r})"
            ) from None
    return name, seed, tunable, own, starts


def _params_json(controllers, tuned_info, vehicle) -> dict:
    from suspjax import params_file

    out = {}
    for built in controllers:
        entry = {"type": built.spec["type"], "params": params_file.to_json(built.params)}
        if built.name in tuned_info:
            entry.update(tuned_info[built.name])
        if built.vehicle is not None:
            changed = {
                f.name: float(getattr(built.vehicle, f.name))
                for f in dataclasses.fields(built.vehicle)
                if float(getattr(built.vehicle, f.name)) != float(getattr(vehicle, f.name))
            }
            entry["vehicle"] = changed
        out[built.name] = entry
    return out


def main(argv=None) -> int:
    args = parse_args(argv)

    def body() -> int:
        _cli.apply_retain_memory(args.retain_memory)
        _cli.apply_cpu_threads(args.cpu_threads)
        cfg = load_config(args.config)
        enable_dtype(cfg["simulation"]["dtype"])
        out = prepare_out_dir(args.out if args.out else Path("out") / Path(args.config).stem)
        return run(cfg, out, resume=args.resume)

    return run_main(body, args.debug)


if __name__ == "__main__":
    sys.exit(main())
