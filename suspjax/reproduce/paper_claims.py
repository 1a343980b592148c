"""Paper 001's claims about its fuzzy PD over the obstacle (P1–P7)."""

from __future__ import annotations

from suspjax.reproduce.checks import Claim, Numbers, check, value_check
from suspjax.reproduce.runs import BAND
from suspjax.reproduce.seeds import PAPER_MAIN_SCENARIO, PAPER_RAMPS

_CONFIG = "paper001"
#: The config of the fuzzy PD's scaling and gain-range variants (what the paper leaves open).
SCALINGS_CONFIG = "paper001_scalings"
_VARIANTS = (
    "fuzzy_pd",
    "fuzzy_pd_psf_x0.5",
    "fuzzy_pd_psf_x2",
    "fuzzy_pd_dsf_x0.5",
    "fuzzy_pd_dsf_x2",
    "fuzzy_pd_kd_low",
    "fuzzy_pd_kd_high",
    "fuzzy_pd_kp_zero",
    "fuzzy_pd_no_limit",
)
#: PSF or DSF halved or doubled.
HALVED_OR_DOUBLED = _VARIANTS[1:5]
#: Those, the high K_D range and K_P = 0: every variant but the low K_D range and no clip.
_MODERATE = HALVED_OR_DOUBLED + _VARIANTS[6:8]


def _on_other_ramps(d: Numbers, label: str, ctrl: str, key: str, op: str, rhs: float):
    """``label``'s check on the ramps beside the seed-like one (ramp-length sensitivity)."""
    return [
        check(d, f"{label} ({s})", (_CONFIG, s, ctrl, key), op, rhs)
        for s in PAPER_RAMPS
        if s != PAPER_MAIN_SCENARIO
    ]


def paper_claims() -> list[Claim]:
    """P1–P7: paper 001's fuzzy PD against passive over the obstacle."""
    cfg, sc, ramps = _CONFIG, PAPER_MAIN_SCENARIO, PAPER_RAMPS
    cols = (
        "overshoot",
        "settling_time",
        "rms_body_acc",
        "rms_body_acc_wk",
        "peak_body_acc",
        "max_susp_travel",
        "peak_force",
    )
    fig = ("paper001_fig4-7_obstacle.png",)
    return [
        Claim(
            "P1",
            "paper",
            "§4, Fig. 4",
            "In Figure 4, the vehicle body overshoots the height of the road profile after it "
            "reaches over the obstacle in passive suspension case that is denoted as no control "
            "in the figure legend.",
            "`paper001`, `obstacle_ramp_0.5m`: quarter car (Table 1), road raised by "
            "h = 0.035 m at t = 1 s at 72 km/h over a 0.5 m raised-cosine ramp; passive. "
            'Overshoot in % of h; "overshoots" read as: beyond the 2 % settling band.',
            fig,
            lambda d: [
                check(d, "passive overshoot > 2 %", (cfg, sc, "passive", "overshoot"), ">", 2.0)
            ],
            ((cfg, ramps, ("passive", "fuzzy_pd"), cols),),
            lambda d: (
                "Passive overshoots by {paper001/obstacle_ramp_0.5m/passive/overshoot:.1f} % of h, "
                "whatever the ramp (table)."
            ),
            lambda d: _on_other_ramps(
                d, "overshoot: passive > 2.0", "passive", "overshoot", ">", 2.0
            ),
        ),
        Claim(
            "P2",
            "paper",
            "§4, Fig. 4",
            "If the active suspension case is considered for the proposed controller; Fuzzy PD, "
            "the vehicle body settles on its steady state value very smoothly as seen in the "
            "same figure.",
            "`paper001`, `obstacle_ramp_0.5m`: fuzzy PD with suspjax's default scalings and "
            'gain ranges (docs/CONTROLLERS.md), force clipped at ±500 N. "Smoothly" read as: '
            "no overshoot beyond the 2 % band, and settling faster than passive.",
            fig + ("paper001_ramp_length.png", "paper001_scalings.png"),
            lambda d: [
                check(d, "fuzzy PD overshoot < 2 %", (cfg, sc, "fuzzy_pd", "overshoot"), "<", 2.0),
                check(
                    d,
                    "settling time: fuzzy_pd < passive",
                    (cfg, sc, "fuzzy_pd", "settling_time"),
                    "<",
                    (cfg, sc, "passive", "settling_time"),
                ),
            ],
            (
                (cfg, ramps, ("passive", "fuzzy_pd"), cols),
                (SCALINGS_CONFIG, (sc,), ("passive",) + _VARIANTS, cols),
            ),
            lambda d: (
                "It depends on what the paper leaves open. With an ideal step or the 0.5 m ramp "
                "the overshoot is gone; over a 2 m ramp (0.1 s) the fuzzy PD overshoots by "
                "{paper001/obstacle_ramp_2m/fuzzy_pd/overshoot:.1f} % (passive "
                "{paper001/obstacle_ramp_2m/passive/overshoot:.1f} %). "
                "Over the scaling "
                "variants the overshoot stays below "
                + format(max(d.get(SCALINGS_CONFIG, sc, v, "overshoot") for v in _MODERATE), ".1f")
                + " % except with the low K_D range ("
                "{paper001_scalings/obstacle_ramp_0.5m/fuzzy_pd_kd_low/overshoot:.1f} %); "
                "and the ±500 N clip is part of the result: without it the same fuzzy PD "
                "overshoots by "
                "{paper001_scalings/obstacle_ramp_0.5m/fuzzy_pd_no_limit/overshoot:.1f} % "
                "with {paper001_scalings/obstacle_ramp_0.5m/fuzzy_pd_no_limit/peak_force:.0f} "
                "N peak force "
                "(on the ramp its D term sees the road rising much faster than the body)."
            ),
            lambda d: _on_other_ramps(
                d, "overshoot: fuzzy_pd < 2.0", "fuzzy_pd", "overshoot", "<", 2.0
            ),
        ),
        Claim(
            "P3",
            "paper",
            "§4, Fig. 5",
            "The body acceleration is also decreased by the proposed control strategy and "
            "acceleration oscillations have declined rapidly as seen in Figure 5.",
            "`paper001`, `obstacle_ramp_0.5m`: peak and RMS body acceleration over the 5 s run, "
            "Wk-weighted RMS, and the RMS from 0.5 s after the ramp on (the oscillation tail).",
            fig,
            lambda d: [
                check(
                    d,
                    f"{key}: fuzzy_pd < passive",
                    (cfg, sc, "fuzzy_pd", key),
                    "<",
                    (cfg, sc, "passive", key),
                )
                for key in ("peak_body_acc", "rms_body_acc", "rms_body_acc_wk", "rms_body_acc_tail")
            ],
            (
                (
                    cfg,
                    ramps,
                    ("passive", "fuzzy_pd"),
                    ("peak_body_acc", "rms_body_acc", "rms_body_acc_wk", "rms_body_acc_tail"),
                ),
            ),
            lambda d: (
                "The oscillation after the obstacle dies out much faster (tail RMS "
                "{paper001/obstacle_ramp_0.5m/fuzzy_pd/rms_body_acc_tail:.3f} vs "
                "{paper001/obstacle_ramp_0.5m/passive/rms_body_acc_tail:.3f} m/s²) and the "
                "peak is a little lower, but the force pulses on the ramp raise the "
                "comfort-weighted RMS. "
                "Over a 2 m ramp the peak is higher than passive "
                "({paper001/obstacle_ramp_2m/fuzzy_pd/peak_body_acc:.2f} vs "
                "{paper001/obstacle_ramp_2m/passive/peak_body_acc:.2f} m/s²)."
            ),
        ),
        Claim(
            "P4",
            "paper",
            "§4, Fig. 6",
            "There isn't any permanent deflection in suspension for proposed controller case in "
            "figure 6. It is seen that the suspension system gets back to its original position "
            "after reaching to the top of the obstacle.",
            "`paper001`, `obstacle_ramp_0.5m`: suspension deflection z_s − z_u at the end of "
            "the 5 s run, against 2 % of h (0.7 mm).",
            fig,
            lambda d: [
                value_check(
                    "|final suspension deflection| of fuzzy_pd < 2 % of h",
                    abs(d.get(cfg, sc, "fuzzy_pd", "final_susp_deflection")),
                    "<",
                    BAND * 0.035,
                    f"|{cfg}/{sc}/fuzzy_pd/final_susp_deflection|",
                    "constant",
                )
            ],
            (
                (
                    cfg,
                    (sc,),
                    ("passive", "fuzzy_pd"),
                    ("final_susp_deflection", "max_susp_travel", "settling_time_defl"),
                ),
            ),
            lambda d: (
                "Holds, as it must for any controller whose force returns to zero: the "
                "passive spring carries the static load, so passive also ends with "
                "{paper001/obstacle_ramp_0.5m/passive/final_susp_deflection:.1e} m."
            ),
        ),
        Claim(
            "P5",
            "paper",
            "§5 Conclusion",
            "[...] in order to reach to the suspension system objectives that aim providing ride "
            "comfort without any suspension working space degeneration. Time responses "
            "demonstrate that the vehicle body settles smoothly with decreasing body "
            "acceleration and preserving suspension working space.",
            "`paper001`, `obstacle_ramp_0.5m`: largest |suspension deflection| of the fuzzy PD "
            'against passive; "preserving" read strictly (≤ passive) and loosely (≤ 1.1 × '
            "passive).",
            fig,
            lambda d: [
                check(
                    d,
                    "max susp travel: fuzzy_pd ≤ passive",
                    (cfg, sc, "fuzzy_pd", "max_susp_travel"),
                    "<=",
                    (cfg, sc, "passive", "max_susp_travel"),
                ),
                check(
                    d,
                    "max susp travel: fuzzy_pd ≤ 1.1 × passive",
                    (cfg, sc, "fuzzy_pd", "max_susp_travel"),
                    "<=",
                    (cfg, sc, "passive", "max_susp_travel"),
                    1.1,
                ),
            ],
            (
                (
                    cfg,
                    ramps,
                    ("passive", "fuzzy_pd"),
                    ("max_susp_travel", "rms_susp_travel", "rms_tire_load_ratio"),
                ),
            ),
            lambda d: (
                "The working space is about preserved, not spared: "
                "{paper001/obstacle_ramp_0.5m/fuzzy_pd/max_susp_travel:.4f} m vs "
                "{paper001/obstacle_ramp_0.5m/passive/max_susp_travel:.4f} m; with a 2 m ramp "
                "it is smaller than passive. The dynamic tire load rises a little (RMS ratio "
                "{paper001/obstacle_ramp_0.5m/fuzzy_pd/rms_tire_load_ratio:.3f} vs "
                "{paper001/obstacle_ramp_0.5m/passive/rms_tire_load_ratio:.3f})."
            ),
        ),
        Claim(
            "P6",
            "paper",
            "§4, Fig. 7",
            "Actuator force is saturated at 500 N during computations. This situation is seen as "
            "the truncation of force value at ±500 N in control force diagram.",
            "`paper001`, `obstacle_ramp_0.5m`: largest and smallest fuzzy PD force.",
            fig,
            lambda d: [
                check(d, "max force ≥ 499.9 N", (cfg, sc, "fuzzy_pd", "max_force"), ">=", 499.9),
                check(d, "min force ≤ −499.9 N", (cfg, sc, "fuzzy_pd", "min_force"), "<=", -499.9),
                check(d, "peak |force| ≤ 500 N", (cfg, sc, "fuzzy_pd", "peak_force"), "<=", 500.0),
            ],
            ((cfg, ramps, ("fuzzy_pd",), ("max_force", "min_force", "peak_force", "final_force")),),
            lambda d: (
                "The force saturates at +500 N on the ramp (de/dt > 0: the road rises faster "
                "than the body) and at −500 N just after it (de/dt < 0: the body still rises, "
                "the road is flat), on every ramp."
            ),
            lambda d: (
                _on_other_ramps(d, "max force ≥ 499.9 N", "fuzzy_pd", "max_force", ">=", 499.9)
                + _on_other_ramps(d, "min force ≤ −499.9 N", "fuzzy_pd", "min_force", "<=", -499.9)
            ),
        ),
        Claim(
            "P7",
            "paper",
            "§4, Fig. 7",
            "Actuator force is also reaches to zero as the vehicle body settles seen in Figure 4.",
            "`paper001`, `obstacle_ramp_0.5m`: fuzzy PD force at the end of the 5 s run, "
            "against 1 % of the 500 N limit.",
            fig,
            lambda d: [
                value_check(
                    "|final force| < 5 N",
                    abs(d.get(cfg, sc, "fuzzy_pd", "final_force")),
                    "<",
                    5.0,
                    f"|{cfg}/{sc}/fuzzy_pd/final_force|",
                    "constant",
                )
            ],
            ((cfg, (sc,), ("fuzzy_pd",), ("final_force", "final_body_error", "residual_pct")),),
            lambda d: (
                "The P term vanishes when the body sits on the raised road and the D term when it "
                "stops moving."
            ),
        ),
    ]
