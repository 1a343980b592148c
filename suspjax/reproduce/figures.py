"""The seed-like figures: the thesis's Figs. 6.2–6.16 and paper 001's Figs. 4–7, plus two
sensitivity figures for the paper's open parameters (ramp length, fuzzy PD scalings)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from suspjax.io import save_figure
from suspjax.reproduce.runs import Run
from suspjax.reproduce.seeds import (
    PAPER_MAIN_SCENARIO,
    PAPER_RAMPS,
    THESIS_FIGURES,
    thesis_figure_file,
)

#: Figure titles: the thesis simulation, and the road case.
SIMULATION_TITLES = {
    "thesis_sim1": "Simulation I: active (two FLCs) vs passive",
    "thesis_sim2": "Simulation II: FLC vs LQR",
    "thesis_sim3": "Simulation III: two FLCs vs one FLC with left-wheel inputs",
    "thesis_sim4": "Simulation IV: two FLCs vs one FLC with right-wheel inputs",
}
CASE_TITLES = {
    "same_bumps": "same bumps on both wheels (two consecutive 5 cm steps)",
    "right_only": "5 cm step on the right wheel only",
    "left_only": "5 cm step on the left wheel only",
}
#: Legend labels by controller name: the thesis figures, and paper 001's (its own wording).
LABELS = {
    "passive": "passive",
    "flc": "two FLCs (thesis)",
    "lqr_thesis": "LQR, Q = 2·I, R = I",
    "lqr_printed": "LQR, printed K",
    "lqr_physical": "LQR, physical weights",
    "flc_single_left": "one FLC, left inputs, drives both",
    "flc_dead_right": "left FLC only (right dead)",
    "flc_single_right": "one FLC, right inputs, drives both",
    "flc_dead_left": "right FLC only (left dead)",
    "fuzzy_pd": "fuzzy PD",
}
PAPER_LABELS = {"passive": "No Control (passive)", "fuzzy_pd": "Fuzzy PD"}
_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _line_styles(names):
    return {n: dict(color=f"C{i % 10}", ls=_STYLES[i % len(_STYLES)]) for i, n in enumerate(names)}


def _overlay(ax, time, by_controller, key, column, styles, labels, *, lw, rows=slice(None)):
    """One line per controller: ``column`` of signal ``key`` over ``rows`` of the run."""
    for name, out in by_controller.items():
        ax.plot(
            time[rows],
            np.asarray(out[key])[rows, column],
            lw=lw,
            label=labels.get(name, name),
            **styles[name],
        )


def _style(ax):
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


def _finish(fig, title: str):
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def thesis_figure(title: str, time, by_controller: dict, *, with_force: bool):
    """Thesis Fig. 6.x: rows road (a, b), sprung-mass displacement (c, d) and velocity (e, f)
    and, for Simulations II–IV, control force (g, h); left column left wheel, right column
    right wheel; controllers overlaid."""
    plt = _plt()
    rows = [
        ("road", "road z_r [m]"),
        ("body_displacement", "sprung mass displ. z_s [m]"),
        ("body_velocity", "sprung mass vel. ż_s [m/s]"),
    ]
    if with_force:
        rows.append(("force", "control force u [N]"))
    letters = "abcdefgh"
    styles = _line_styles(list(by_controller))
    fig, axes = plt.subplots(len(rows), 2, figsize=(10, 2.0 * len(rows) + 0.6), sharex=True)
    first = next(iter(by_controller.values()))
    time = np.asarray(time)
    for i, (key, label) in enumerate(rows):
        for j, corner in enumerate(("left", "right")):
            ax = axes[i, j]
            if key == "road":
                ax.plot(time, np.asarray(first["road"])[:, j], "k", lw=1.2)
            else:
                _overlay(ax, time, by_controller, key, j, styles, LABELS, lw=1.2)
            ax.set_title(f"({letters[2 * i + j]}) {corner} wheel", fontsize=8, loc="left")
            ax.set_ylabel(label, fontsize=8)
            _style(ax)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    axes[1, 1].legend(fontsize=7, loc="best")
    return _finish(fig, title)


def paper_figure(title: str, time, by_controller: dict, force_limit: float = 500.0):
    """Paper 001 Figs. 4–7 in one: body displacement (with the road), body acceleration,
    suspension deflection y2 − y1 = z_s − z_u, control force (with the ±500 N limit)."""
    plt = _plt()
    panels = (
        ("body_displacement", "Fig. 4  body displacement z_s [m]"),
        ("body_acc", "Fig. 5  body acceleration d²z_s/dt² [m/s²]"),
        ("susp_deflection", "Fig. 6  suspension deflection z_s − z_u [m]"),
        ("force", "Fig. 7  control force u [N]"),
    )
    styles = _line_styles(list(by_controller))
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.4), sharex=True)
    time = np.asarray(time)
    first = next(iter(by_controller.values()))
    for ax, (key, label) in zip(axes.flat, panels, strict=True):
        _overlay(ax, time, by_controller, key, 0, styles, PAPER_LABELS, lw=1.2)
        if key == "body_displacement":
            ax.plot(time, np.asarray(first["road"])[:, 0], "k:", lw=1.0, label="road")
        if key == "force":
            for sign in (1, -1):
                ax.axhline(sign * force_limit, color="0.5", lw=0.8, ls="--")
        ax.set_title(label, fontsize=9, loc="left")
        _style(ax)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="lower right")
    return _finish(fig, title)


def ramp_figure(time, samples: dict, scenarios: list[str], title: str):
    """Columns: ramp lengths; rows: body displacement, body acceleration, force."""
    plt = _plt()
    rows = (
        ("body_displacement", "z_s [m]"),
        ("body_acc", "z̈_s [m/s²]"),
        ("force", "u [N]"),
    )
    fig, axes = plt.subplots(3, len(scenarios), figsize=(4.0 * len(scenarios), 6.4), sharex=True)
    time = np.asarray(time)
    window = (time >= 0.8) & (time <= 3.5)
    for j, scenario in enumerate(scenarios):
        by_controller = samples[scenario]
        styles = _line_styles(list(by_controller))
        first = next(iter(by_controller.values()))
        for i, (key, label) in enumerate(rows):
            ax = axes[i, j]
            _overlay(ax, time, by_controller, key, 0, styles, PAPER_LABELS, lw=1.1, rows=window)
            if key == "body_displacement":
                ax.plot(time[window], np.asarray(first["road"])[window, 0], "k:", lw=0.9)
            ax.set_ylabel(label, fontsize=8)
            _style(ax)
        axes[0, j].set_title(scenario.replace("obstacle_", ""), fontsize=9)
        axes[-1, j].set_xlabel("t [s]", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="lower right")
    return _finish(fig, title)


def scalings_figure(time, by_controller: dict, title: str):
    """Body displacement and force of the fuzzy PD's parameter variants."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    time = np.asarray(time)
    window = (time >= 0.8) & (time <= 3.5)
    styles = _line_styles(list(by_controller))
    panels = (("body_displacement", "body displacement z_s [m]"), ("force", "force u [N]"))
    for ax, (key, label) in zip(axes, panels, strict=True):
        _overlay(ax, time, by_controller, key, 0, styles, {}, lw=1.0, rows=window)
        if key == "force":
            ax.set_ylim(-700, 700)  # the unclipped variant leaves the axis (its peak: the JSON)
            ax.set_title("axis cut at ±700 N", fontsize=8, loc="left")
        ax.set_xlabel("t [s]", fontsize=8)
        ax.set_ylabel(label, fontsize=8)
        _style(ax)
    axes[0].legend(fontsize=6, loc="lower right", ncol=2)
    return _finish(fig, title)


def write_figures(runs: dict[str, Run], out: Path, dpi: int = 100) -> list[str]:
    """Every seed-like figure that the runs allow; returns the file names."""
    plt = _plt()
    written = []

    def save(fig, name):
        save_figure(fig, out / name, dpi=dpi)
        plt.close(fig)
        written.append(name)

    for stem, numbers in THESIS_FIGURES.items():
        if stem not in runs:
            continue
        ev = runs[stem].evaluation
        for scenario, number in numbers.items():
            if not ev.samples.get(scenario):
                continue
            title = (
                f"Thesis Fig. 6.{number} — {SIMULATION_TITLES[stem]}: {CASE_TITLES[scenario]} "
                f"(suspjax, {stem}.yaml)"
            )
            fig = thesis_figure(
                title, ev.time, ev.samples[scenario], with_force=stem != "thesis_sim1"
            )
            save(fig, thesis_figure_file(stem, scenario))
    if "paper001" in runs:
        ev = runs["paper001"].evaluation
        if ev.samples.get(PAPER_MAIN_SCENARIO):
            fig = paper_figure(
                "Paper 001 Figs. 4–7 — passive vs fuzzy PD over the obstacle (h = 0.035 m at "
                "t = 1 s, 72 km/h, 0.5 m ramp; suspjax, paper001.yaml)",
                ev.time,
                ev.samples[PAPER_MAIN_SCENARIO],
            )
            save(fig, "paper001_fig4-7_obstacle.png")
        ramps = [s for s in PAPER_RAMPS if ev.samples.get(s)]
        fig = ramp_figure(
            ev.time,
            ev.samples,
            ramps,
            "Paper 001: dependence on the ramp length the paper does not give (paper001.yaml)",
        )
        save(fig, "paper001_ramp_length.png")
    if "paper001_scalings" in runs:
        ev = runs["paper001_scalings"].evaluation
        fig = scalings_figure(
            ev.time,
            ev.samples[PAPER_MAIN_SCENARIO],
            "Paper 001: fuzzy PD scalings and gain ranges the paper does not give "
            "(0.5 m ramp; paper001_scalings.yaml)",
        )
        save(fig, "paper001_scalings.png")
    return written
