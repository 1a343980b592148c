"""Figures: time responses laid out like the thesis's (controllers overlaid)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # headless by default; notebooks switch backends themselves
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: (output key, y-label) of the rows of a time-response figure.
RESPONSE_ROWS = (
    ("body_displacement", "body displacement z_s [m]"),
    ("body_velocity", "body velocity ż_s [m/s]"),
    ("body_acc", "body acceleration z̈_s [m/s²]"),
    ("susp_deflection", "suspension travel z_s − z_u [m]"),
    ("tire_load", "dynamic tire load [N]"),
    ("force", "actuator force u [N]"),
)


def time_response_figure(title: str, time, outputs_by_controller: dict, corner_names):
    """One figure: rows of signals, one column per corner, a line per controller.

    Args:
        title: figure title (the scenario).
        time: ``(n_steps,)`` s.
        outputs_by_controller: ``name -> outputs dict`` of ONE road (``(n_steps, n_corners)``
            entries, plus ``road`` and, on the front axle, ``roll``).
        corner_names: the model's corner names.
    """
    time = np.asarray(time)
    n_cols = len(corner_names)
    first = next(iter(outputs_by_controller.values()))
    rows = list(RESPONSE_ROWS)
    has_roll = "roll" in first
    n_rows = len(rows) + (1 if has_roll else 0)
    fig, axes = plt.subplots(
        n_rows, n_cols, figsize=(5.5 * n_cols, 1.9 * n_rows), sharex=True, squeeze=False
    )
    for j, corner in enumerate(corner_names):
        for i, (key, label) in enumerate(rows):
            ax = axes[i, j]
            for name, out in outputs_by_controller.items():
                ax.plot(time, np.asarray(out[key])[:, j], label=name, lw=1.1)
            if key == "body_displacement":
                ax.plot(time, np.asarray(first["road"])[:, j], "k:", lw=0.9, label="road")
            ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
        axes[0, j].set_title(f"{corner} corner" if corner else "quarter car", fontsize=10)
    if has_roll:
        # The last row holds the body attitude, one signal per column (the last repeats).
        attitude = [("roll", "roll angle φ [rad]"), ("roll_rate", "roll rate φ̇ [rad/s]")]
        if "pitch" in first:
            attitude += [
                ("pitch", "pitch angle θ [rad] (+ nose up)"),
                ("pitch_rate", "pitch rate θ̇ [rad/s]"),
            ]
        for j in range(n_cols):
            ax = axes[-1, j]
            key, label = attitude[min(j, len(attitude) - 1)]
            for name, out in outputs_by_controller.items():
                ax.plot(time, np.asarray(out[key]), label=name, lw=1.1)
            ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def cost_history_figure(histories: dict):
    """Training cost (raw and smoothed) against step, one line pair per tuned controller."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, rows in histories.items():
        steps = [r["step"] for r in rows]
        line = ax.plot(steps, [r["cost"] for r in rows], alpha=0.35, lw=0.9)[0]
        ax.plot(
            steps,
            [r["smoothed_cost"] for r in rows],
            color=line.get_color(),
            lw=1.8,
            label=f"{name} (smoothed)",
        )
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("training cost [-] (passive seed = ride + handling + travel weights)")
    ax.set_title("Tuning cost history (the training batch of each step)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def membership_figure(before, after, input_labels, title: str):
    """Gaussian membership functions of each input, seed (dashed) and tuned (solid)."""
    k = len(before.centres)
    fig, axes = plt.subplots(1, k, figsize=(5.5 * k, 3.4), squeeze=False)
    for i in range(k):
        ax = axes[0, i]
        c0, c1 = np.asarray(before.centres[i]), np.asarray(after.centres[i])
        s0 = float(np.asarray(before.input_scaling)[i])
        s1 = float(np.asarray(after.input_scaling)[i])
        # Plot over the raw (physical) input: a set at scaled centre c sits at c / s.
        lo = min(c0.min() / s0, c1.min() / s1)
        hi = max(c0.max() / s0, c1.max() / s1)
        x = np.linspace(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), 400)
        for params, style, scale in ((before, "--", s0), (after, "-", s1)):
            centres, widths = np.asarray(params.centres[i]), np.asarray(params.widths[i])
            for j, (c, w) in enumerate(zip(centres, widths, strict=True)):
                mu = np.exp(-((x * scale - c) ** 2) / (2 * w**2))
                ax.plot(x, mu, style, color=f"C{j}", lw=1.3 if style == "-" else 0.9)
        ax.set_xlabel(input_labels[i])
        ax.set_ylabel("membership μ [-]")
        ax.grid(alpha=0.3)
        ax.set_title("seed (dashed) vs tuned (solid)", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def surface_figure(surfaces: dict, x_grid, y_grid, x_label: str, y_label: str, title: str):
    """Control surfaces (force, N, SPEC sign) side by side: ``name -> (ny, nx) array``."""
    n = len(surfaces)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.2), squeeze=False)
    vmax = max(float(np.max(np.abs(s))) for s in surfaces.values()) or 1.0
    for ax, (name, surface) in zip(axes[0], surfaces.items(), strict=True):
        mesh = ax.pcolormesh(
            x_grid, y_grid, surface, cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="auto"
        )
        ax.contour(x_grid, y_grid, surface, levels=9, colors="k", linewidths=0.4)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        ax.set_title(name, fontsize=10)
        fig.colorbar(mesh, ax=ax, label="actuator force u [N] (+ pushes body up)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def ride_handling_figure(points: dict, scenario: str):
    """Ride (Wk RMS body acceleration) vs handling (RMS dynamic tire load ratio) scatter."""
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    # A tuned controller shares its seed's colour and is drawn as a star.
    bases = list(dict.fromkeys(name.removesuffix("_tuned") for name in points))
    cmap = plt.get_cmap("tab20" if len(bases) > 10 else "tab10")
    for name, (ride, handling) in points.items():
        tuned = name.endswith("_tuned")
        colour = cmap(bases.index(name.removesuffix("_tuned")) % cmap.N)
        ax.scatter(
            ride,
            handling,
            s=140 if tuned else 45,
            marker="*" if tuned else "o",
            color=colour,
            edgecolor="k" if tuned else "none",
            label=name,
            zorder=3,
        )
    ax.set_xlabel("ride: Wk-weighted RMS body acceleration [m/s²] (lower is better)")
    ax.set_ylabel("handling: RMS dynamic tire load / static load [-]")
    ax.set_title(f"Ride vs handling on held-out roads ({scenario})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
