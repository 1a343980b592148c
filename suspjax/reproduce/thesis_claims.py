"""The thesis's claims about its FLC against passive and LQR (Simulations I–II, T1–T7)."""

from __future__ import annotations

from suspjax.reproduce.checks import STEP_COLUMNS, Claim, check, faster
from suspjax.reproduce.seeds import CASES, CORNERS, thesis_figure_file


def thesis_claims() -> list[Claim]:
    """T1–T7: the FLC against passive (Simulation I) and against LQR (Simulation II)."""
    return [
        Claim(
            "T1",
            "thesis",
            "§6.2 Simulation I (i), Fig. 6.2",
            "The figure clearly shows that a car with active suspension system with the "
            "proposed system responds very quickly and gets the system to settle quickly. The "
            "passive car suspension system has very slow and poor response compared to the "
            "active suspension system proposed in the research.",
            "`thesis_sim1`, `same_bumps`: two consecutive 5 cm steps on both wheels (0.5 s and "
            "2.5 s); two thesis FLCs vs passive.",
            (thesis_figure_file("thesis_sim1", "same_bumps"),),
            lambda d: (
                faster(d, "thesis_sim1", "same_bumps", "flc", "passive")
                + faster(d, "thesis_sim1", "same_bumps", "flc", "passive", key="overshoot")
            ),
            (("thesis_sim1", ("same_bumps",), ("passive", "flc"), STEP_COLUMNS),),
            lambda d: (
                "Settling time counts from the first step; after the second step the FLC "
                "settles in {thesis_sim1/same_bumps/flc/settling_after_last_step_left} s, "
                "passive in {thesis_sim1/same_bumps/passive/settling_after_last_step_left} s "
                "(left). The price is ride comfort: the FLC's peak body acceleration is "
                "{thesis_sim1/same_bumps/flc/peak_body_acc_left:.1f} m/s² against "
                "{thesis_sim1/same_bumps/passive/peak_body_acc_left:.1f} (claim T3). "
                "The FLC is, near zero, a stiffer and more damped suspension: it adds "
                "{thesis_sim1/_facts/flc/added_stiffness:.0f} N/m and "
                "{thesis_sim1/_facts/flc/added_damping:.0f} N·s/m to the passive "
                "16 812 N/m and 1 000 N·s/m."
            ),
            lambda d: (
                faster(d, "thesis_assumptions", "step_5cm", "flc", "passive")
                + faster(d, "thesis_assumptions", "step_5cm_smooth", "flc", "passive")
                + faster(d, "thesis_assumptions", "step_10cm", "flc", "passive")
                + faster(d, "thesis_sim1", "same_bumps", "flc", "passive", key="settling_time_defl")
            ),
        ),
        Claim(
            "T2",
            "thesis",
            "§6.2 Simulation I (ii), Figs. 6.3–6.4",
            "The figures clearly show that the proposed system responds really nicely to "
            "different road disturbances on both sides of the front wheels. Passive suspension "
            "really shows poor response in compensating for different disturbances of both "
            "sides compared to the proposed active car suspension system using fuzzy logic "
            "controllers.",
            "`thesis_sim1`, `right_only` and `left_only`: a 5 cm step at 0.5 s under one wheel; "
            "two FLCs vs passive. Overshoot is only defined on the stepped side.",
            (
                thesis_figure_file("thesis_sim1", "right_only"),
                thesis_figure_file("thesis_sim1", "left_only"),
            ),
            lambda d: (
                faster(d, "thesis_sim1", "right_only", "flc", "passive")
                + faster(d, "thesis_sim1", "left_only", "flc", "passive")
                + faster(d, "thesis_sim1", "right_only", "flc", "passive", ("right",), "overshoot")
                + faster(d, "thesis_sim1", "left_only", "flc", "passive", ("left",), "overshoot")
            ),
            (("thesis_sim1", ("right_only", "left_only"), ("passive", "flc"), STEP_COLUMNS),),
            lambda d: (
                "On the stepped side the FLC's peak body acceleration is again about twice "
                "passive ({thesis_sim1/right_only/flc/peak_body_acc_right:.1f} "
                "vs {thesis_sim1/right_only/passive/peak_body_acc_right:.1f} m/s²); "
                "the roll angle is hardly changed (RMS roll "
                "{thesis_sim1/right_only/flc/rms_roll:.4f} vs "
                "{thesis_sim1/right_only/passive/rms_roll:.4f} rad): the FLC "
                "acts per corner on relative motion and has no roll information."
            ),
            lambda d: faster(d, "thesis_assumptions", "right_only_smooth", "flc", "passive"),
        ),
        Claim(
            "T3",
            "thesis",
            "§6.1 and §7.1 (ride quality and handling)",
            "[The thesis] proposes a model which can compensate for such disturbances without "
            "compromising much on ride quality and handling. (§6.1) — The simulation results "
            "clearly show that the designed active suspension system can improve the ride "
            "quality and handling by minimizing both the displacement and [garbled] of vehicle "
            "for different road disturbances. (§7.1)",
            "`thesis_sim1`: the step cases and, beyond the thesis, four ISO 8608 class C roads at "
            "72 km/h (`iso_c`, left and right tracks correlated, ρ = 0.5). Ride: RMS and peak "
            "body acceleration, ISO 2631 Wk-weighted RMS; handling: RMS dynamic tire load / "
            "static load; travel: largest suspension deflection (left corner shown).",
            (),
            lambda d: [
                check(
                    d,
                    f"{key} left: flc ≤ passive ({scenario})",
                    ("thesis_sim1", scenario, "flc", f"{key}_left"),
                    "<=",
                    ("thesis_sim1", scenario, "passive", f"{key}_left"),
                )
                for scenario, key in (
                    ("same_bumps", "rms_body_acc"),
                    ("same_bumps", "peak_body_acc"),
                    ("same_bumps", "rms_tire_load_ratio"),
                    ("same_bumps", "max_susp_travel"),
                    ("iso_c", "rms_body_acc_wk"),
                    ("iso_c", "rms_tire_load_ratio"),
                    ("iso_c", "max_susp_travel"),
                )
            ],
            (
                (
                    "thesis_sim1",
                    ("same_bumps", "iso_c"),
                    ("passive", "flc"),
                    (
                        "rms_body_acc",
                        "rms_body_acc_wk",
                        "peak_body_acc",
                        "rms_tire_load_ratio",
                        "max_susp_travel",
                        "rms_force",
                    ),
                ),
            ),
            lambda d: (
                "Displacement, travel and tire load improve; body acceleration — ride comfort — "
                "gets worse, on the steps and on the random roads (Wk RMS "
                "{thesis_sim1/iso_c/flc/rms_body_acc_wk_left} vs "
                "{thesis_sim1/iso_c/passive/rms_body_acc_wk_left} m/s² on class C). "
                "A force that depends only on the suspension deflection and velocity is a "
                "nonlinear spring and damper; the thesis FLC makes the suspension stiffer, which "
                "settles steps faster and transmits more acceleration."
            ),
        ),
        Claim(
            "T4",
            "thesis",
            "§6.3 Simulation II (i), Fig. 6.6",
            "It can be easily seen that linear quadratic regulator method is not as effective as "
            "the proposed fuzzy logic controller method. The control generated by linear "
            "quadratic method is inadequate to decrease the vibrations quickly. The response of "
            "linear quadratic method is much slower compared to the proposed fuzzy logic "
            "controller method.",
            "`thesis_sim2`, `same_bumps`: the FLC vs the thesis's LQR — Q = 2·I₈, R = I₂ solved "
            "on the linear model (`lqr_thesis`) and the printed gain row applied to both "
            "actuators (`lqr_printed`); a sensibly weighted LQR (`lqr_physical`: acceptable RMS "
            "1 m/s², 3 cm travel, 6 mm tire deflection, 1 kN) and passive for reference.",
            (thesis_figure_file("thesis_sim2", "same_bumps"),),
            lambda d: (
                faster(d, "thesis_sim2", "same_bumps", "flc", "lqr_thesis")
                + faster(d, "thesis_sim2", "same_bumps", "flc", "lqr_printed")
            ),
            (
                (
                    "thesis_sim2",
                    ("same_bumps",),
                    ("flc", "lqr_thesis", "lqr_printed", "lqr_physical", "passive"),
                    STEP_COLUMNS,
                ),
            ),
            lambda d: (
                "It holds for the thesis's LQR only because that LQR is passive: with force in "
                "newtons, R = I makes force very expensive against Q = 2·I on metres and m/s, "
                "and the gains are tiny (largest entry "
                "{thesis_sim2/_facts/lqr_thesis/max_abs_gain:.1e}; printed K: "
                "{thesis_sim2/_facts/lqr_printed/max_abs_gain:.3f}), the closed-loop "
                "eigenvalues move by at most "
                "{thesis_sim2/_facts/lqr_thesis/max_eig_shift:.1e} 1/s from "
                "passive, and the peak force on two 5 cm steps is "
                "{thesis_sim2/same_bumps/lqr_thesis/peak_force_left:.1e} N "
                "({thesis_sim2/same_bumps/lqr_printed/peak_force_left:.3f} N printed). "
                "A sensibly weighted LQR on the same case settles as fast as the FLC "
                "({thesis_sim2/same_bumps/lqr_physical/settling_time_left} vs "
                "{thesis_sim2/same_bumps/flc/settling_time_left} s) with "
                "{thesis_sim2/same_bumps/lqr_physical/overshoot_left:.1f} % overshoot "
                "instead of {thesis_sim2/same_bumps/flc/overshoot_left:.1f} %, "
                "{thesis_sim2/same_bumps/lqr_physical/peak_body_acc_left:.1f} m/s² "
                "peak acceleration instead of {thesis_sim2/same_bumps/flc/peak_body_acc_left:.1f} "
                "and {thesis_sim2/same_bumps/lqr_physical/peak_force_left:.0f} N "
                "peak force instead of {thesis_sim2/same_bumps/flc/peak_force_left:.0f} N "
                "(claim T6)."
            ),
        ),
        Claim(
            "T5",
            "thesis",
            "§6.3 Simulation II (ii), Figs. 6.7–6.8",
            "It can be easily seen that linear quadratic regulator method is not as effective as "
            "the proposed fuzzy logic controller method when it come to different road "
            "disturbances on both sides of the vehicle. The control generated by linear "
            "quadratic method is inadequate to decrease the vibrations quickly.",
            "`thesis_sim2`, `right_only` and `left_only`: FLC vs the thesis's LQR (both readings).",
            (
                thesis_figure_file("thesis_sim2", "right_only"),
                thesis_figure_file("thesis_sim2", "left_only"),
            ),
            lambda d: (
                faster(d, "thesis_sim2", "right_only", "flc", "lqr_thesis")
                + faster(d, "thesis_sim2", "left_only", "flc", "lqr_thesis")
                + faster(d, "thesis_sim2", "right_only", "flc", "lqr_printed")
                + faster(d, "thesis_sim2", "left_only", "flc", "lqr_printed")
            ),
            (
                (
                    "thesis_sim2",
                    ("right_only", "left_only"),
                    ("flc", "lqr_thesis", "lqr_printed", "lqr_physical", "passive"),
                    STEP_COLUMNS,
                ),
            ),
            lambda d: (
                "Again because the thesis's LQR is the passive suspension (identical numbers to "
                "three digits). The sensibly weighted LQR settles the one-sided steps faster "
                "than the FLC (right only: "
                "{thesis_sim2/right_only/lqr_physical/settling_time_left} / "
                "{thesis_sim2/right_only/lqr_physical/settling_time_right} s vs "
                "{thesis_sim2/right_only/flc/settling_time_left} / "
                "{thesis_sim2/right_only/flc/settling_time_right} s, left / right)."
            ),
        ),
        Claim(
            "T6",
            "thesis",
            "§6.3 summary and §7.1 (LQR in general)",
            "All the results in this section help in proving that linear quadratic regulator "
            "system is not effective when a vehicle faces different road disturbances on both "
            "sides of the vehicle. (§6.3) — All the results in the last chapter clearly show "
            "that the method of control presented in the paper is better than passive "
            "suspensions, linear quadratic regulators for the front axle of car suspension "
            "system with different road disturbances on both sides of the car as well. (§7.1)",
            "`thesis_sim2`, all three cases: the FLC vs a sensibly weighted LQR "
            "(`lqr_physical`), and `thesis_assumptions`: the thesis's own weights with force "
            "in kN instead of N (Q = 2·I, R = 10⁻⁶·I in SI units, `lqr_thesis_kN`).",
            (),
            lambda d: (
                [
                    c
                    for case in CASES
                    for c in (
                        faster(d, "thesis_sim2", case, "flc", "lqr_physical")
                        + [
                            check(
                                d,
                                f"peak body acc left: flc < lqr_physical ({case})",
                                ("thesis_sim2", case, "flc", "peak_body_acc_left"),
                                "<",
                                ("thesis_sim2", case, "lqr_physical", "peak_body_acc_left"),
                            )
                        ]
                    )
                ]
                + faster(d, "thesis_sim2", "same_bumps", "flc", "lqr_physical", key="overshoot")
            ),
            (
                (
                    "thesis_sim2",
                    CASES,
                    ("flc", "lqr_physical"),
                    STEP_COLUMNS,
                ),
                (
                    "thesis_assumptions",
                    ("step_5cm",),
                    ("flc", "lqr_thesis", "lqr_thesis_kN"),
                    STEP_COLUMNS,
                ),
            ),
            lambda d: (
                "The FLC beats the thesis's LQR, not LQR. The physically weighted LQR is at least "
                "as fast on every case except the double step (where both settle "
                "{thesis_sim2/same_bumps/flc/settling_after_last_step_left} s and "
                "{thesis_sim2/same_bumps/lqr_physical/settling_after_last_step_left} s after "
                "the second step), with a fraction of the overshoot, peak acceleration and "
                "force. Measuring force in kN in the thesis's own weights already gives an "
                "active LQR (5 cm step: settling "
                "{thesis_assumptions/step_5cm/lqr_thesis_kN/settling_time_left} s vs passive "
                "{thesis_assumptions/step_5cm/lqr_thesis/settling_time_left} s, peak force "
                "{thesis_assumptions/step_5cm/lqr_thesis_kN/peak_force_left:.0f} N). "
                "This LQR is the idealised full-state one the thesis uses (it reads the tire "
                "deflection, i.e. the road); the FLC reads only the suspension deflection and "
                "velocity."
            ),
        ),
        Claim(
            "T7",
            "thesis",
            "§6.3 Simulation II (ii), Figs. 6.7–6.8",
            "The linear quadratic method never settles down due to the compensation and "
            "decreases the ride comfort as well as provides poor handling for the car. [...] The "
            "response of linear quadratic method for no bump on the left wheel clearly shows "
            "that the car becomes highly unstable.",
            "`thesis_sim2`, `right_only` and `left_only`, the thesis's LQR; stability from the "
            "closed-loop eigenvalues on the linear model.",
            (thesis_figure_file("thesis_sim2", "right_only"),),
            lambda d: (
                [
                    check(
                        d,
                        f"{ctrl} never settles, {corner} (right_only): settling ≥ run after onset",
                        ("thesis_sim2", "right_only", ctrl, f"settling_time_{corner}"),
                        ">=",
                        ("thesis_sim2", "right_only", ctrl, f"run_after_onset_{corner}"),
                    )
                    for ctrl in ("lqr_thesis", "lqr_printed")
                    for corner in CORNERS
                ]
                + [
                    check(
                        d,
                        f"{ctrl} unstable: largest closed-loop Re λ > 0",
                        ("thesis_sim2", "_facts", ctrl, "max_real_eig"),
                        ">",
                        0.0,
                    )
                    for ctrl in ("lqr_thesis", "lqr_printed")
                ]
            ),
            (
                (
                    "thesis_sim2",
                    ("right_only",),
                    ("lqr_thesis", "lqr_printed", "passive"),
                    ("settling_time", "overshoot", "peak_body_acc", "peak_force"),
                ),
            ),
            lambda d: (
                "Both LQRs settle, like passive, in about "
                "{thesis_sim2/right_only/lqr_thesis/settling_time_right:.1f} s, and "
                "the loop is stable (largest closed-loop real part "
                "{thesis_sim2/_facts/lqr_thesis/max_real_eig:.2f} 1/s; passive "
                "{thesis_sim2/_facts/passive/max_real_eig:.2f} 1/s). An LQR "
                "designed by `care` on a stabilisable model is stable by construction; a "
                '"highly unstable" response points to a wrong sign or wiring in the thesis\'s '
                "Simulink model, which cannot be checked (its figures are lost). The "
                'left-side displacement the thesis calls "triangular" is, here, the '
                "unstepped corner's passive heave-and-roll oscillation, which decays like "
                "passive (figure)."
            ),
        ),
    ]
