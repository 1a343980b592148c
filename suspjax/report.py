"""``report.md`` and its figures for a tuning run: every number comes from ``metrics.json``."""

from __future__ import annotations

import platform
from importlib import metadata
from pathlib import Path
from typing import NamedTuple

import numpy as np

from suspjax import plots
from suspjax.controllers.preview import base_params

#: Metrics shown in the report's tables (base names; per-corner ones are averaged).
REPORT_METRICS = (
    ("cost", "cost [-]"),
    ("rms_body_acc_wk", "Wk RMS acc [m/s²]"),
    ("peak_body_acc", "peak acc [m/s²]"),
    ("rms_tire_load_ratio", "RMS tire load ratio [-]"),
    ("max_susp_travel", "max travel [m]"),
    ("rms_force", "RMS force [N]"),
    ("settling_time", "settling [s]"),
)


class Report(NamedTuple):
    path: Path
    summary: str


def corner_mean(row: dict, base: str, corners) -> float | None:
    """Mean of ``base_<corner>`` over the corners present in ``row`` (or ``base`` itself)."""
    if base in row:
        return row[base]
    values = [row[f"{base}_{c}"] for c in corners if f"{base}_{c}" in row]
    return float(np.mean(values)) if values else None


def _versions() -> str:
    names = ("suspjax", "jax", "jaxlib", "optax", "numpy")
    parts = []
    for n in names:
        try:
            parts.append(f"{n} {metadata.version(n)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(parts) + f"; Python {platform.python_version()} on {platform.machine()}"


def _table(metrics: dict, scenario: str, corners) -> list[str]:
    head = "| controller | " + " | ".join(label for _, label in REPORT_METRICS) + " |"
    lines = [head, "|---" * (len(REPORT_METRICS) + 1) + "|"]
    for name, per in metrics.items():
        row = per[scenario]
        if row.get("diverged"):
            lines.append(f"| {name} | diverged at t = {row['divergence_time']:.3f} s |")
            continue
        cells = []
        for base, _ in REPORT_METRICS:
            value = corner_mean(row, base, corners)
            cells.append("–" if value is None else f"{value:.4g}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _fuzzy_figures(out, controllers, tuned_info, save_figure) -> list[str]:
    import jax.numpy as jnp

    from suspjax.controllers import fuzzy

    lines = []
    by_name = {c.name: c for c in controllers}
    for name, info in tuned_info.items():
        if info["family"] != "fuzzy":
            continue
        seed, tuned = by_name[info["seed"]], by_name[name]
        # A preview-wrapped FLC: its fuzzy part (the preview gains are in params.json).
        seed = seed._replace(params=base_params(seed.params))
        tuned = tuned._replace(params=base_params(tuned.params))
        inputs = list(seed.spec["inputs"])
        fig = plots.membership_figure(
            seed.params, tuned.params, inputs, f"Membership functions of {name}"
        )
        save_figure(fig, out / f"memberships_{name}.png")
        lines.append(f"![membership functions](memberships_{name}.png)")
        if len(inputs) == 2:
            sign = -1.0  # thesis convention: u = −G·y
            p0 = seed.params
            spans = [
                np.asarray(c) / float(np.asarray(p0.input_scaling)[i])
                for i, c in enumerate(p0.centres)
            ]
            xs = np.linspace(spans[0].min(), spans[0].max(), 81)
            ys = np.linspace(spans[1].min(), spans[1].max(), 81)
            grid = np.stack(np.meshgrid(xs, ys), axis=-1)
            surfaces = {}
            for label, params in (("seed", seed.params), ("tuned", tuned.params)):
                y = fuzzy.fuzzy_inference(params, jnp.asarray(grid))
                surfaces[f"{label}: {info['seed'] if label == 'seed' else name}"] = (
                    sign * float(params.output_gain) * np.asarray(y)
                )
            fig = plots.surface_figure(
                surfaces,
                xs,
                ys,
                inputs[0],
                inputs[1],
                "Control surface u(input 1, input 2), SPEC sign",
            )
            save_figure(fig, out / f"surface_{name}.png")
            lines.append(f"![control surface](surface_{name}.png)")
    return lines


def _screen_lines(name: str, screen: dict) -> list[str]:
    """The report's account of one screen of starts (suspjax.screen, screen.json)."""
    lo, hi = screen["window"]
    lines = [
        f"{name} is the best of a screen of {len(screen['starts'])} starts "
        f"(`tuning.tune[].screen`): the seed, and the seed with each combination of "
        f"{screen['sets']} of "
        f"input {screen['input']}'s membership sets at σ = {screen['sigma']:g}, each tuned "
        f"for {screen['steps']} steps (or until it stopped) on the same training roads "
        f"({screen['simulations']} training simulations in all), ranked by the mean training "
        f"cost over steps {lo}–{hi - 1} (the table above and history.csv show the kept "
        "start's steps alone; every start's history is in screen.csv). A start with a "
        "non-finite cost in those steps, or one that stopped before their end, ranks last "
        "(–).",
        "",
        "| start | narrowed sets | mean training cost, ranked steps | last step's cost | steps |",
        "|---|---|---|---|---|",
    ]
    for start in screen["starts"]:
        mark = " (kept)" if start["label"] == screen["winner"] else ""
        sets = ", ".join(str(j) for j in start["narrowed"]) or "none (the seed)"
        ranked, final = (
            "–" if v is None else f"{v:.4f}" for v in (start["window_cost"], start["final_cost"])
        )
        steps = f"{start['steps']}" + (
            "" if start["stopped"] == "steps" else f" ({start['stopped']})"
        )
        lines.append(f"| {start['label']}{mark} | {sets} | {ranked} | {final} | {steps} |")
    return lines


def _export(out, controllers, tuned_info) -> list[str]:
    from suspjax.export import write_fcl, write_fis

    by_name = {c.name: c for c in controllers}
    fuzzy_tuned = [n for n, i in tuned_info.items() if i["family"] == "fuzzy"]
    seeds = [c.name for c in controllers if c.spec["type"] == "fuzzy"]
    chosen = (fuzzy_tuned or seeds or [None])[0]
    if chosen is None:
        return ["No fuzzy controller is configured, so nothing was exported."]
    built = by_name[chosen]
    names = tuple(built.spec["inputs"])
    fuzzy_params = base_params(built.params)
    write_fis(out / "controller.fis", fuzzy_params, name=chosen, input_names=names)
    write_fcl(out / "controller.fcl", fuzzy_params, name=chosen, input_names=names)
    return [
        f"`controller.fis` (MATLAB) and `controller.fcl` (IEC 61131-7, fuzzylite dialect) hold "
        f"**{chosen}**. Their output is the thesis-convention force G·y (N, positive pushes the "
        "body *down*); suspjax applies u = −G·y. Input scaling and gain are folded into the "
        "membership functions and output constants, so the files compute the same function.",
    ] + (
        []
        if fuzzy_params is built.params
        else [
            "",
            f"**{chosen}** also has a road-preview term (gains in `params.json`); the files "
            "hold its fuzzy part only.",
        ]
    )


def write_report(
    out: Path,
    *,
    cfg,
    model,
    vehicle,
    controllers,
    tuned_info,
    histories,
    evaluation,
    cost,
    tune_time: float,
    save_figure,
    extra_sections: list[str] | tuple[str, ...] = (),
) -> Report:
    """Write figures and ``report.md`` into ``out``; return its path and a console summary.

    ``extra_sections`` (Markdown lines) go before the exported controller, e.g. the
    held-out vehicles of :mod:`suspjax.robust`.
    """
    del vehicle
    corners = model.corner_names
    metrics = evaluation.metrics
    scenarios = list(next(iter(metrics.values())))
    lines = [
        f"# suspjax tuning report — {model.name}",
        "",
        "Generated by `python -m suspjax.tune`; every number below is read from "
        "`metrics.json` in this folder.",
        "",
        f"- Versions: {_versions()}",
        f"- Tuning seed {cfg['tuning']['seed']}; wall time for tuning "
        f"{tune_time:.1f} s (including compilation).",
        f"- Training roads: ISO 8608 class {cfg['tuning']['train_roads']['road_class']} at "
        f"{cfg['tuning']['train_roads']['speed']:g} m/s, {cfg['tuning']['train_roads']['batch']} "
        f"roads of {cfg['tuning']['train_roads']['duration']:g} s, a fresh batch every step.",
        "- Evaluation: the scenarios below, which the tuner never saw (random scenarios use "
        "their own seeds; the steps are the thesis's cases).",
        f"- Cost = ride + handling + travel + effort terms, each normalised by the seed passive "
        f"suspension on a reference batch (ride ref {cost.references.ride:.4g} m/s², handling "
        f"ref {cost.references.handling:.4g}, travel ref {cost.references.travel:.4g} m, force "
        f"scale {cost.references.force_scale:g} N), plus squared-hinge penalties. A passive "
        f"seed scores about {cost.weights.ride + cost.weights.handling + cost.weights.travel:g} "
        "on training-like roads.",
        "",
        "## What was tuned",
        "",
    ]
    if tuned_info:
        lines += [
            "| tuned controller | from | family | free parameters | steps | stopped by |",
            "|---|---|---|---|---|---|",
        ]
        for name, info in tuned_info.items():
            lines.append(
                f"| {name} | {info['seed']} | {info['family']} | "
                f"{', '.join(info['free'])} | {info['steps']} | {info['stopped']} |"
            )
        for name, info in tuned_info.items():
            if info.get("screen"):
                lines += ["", *_screen_lines(name, info["screen"])]
        fig = plots.cost_history_figure(histories)
        save_figure(fig, out / "cost_history.png")
        lines += ["", "![cost history](cost_history.png)", ""]
    else:
        lines += ["Nothing (tuning.tune is empty).", ""]

    lines += ["## Held-out results", ""]
    for scenario in scenarios:
        lines += [f"### {scenario}", "", *_table(metrics, scenario, corners), ""]
        samples = evaluation.samples.get(scenario, {})
        if samples:
            fig = plots.time_response_figure(scenario, evaluation.time, samples, corners)
            save_figure(fig, out / f"{scenario}.png")
            lines += [f"![{scenario}]({scenario}.png)", ""]

    random_scenarios = [s["name"] for s in cfg["scenarios"] if s["road"]["type"] == "iso8608"]
    target = (random_scenarios or scenarios)[0]
    points = {}
    for name, per in metrics.items():
        row = per[target]
        if not row.get("diverged"):
            points[name] = (
                corner_mean(row, "rms_body_acc_wk", corners),
                corner_mean(row, "rms_tire_load_ratio", corners),
            )
    if points:
        save_figure(plots.ride_handling_figure(points, target), out / "ride_handling.png")
        lines += ["## Ride vs handling", "", "![ride vs handling](ride_handling.png)", ""]

    fuzzy_lines = _fuzzy_figures(out, controllers, tuned_info, save_figure)
    if fuzzy_lines:
        lines += ["## Inside the tuned fuzzy controller", "", *fuzzy_lines, ""]
    lines += list(extra_sections)
    lines += ["## Exported controller", "", *_export(out, controllers, tuned_info), ""]

    summary_lines = [f"held-out cost on {target}:"]
    for name, per in metrics.items():
        row = per[target]
        value = "diverged" if row.get("diverged") else f"{row.get('cost', float('nan')):.4f}"
        summary_lines.append(f"  {name:<24} {value}")
    path = out / "report.md"
    from suspjax.io import write_atomic

    write_atomic(path, "\n".join(lines) + "\n")
    return Report(path, "\n".join(summary_lines))


__all__ = ["Report", "write_report", "corner_mean"]
