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
        for j in range(n_cols):
            ax = axes[-1, j]
            if j == 0:
                for name, out in outputs_by_controller.items():
                    ax.plot(time, np.asarray(out["roll"]), label=name, lw=1.1)
                ax.set_ylabel("roll angle φ [rad]", fontsize=8)
                ax.grid(alpha=0.3)
            else:
                for name, out in outputs_by_controller.items():
                    ax.plot(time, np.asarray(out["roll_rate"]), label=name, lw=1.1)
                ax.set_ylabel("roll rate φ̇ [rad/s]", fontsize=8)
                ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
