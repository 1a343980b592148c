"""The report's section on what the seeds leave open, and how the results depend on it."""

from __future__ import annotations

from collections.abc import Callable

from suspjax.reproduce.checks import ALIKE_PCT, FASTER_FACTOR, Numbers
from suspjax.reproduce.paper_claims import HALVED_OR_DOUBLED, SCALINGS_CONFIG
from suspjax.reproduce.seeds import CORNERS, PAPER_MAIN_SCENARIO, PAPER_RAMPS

_TEMPLATE = """
## What the seeds leave open, and how the results depend on it

1. **Step heights and times (thesis).** The road figures are lost. suspjax uses ideal 5 cm
   steps at 0.5 s, the second step of "two consecutive step inputs" at 2.5 s (the same as
   `configs/front_axle.yaml`). The FLC is nonlinear, so size matters a little: on one 5 cm
   step on both wheels it settles in {a_flc5} s (passive {a_pas5}), over a 50 ms ramp in
   {a_flc5s} s (passive {a_pas5s}), on a 10 cm step in {a_flc10} s (passive {a_pas10}).
   T1–T2's relations {a_sens} on these (their sensitivity rows).
2. **"Relative sprung mass displacement" (thesis Figs. 6.x (c, d)).** Read here as the
   corner's sprung-mass displacement z_s from equilibrium (what suspjax's figures plot and
   the settling times measure). Read as the suspension deflection z_s − z_u instead, the
   FLC settles first on the double step too (settling {d_flc} s vs passive {d_pas} s, left).
3. **Table 5.1's (vel NL, defl PL) = PL entry** breaks the table's antisymmetry and is
   probably a typo. The printed table (`flc`) and the antisymmetric one (`flc_antisym`)
   give practically the same responses (`thesis_assumptions`, all four cases, both
   corners): settling times differ by at most {anti_ts} s, overshoots by at most
   {anti_os} percentage points (5 cm step: settling {t_flc} / {t_anti} s, peak force
   {f_flc} / {f_anti} N). The entry's rule sits at (−5 m/s, +2.5 m), far from the small
   deflections and velocities of these roads, so it fires only weakly; no verdict
   depends on it.
4. **The FLC's input and output scalings.** The thesis gives universes in raw units (m,
   m/s) and a gain of 100; taken literally, near zero the FLC is a linear spring-damper
   adding {k_add} N/m and {c_add} N·s/m. This is what makes it settle faster and ride
   harder (T1–T3).
5. **LQR weights and the printed K.** Q = 2·I₈, R = I₂ in SI units make force very
   expensive: the largest gain is {k_lqr} (N/m or N·s/m) and the closed-loop eigenvalues
   are passive's to {shift} 1/s. The
   printed K (largest entry {k_printed}, one row for two actuators) cannot be derived from
   the printed model; it is applied as given, in the thesis's sign, to both actuators, and
   is just as passive. The same Q = 2·I with force in kN (R = 10⁻⁶·I) gives an active LQR
   (T6); physical weights a better one. Verdicts T4–T5 hold for the thesis's LQR because it
   is passive, T6 does not hold.
6. **"One FLC with only left (right) wheel inputs" (Simulations III–IV).** Read two ways:
   (a) one FLC, fed by that wheel, drives both actuators (fault `single_left/right`); (b)
   the other wheel's controller is dead, its actuator gives no force (`dead_right/left`).
   The thesis's statements fit reading (b): under (a) the same-bumps case cannot differ
   from two FLCs (same road, same inputs, same force) and the step under the seen wheel
   pushes the other corner too: "much faster" fails on the same bumps (T8a, T11a) and
   "hardly any difference" on the step under the seen wheel (T10a, T13a).
   Under (b) the stepped corners are alike (largest gap {b_seen} % of h) but the
   unstepped corner's small motion differs by up to {b_other} % of h (T10b, T13b).
7. **"Much faster", "hardly any difference", "smoothly".** Read as: settling time at
   least {faster_pct} % shorter; traces within {alike} % of the step height; overshoot
   inside the 2 % band. The tables give the numbers for any other threshold.
8. **The obstacle's ramp (paper 001).** Its shape and length are not given: a raised
   cosine over 0.5 m (25 ms at 20 m/s) by default, and 0 m and 2 m beside it
   (`paper001_ramp_length.png`). Passive overshoots by {p0} / {p05} / {p2} % (0 / 0.5 / 2 m);
   the fuzzy PD by {f0} / {f05} / {f2} %: the "no overshoot" result needs a short ramp.
9. **Fuzzy PD scalings and gain ranges (paper 001).** Not given: suspjax's defaults
   (docs/CONTROLLERS.md; PSF = 1/h, DSF = 1 s/m, K_P in [0, 12 000] N/m, K_D in
   [2 000, 6 000] N·s/m). Halving or doubling PSF or DSF keeps the overshoot below
   {var_max} %; the low K_D range [1 000, 3 000] overshoots by {kd_low} %
   (`paper001_scalings.png`). The ±500 N saturation is part of the result: without it the
   overshoot is {nolimit} %.
10. **The paper's e and de/dt.** e = z_r − z_s needs the road (full-state, as in the paper's
    simulation); de/dt is the backward difference over dt = 1 ms (a digital PD).
11. **Models.** Thesis: the nonlinear (sin/cos) front axle with the §6 parameters,
    J = 531 kg·m² and c = 1 000 N·s/m (the text's units are garbled), no tire lift-off,
    ideal actuators. Paper: the quarter car of Table 1, ideal actuator clipped at ±500 N.
    Both by RK4 at dt = 1 ms with the control held over each step, float64.
"""


def _or_dash(compute: Callable[[], str]) -> str:
    """``compute()``, or a dash where a config of a partial run is missing."""
    try:
        return compute()
    except KeyError:
        return "–"


def _numbers(configs: dict, claims: list[dict]) -> dict:
    """The template's fields, formatted (``–`` where a partial run lacks them)."""
    d = Numbers(configs)
    a = "thesis_assumptions"
    values = {}
    sens = [c for claim in claims if claim["id"] in ("T1", "T2") for c in claim["sensitivity"]]
    values["a_sens"] = "all hold" if sens and all(c["holds"] for c in sens) else "do not all hold"
    values["faster_pct"] = f"{100 * (1 - FASTER_FACTOR):.0f}"
    values["alike"] = f"{ALIKE_PCT:g}"

    def antisym_gap(key: str) -> float:
        """Largest |flc − flc_antisym| of ``key`` over the assumption cases and corners."""
        metrics = configs[a]["metrics"]["flc"]
        return max(
            abs(d.get(a, sc, "flc", f"{key}_{k}") - d.get(a, sc, "flc_antisym", f"{key}_{k}"))
            for sc in configs[a]["scenarios"]
            for k in CORNERS
            if f"{key}_{k}" in metrics[sc]
        )

    def dead_gap(stepped: bool) -> float:
        """Largest gap to two FLCs of a dead-controller run, on the stepped or the other corner."""
        refs = (
            ("thesis_sim3", "left_only", "flc_dead_right", "left", "right"),
            ("thesis_sim4", "right_only", "flc_dead_left", "right", "left"),
        )
        return max(
            d.get(config, case, ctrl, f"max_diff_vs_flc_pct_{on if stepped else off}")
            for config, case, ctrl, on, off in refs
        )

    values["anti_ts"] = _or_dash(lambda: f"{antisym_gap('settling_time'):.3f}")
    values["anti_os"] = _or_dash(lambda: f"{antisym_gap('overshoot'):.2f}")
    values["b_seen"] = _or_dash(lambda: f"{dead_gap(True):.1f}")
    values["b_other"] = _or_dash(lambda: f"{dead_gap(False):.1f}")
    values["var_max"] = _or_dash(
        lambda: format(
            max(
                d.get(SCALINGS_CONFIG, PAPER_MAIN_SCENARIO, v, "overshoot")
                for v in HALVED_OR_DOUBLED
            ),
            ".1f",
        )
    )

    def put(name, *ref, fmt=".2f"):
        values[name] = _or_dash(lambda: format(d.get(*ref), fmt))

    put("a_flc5", a, "step_5cm", "flc", "settling_time_left")
    put("a_pas5", a, "step_5cm", "passive", "settling_time_left")
    put("a_flc5s", a, "step_5cm_smooth", "flc", "settling_time_left")
    put("a_pas5s", a, "step_5cm_smooth", "passive", "settling_time_left")
    put("a_flc10", a, "step_10cm", "flc", "settling_time_left")
    put("a_pas10", a, "step_10cm", "passive", "settling_time_left")
    put("d_flc", "thesis_sim1", "same_bumps", "flc", "settling_time_defl_left")
    put("d_pas", "thesis_sim1", "same_bumps", "passive", "settling_time_defl_left")
    put("t_flc", a, "step_5cm", "flc", "settling_time_left", fmt=".3f")
    put("t_anti", a, "step_5cm", "flc_antisym", "settling_time_left", fmt=".3f")
    put("f_flc", a, "step_5cm", "flc", "peak_force_left", fmt=".0f")
    put("f_anti", a, "step_5cm", "flc_antisym", "peak_force_left", fmt=".0f")
    put("k_add", "thesis_sim1", "_facts", "flc", "added_stiffness", fmt=".0f")
    put("c_add", "thesis_sim1", "_facts", "flc", "added_damping", fmt=".0f")
    put("k_lqr", "thesis_sim2", "_facts", "lqr_thesis", "max_abs_gain", fmt=".1e")
    put("shift", "thesis_sim2", "_facts", "lqr_thesis", "max_eig_shift", fmt=".1e")
    put("k_printed", "thesis_sim2", "_facts", "lqr_printed", "max_abs_gain", fmt=".4f")
    for tag, s in zip(("0", "05", "2"), PAPER_RAMPS, strict=True):
        put(f"p{tag}", "paper001", s, "passive", "overshoot", fmt=".1f")
        put(f"f{tag}", "paper001", s, "fuzzy_pd", "overshoot", fmt=".1f")
    put("kd_low", SCALINGS_CONFIG, PAPER_MAIN_SCENARIO, "fuzzy_pd_kd_low", "overshoot", fmt=".1f")
    put(
        "nolimit", SCALINGS_CONFIG, PAPER_MAIN_SCENARIO, "fuzzy_pd_no_limit", "overshoot", fmt=".1f"
    )
    return values


def assumptions_md(configs: dict, claims: list[dict]) -> str:
    """The section, with its numbers read from the JSON's ``configs`` and evaluated ``claims``."""
    return _TEMPLATE.format(**_numbers(configs, claims)).rstrip("\n")
