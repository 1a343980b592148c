"""What the seed documents show, in suspjax's names: road cases, corners, figure numbers."""

from __future__ import annotations

#: Thesis figures: config -> scenario -> figure number (thesis chapter 6).
THESIS_FIGURES = {
    "thesis_sim1": {"same_bumps": 2, "right_only": 3, "left_only": 4},
    "thesis_sim2": {"same_bumps": 6, "right_only": 7, "left_only": 8},
    "thesis_sim3": {"same_bumps": 10, "right_only": 11, "left_only": 12},
    "thesis_sim4": {"same_bumps": 14, "right_only": 15, "left_only": 16},
}
#: The thesis's three road cases, and the corners of its front axle.
CASES = ("same_bumps", "right_only", "left_only")
CORNERS = ("left", "right")
#: Paper 001's obstacle: the seed-like ramp and the ramp lengths beside it.
PAPER_MAIN_SCENARIO = "obstacle_ramp_0.5m"
PAPER_RAMPS = ("obstacle_ramp_0m", PAPER_MAIN_SCENARIO, "obstacle_ramp_2m")


def thesis_figure_file(config: str, scenario: str) -> str:
    """The file name of the thesis figure that ``config``'s ``scenario`` stands for."""
    return f"thesis_fig6_{THESIS_FIGURES[config][scenario]:02d}_{scenario}.png"
