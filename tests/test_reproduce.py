"""The reproduction of the seed documents (``suspjax.reproduce``, docs/REPRODUCTION.md).

One test per claim that holds in docs/REPRODUCTION.md, asserting its measured relation on a
shortened version of its setup: the configs of ``configs/reproduce/`` with 4.5 s runs (3 s
for the paper) instead of 5–6 s, and the thesis's second step at 1.5 s instead of 2.5 s.
The four thesis simulations share model and road cases, so their controllers run in one
evaluation (the cost is compilation, one per controller). Relations as in the report:
"faster" means a settling time at least 10 % shorter (``reproduce.FASTER_FACTOR``).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from suspjax import reproduce
from suspjax.config import load_config, read_yaml
from suspjax.reproduce.runs import _last_change_onset

THESIS = ("thesis_sim1", "thesis_sim2", "thesis_sim3", "thesis_sim4")
CASES = ("same_bumps", "right_only", "left_only")
CORNERS = ("left", "right")
FASTER = reproduce.FASTER_FACTOR
H_PAPER = 0.035

#: The claims that hold in docs/REPRODUCTION.md; each has a test below.
HOLDING = (
    "T1", "T2", "T4", "T5", "T8b", "T9a", "T9b", "T11b", "T12a", "T12b",
    "P1", "P2", "P4", "P6", "P7",
)  # fmt: skip


def _config_data(stem: str) -> dict:
    return read_yaml(reproduce.CONFIG_DIR / f"{stem}.yaml")


@pytest.fixture(scope="module")
def thesis() -> reproduce.Numbers:
    """The thesis's Simulations I–IV (controllers merged), short: 4.5 s, steps at 0.5/1.5 s."""
    merged = copy.deepcopy(_config_data("thesis_sim2"))
    merged["simulation"]["duration"] = 4.5
    merged["scenarios"] = [s for s in merged["scenarios"] if s["name"] in CASES]
    for s in merged["scenarios"]:
        if s["road"]["type"] == "double_step":
            s["road"]["second_start"] = 1.5
    controllers = {}
    for stem in THESIS:
        for c in _config_data(stem)["controllers"]:
            assert controllers.setdefault(c["name"], c) == c, f"{c['name']} differs in {stem}"
    merged["controllers"] = list(controllers.values())
    run = reproduce.run_config("thesis_short", load_config(merged))
    summary = reproduce.summarise(run)
    assert summary["divergences"] == []
    return reproduce.Numbers({stem: summary for stem in THESIS})


@pytest.fixture(scope="module")
def paper() -> reproduce.Numbers:
    """Paper 001's obstacle cases, 3 s runs."""
    data = _config_data("paper001")
    data["simulation"]["duration"] = 3.0
    summary = reproduce.summarise(reproduce.run_config("paper_short", load_config(data)))
    assert summary["divergences"] == []
    return reproduce.Numbers({"paper001": summary})


def _st(n, case, ctrl, corner, config="thesis_sim1"):
    return n.get(config, case, ctrl, f"settling_time_{corner}")


def _settles(n, case, ctrl, corner, config):
    """Settles inside the run (stable): settling time shorter than the run after the onset."""
    return _st(n, case, ctrl, corner, config) < n.get(
        config, case, ctrl, f"run_after_onset_{corner}"
    )


# --------------------------------------------------------------------------- configs


@pytest.mark.parametrize("path", reproduce.config_paths(), ids=lambda p: p.stem)
def test_reproduce_config_validates(path):
    cfg = load_config(path)
    assert cfg["scenarios"] and cfg["controllers"]


def test_claims_refer_to_configured_cases_and_controllers():
    configs = {p.stem: load_config(p) for p in reproduce.config_paths()}
    for claim in reproduce.all_claims():
        for config, scenarios, controllers, _ in claim.table:
            cfg = configs[config]
            assert set(scenarios) <= {s["name"] for s in cfg["scenarios"]}, claim.id
            assert set(controllers) <= {c["name"] for c in cfg["controllers"]}, claim.id
    for stem, numbers in reproduce.THESIS_FIGURES.items():
        assert set(numbers) <= {s["name"] for s in configs[stem]["scenarios"]}


def test_last_change_onset_finds_the_second_step():
    road = np.zeros((11, 2))
    road[3:] = 0.05
    road[7:] = 0.10
    assert _last_change_onset(road, 1e-9) == 7
    road[7:9] = [[0.07, 0.07], [0.09, 0.09]]  # a ramp: its first changed sample
    assert _last_change_onset(road, 1e-9) == 7


# --------------------------------------------------------------------------- thesis


def test_t1_flc_settles_faster_than_passive_on_same_bumps(thesis):
    for k in CORNERS:
        assert _st(thesis, "same_bumps", "flc", k) <= FASTER * _st(
            thesis, "same_bumps", "passive", k
        )
        assert thesis.get("thesis_sim1", "same_bumps", "flc", f"overshoot_{k}") < thesis.get(
            "thesis_sim1", "same_bumps", "passive", f"overshoot_{k}"
        )


def test_t2_flc_settles_faster_than_passive_on_one_sided_steps(thesis):
    for case, stepped in (("right_only", "right"), ("left_only", "left")):
        for k in CORNERS:
            assert _st(thesis, case, "flc", k) <= FASTER * _st(thesis, case, "passive", k)
        key = f"overshoot_{stepped}"
        assert thesis.get("thesis_sim1", case, "flc", key) < thesis.get(
            "thesis_sim1", case, "passive", key
        )


def test_t4_thesis_lqr_slower_than_flc_on_same_bumps_because_it_is_passive(thesis):
    for lqr in ("lqr_thesis", "lqr_printed"):
        for k in CORNERS:
            assert _st(thesis, "same_bumps", "flc", k, "thesis_sim2") <= FASTER * _st(
                thesis, "same_bumps", lqr, k, "thesis_sim2"
            )
            # the reason: it is the passive suspension (same settling, millinewton forces)
            assert _st(thesis, "same_bumps", lqr, k, "thesis_sim2") == pytest.approx(
                _st(thesis, "same_bumps", "passive", k, "thesis_sim2"), abs=0.01
            )
            assert thesis.get("thesis_sim2", "same_bumps", lqr, f"peak_force_{k}") < 0.1
    assert thesis.get("thesis_sim2", "_facts", "lqr_thesis", "max_eig_shift") < 1e-3


def test_t5_thesis_lqr_slower_than_flc_on_one_sided_steps(thesis):
    for lqr in ("lqr_thesis", "lqr_printed"):
        for case in ("right_only", "left_only"):
            for k in CORNERS:
                assert _st(thesis, case, "flc", k, "thesis_sim2") <= FASTER * _st(
                    thesis, case, lqr, k, "thesis_sim2"
                )


def test_t6_t7_do_not_hold_a_weighted_lqr_beats_the_flc_and_thesis_lqr_is_stable(thesis):
    """Not a holding claim: the reasons given in the report (guards against a silent flip)."""
    c = "thesis_sim2"
    for case in ("right_only", "left_only"):
        for k in CORNERS:
            assert _st(thesis, case, "lqr_physical", k, c) < _st(thesis, case, "flc", k, c)
    assert thesis.get(c, "same_bumps", "lqr_physical", "peak_body_acc_left") < thesis.get(
        c, "same_bumps", "flc", "peak_body_acc_left"
    )
    for lqr in ("lqr_thesis", "lqr_printed"):
        assert thesis.get(c, "_facts", lqr, "max_real_eig") < 0
        for k in CORNERS:
            assert _settles(thesis, "right_only", lqr, k, c)


@pytest.mark.parametrize(
    ("config", "case", "fault"),
    [
        pytest.param("thesis_sim3", "same_bumps", "flc_dead_right", id="T8b"),
        pytest.param("thesis_sim3", "right_only", "flc_single_left", id="T9a"),
        pytest.param("thesis_sim3", "right_only", "flc_dead_right", id="T9b"),
        pytest.param("thesis_sim4", "same_bumps", "flc_dead_left", id="T11b"),
        pytest.param("thesis_sim4", "left_only", "flc_single_right", id="T12a"),
        pytest.param("thesis_sim4", "left_only", "flc_dead_left", id="T12b"),
    ],
)
def test_one_controller_failing_settles_slower_than_two_but_stable(thesis, config, case, fault):
    for k in CORNERS:
        assert _st(thesis, case, "flc", k, config) <= FASTER * _st(thesis, case, fault, k, config)
        assert _settles(thesis, case, fault, k, config)


def test_single_controller_on_same_bumps_is_the_two_flc_system(thesis):
    """Why T8a/T11a do not hold: same road under both wheels, same force everywhere."""
    for config, fault in (("thesis_sim3", "flc_single_left"), ("thesis_sim4", "flc_single_right")):
        for k in CORNERS:
            assert thesis.get(config, "same_bumps", fault, f"max_diff_vs_flc_pct_{k}") < 1.0


# --------------------------------------------------------------------------- paper 001

P, SC = "paper001", reproduce.PAPER_MAIN_SCENARIO


def test_p1_passive_overshoots_the_obstacle(paper):
    assert paper.get(P, SC, "passive", "overshoot") > 100 * reproduce.BAND


def test_p2_fuzzy_pd_settles_without_overshoot_and_faster(paper):
    assert paper.get(P, SC, "fuzzy_pd", "overshoot") < 100 * reproduce.BAND
    assert paper.get(P, SC, "fuzzy_pd", "settling_time") < paper.get(
        P, SC, "passive", "settling_time"
    )


def test_p4_no_permanent_suspension_deflection(paper):
    final = paper.get(P, SC, "fuzzy_pd", "final_susp_deflection")
    assert abs(final) < reproduce.BAND * H_PAPER


def test_p6_force_saturates_at_plus_and_minus_500_n(paper):
    assert paper.get(P, SC, "fuzzy_pd", "max_force") >= 499.9
    assert paper.get(P, SC, "fuzzy_pd", "min_force") <= -499.9
    assert paper.get(P, SC, "fuzzy_pd", "peak_force") <= 500.0


def test_p7_force_returns_to_zero(paper):
    assert abs(paper.get(P, SC, "fuzzy_pd", "final_force")) < 5.0


# --------------------------------------------------------------------------- report


def test_holding_claims_hold_on_the_short_runs_and_the_report_renders(thesis, paper):
    configs = {**thesis.configs, **paper.configs}
    claims = {c["id"]: c for c in reproduce.evaluate_claims(configs)}
    for claim_id in HOLDING:
        assert claims[claim_id]["verdict"] == "holds", claims[claim_id]["checks"]
    data = {"configs": configs, "claims": list(claims.values()), "figures": []}
    text = reproduce.render_markdown(data)
    for claim_id in claims:
        assert f"### {claim_id}" in text
