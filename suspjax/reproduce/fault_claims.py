"""The thesis's claims about one controller failing (Simulations III–IV, T8–T14).

"One FLC with only left (right) wheel inputs" is read two ways, and every claim is checked
under both: (a) one FLC fed by that wheel drives both actuators (``flc_single_<side>``);
(b) the other wheel's controller is dead (``flc_dead_<other side>``).
"""

from __future__ import annotations

from suspjax.reproduce.checks import (
    ALIKE_PCT,
    STEP_COLUMNS,
    Claim,
    Numbers,
    alike,
    faster,
    field,
    stable,
    value_check,
)
from suspjax.reproduce.seeds import CASES, CORNERS, THESIS_FIGURES, thesis_figure_file

#: (section, config, side whose inputs the single FLC reads, the other side, claim numbers)
_SIMULATIONS = (
    ("§6.4 Simulation III", "thesis_sim3", "left", "right", (8, 9, 10)),
    ("§6.5 Simulation IV", "thesis_sim4", "right", "left", (11, 12, 13)),
)
_FAULTS = ("flc_single_left", "flc_dead_right", "flc_single_right", "flc_dead_left")
_FASTER_QUOTE = (
    "The response clearly shows the system with two fuzzy logic controllers gets the "
    "system to settle system much faster than the system with only one fuzzy logic "
    "controller with only left wheel input. It clearly shows that even if one of the "
    "controller stops performing it doesn't make the car suspension unstable, it just "
    "increases the time taken to suppress the vibrations."
)


def _readings(config: str, side: str, dead: str) -> list[tuple[str, str, str]]:
    """(suffix, controller, the setup's last sentences) of readings a and b."""
    out = []
    for suffix, ctrl, reading in (
        ("a", f"flc_single_{side}", f"one FLC fed with {side}-wheel inputs drives both actuators"),
        ("b", f"flc_dead_{dead}", f"the {dead} controller is dead, the {side} FLC works alone"),
    ):
        tail = f"Reading {suffix}: {reading} (`{ctrl}`)."
        if config == "thesis_sim4":
            tail += (
                " (The thesis's text for Simulation IV repeats Simulation III's wording, "
                '"left wheel input", "right side controller"; it is quoted as printed.)'
            )
        out.append((suffix, ctrl, tail))
    return out


def _same_bumps(claim_id, section, config, side, dead, ctrl, tail) -> Claim:
    """(i): two FLCs settle much faster than one on the same bumps."""

    def note(d: Numbers) -> str:
        return (
            "Largest gap between the two sprung-mass displacements: "
            + field(config, "same_bumps", ctrl, "max_diff_vs_flc_pct_left", fmt=".1f")
            + " % (left), "
            + field(config, "same_bumps", ctrl, "max_diff_vs_flc_pct_right", fmt=".1f")
            + " % (right) of the step height. "
            + (
                "With the same road under both wheels a single FLC fed by one wheel "
                "computes the force the other wheel's FLC would: the two systems are "
                "the same, and neither settles faster."
                if "single" in ctrl
                else "The dead side falls back to the passive spring and damper and "
                "settles more slowly; the suspension stays stable."
            )
        )

    return Claim(
        claim_id,
        "thesis",
        f"{section} (i), Fig. 6.{THESIS_FIGURES[config]['same_bumps']}",
        _FASTER_QUOTE,
        f"`{config}`, `same_bumps`: two FLCs vs one. {tail}",
        (thesis_figure_file(config, "same_bumps"),),
        lambda d: (
            faster(d, config, "same_bumps", "flc", ctrl) + stable(d, config, "same_bumps", ctrl)
        ),
        ((config, ("same_bumps",), ("flc", ctrl, "passive"), STEP_COLUMNS),),
        note,
    )


def _step_unseen(claim_id, section, config, side, dead, ctrl, tail) -> Claim:
    """(ii): the step under the wheel whose inputs the single FLC does not see."""
    blind = f"{dead}_only"
    return Claim(
        claim_id,
        "thesis",
        f"{section} (ii), Fig. 6.{THESIS_FIGURES[config][blind]}",
        _FASTER_QUOTE + " Even, when the right side controller is not working and the bump is "
        "faced only on the right side the suspension is stable but it takes more time "
        "to suppress the vibrations.",
        f"`{config}`, `{blind}`: the step is under the wheel whose inputs the single "
        f"controller does not see. {tail}",
        (thesis_figure_file(config, blind),),
        lambda d: faster(d, config, blind, "flc", ctrl) + stable(d, config, blind, ctrl),
        ((config, (blind,), ("flc", ctrl, "passive"), STEP_COLUMNS),),
        lambda d: (
            f"On the stepped ({dead}) corner it settles in "
            + field(config, blind, ctrl, f"settling_time_{dead}")
            + " s against "
            + field(config, blind, "flc", f"settling_time_{dead}")
            + " s with two FLCs and "
            + field(config, blind, "passive", f"settling_time_{dead}")
            + " s passive."
        ),
    )


def _step_seen(claim_id, section, config, side, dead, ctrl, tail) -> Claim:
    """(ii): the step under the wheel whose inputs the single FLC sees: "hardly any difference"."""
    seen = f"{side}_only"

    def note(d: Numbers) -> str:
        if "single" in ctrl:
            return (
                "Driving both actuators with the stepped wheel's force pushes the "
                f"unstepped ({dead}) corner with up to "
                + field(config, seen, ctrl, f"peak_force_{dead}", fmt=".0f")
                + " N: its peak body acceleration is "
                + field(config, seen, ctrl, f"peak_body_acc_{dead}", fmt=".1f")
                + " m/s² against "
                + field(config, seen, "flc", f"peak_body_acc_{dead}", fmt=".1f")
                + " with two FLCs."
            )
        return (
            f"The unstepped ({dead}) corner moves little either way (its settling "
            "time "
            + field(config, seen, ctrl, f"settling_time_{dead}")
            + " s vs "
            + field(config, seen, "flc", f"settling_time_{dead}")
            + " s counts a 2 % band of a small motion)."
        )

    return Claim(
        claim_id,
        "thesis",
        f"{section} (ii), Fig. 6.{THESIS_FIGURES[config][seen]}",
        "The responses achieved in this case are very similar. Hardly any difference "
        "can be noticed between the responses achieved by both system.",
        f"`{config}`, `{seen}`: the step is under the wheel whose inputs the single "
        f'controller sees. {tail} "Hardly any difference" is read as: the '
        f"sprung-mass displacements differ by at most {ALIKE_PCT:g} % of the step "
        "height on both corners.",
        (thesis_figure_file(config, seen),),
        lambda d: alike(d, config, seen, ctrl),
        ((config, (seen,), ("flc", ctrl, "passive"), STEP_COLUMNS),),
        note,
    )


def _summary_checks(d: Numbers) -> list[dict]:
    checks = []
    for config, ctrls in (("thesis_sim3", _FAULTS[:2]), ("thesis_sim4", _FAULTS[2:])):
        worst = max(
            d.get(config, case, c, f"settling_time_{corner}")
            - d.get(config, case, c, f"run_after_onset_{corner}")
            for case in CASES
            for c in ctrls
            for corner in CORNERS
        )
        checks.append(
            value_check(
                f"{config}: every fault run settles within the run (all cases, corners)",
                worst,
                "<",
                0.0,
                "max over cases, faults, corners of settling time − run after onset",
                "constant",
            )
        )
        for c in ctrls:
            gap = min(
                max(d.get(config, case, c, f"settling_time_{k}") for k in CORNERS)
                - max(d.get(config, case, "flc", f"settling_time_{k}") for k in CORNERS)
                for case in CASES
            )
            checks.append(
                value_check(
                    f"{c}: worst-corner settling time longer than two FLCs' in every case",
                    gap,
                    ">",
                    0.0,
                    f"min over cases of worst-corner settling ({c} − flc)",
                    "constant",
                )
            )
    return checks


#: The summary of §6.4–6.5 and §7.1.
_SUMMARY = Claim(
    "T14",
    "thesis",
    "§6.4–6.5 summaries and §7.1 (one controller failing)",
    "All the three cases in the section prove that the proposed fuzzy logic controllers "
    "system suppresses the vibrations very quickly and performs even when one of the "
    "controller stops performing. (§6.4, §6.5) — Even if one of the controller stops "
    "working it doesn't make the car suspension unstable, it just increases the time to "
    "suppress the vibrations. (§7.1)",
    "`thesis_sim3` and `thesis_sim4`, all cases, both readings of the single controller.",
    (),
    _summary_checks,
    (
        ("thesis_sim3", CASES, ("flc",) + _FAULTS[:2], ("settling_time",)),
        ("thesis_sim4", CASES, _FAULTS[2:], ("settling_time",)),
    ),
    lambda d: (
        'Stable in every case and reading. "Just increases the time" depends on the '
        "reading and the case: with one FLC driving both actuators the same-bumps case "
        "is unchanged; with a dead controller, on the step under the working wheel, "
        "the working corner settles faster than with two FLCs "
        "({thesis_sim3/left_only/flc_dead_right/settling_time_left} vs "
        "{thesis_sim3/left_only/flc/settling_time_left} s), the dead "
        "one more slowly."
    ),
)


def fault_claims() -> list[Claim]:
    """T8–T13, each under readings a and b (T8a, T8b, T9a, ...), then the summary T14."""
    out = []
    for section, config, side, dead, numbers in _SIMULATIONS:
        readings = _readings(config, side, dead)
        for number, make in zip(numbers, (_same_bumps, _step_unseen, _step_seen), strict=True):
            for suffix, ctrl, tail in readings:
                out.append(make(f"T{number}{suffix}", section, config, side, dead, ctrl, tail))
    out.append(_SUMMARY)
    return out
