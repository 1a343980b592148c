"""The benchmarks that read their options by hand refuse one they do not know, and accept
every one they document.

A mistyped option (``--retain-memroy``) used to be ignored: the benchmark ran without it
and overwrote its results file. The scripts are not part of the package, so they are run
as a user runs them, in a subprocess whose imports of JAX and suspjax fail: an invocation
the option check accepts stops at that import (nothing runs, even if the check regressed),
one it refuses exits 2 before it.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"

# Runs a benchmark as __main__ with JAX and suspjax unimportable.
_BLOCKED = """
import importlib.abc, os, runpy, sys
class Blocked(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("jax", "jaxlib", "suspjax"):
            raise ImportError("blocked by the test: " + name)
sys.meta_path.insert(0, Blocked())
sys.argv = sys.argv[1:]
sys.path.insert(0, os.path.dirname(sys.argv[0]))
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def _run(script: str, *argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _BLOCKED, str(BENCHMARKS / script), *argv],
        capture_output=True,
        text=True,
        cwd=BENCHMARKS,
        timeout=60,
    )


@pytest.fixture(scope="module")
def common():
    spec = importlib.util.spec_from_file_location("_bench_common", BENCHMARKS / "_common.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "script", ["gradient.py", "closed_loop.py", "gradient_scaling.py", "fresh_roads.py"]
)
def test_a_mistyped_option_is_refused_by_name(script):
    out = _run(script, "--cpu-threads", "1", "--retain-memroy")
    assert out.returncode == 2, out.stderr[-2000:]
    assert "'--retain-memroy': not an option of this benchmark" in out.stderr
    assert "--retain-memory" in out.stderr  # the allowed ones are listed
    assert not out.stdout  # nothing ran


# Each script's documented options, and what its launcher passes to its workers.
ACCEPTED = [
    ("ceiling.py", "--quick", "--flag"),
    ("derivative_free.py", "--quick", "--flag"),
    (
        "derivative_free.py",
        "--quick",
        "--seeds",
        "1,2",
        "--score-every",
        "5",
        "--tuner-streams",
        "2",
        "--train-batch",
        "8",
    ),
    ("derivative_free.py", "--quick", "--lbfgs", "--lbfgs-warmup", "10", "--no-cma"),
    (
        "derivative_free.py",
        "--quick",
        "--seed-from",
        "results/run36/narrow_sets_seeds.json",
        "thesis_ze2cm_pb4cm",
    ),
    ("basins.py", "--quick", "--cma-seed", "3", "--cma-batch", "4", "--cma-budget", "900"),
    ("basins.py", "--starts", "0", "--fresh-batches", "2", "--groups", "--schedules"),
    ("basins.py", "--quick", "--handoff", "900,300"),
    ("gradient.py", "--quick", "--flag", "--cpu-threads", "1"),
    ("peers.py", "--quick", "--flag"),
    ("tuning.py", "--quick", "--flag"),
    ("screen_time.py", "--quick", "--rounds", "2"),
    ("store_or_recompute.py", "--cpu-threads", "1", "--quick"),
    # imports closed_loop.py (no --cpu-threads: setup would stop at suspjax.runtime first)
    ("compile_options.py", "--quick", "--calls", "3"),
    ("memory_retention.py", "--quick", "--calls", "9", "--cpu-threads", "1"),
    ("memory_retention.py", "--child", "1024", "1.0", "--cpu-threads", "1"),
    ("closed_loop.py", "--quick", "--flag", "--devices", "2", "--cpu-threads", "1", "--tag", "x"),
    ("closed_loop.py", "--quick", "--processes", "2", "--worker", "0", "--port", "1234"),
    ("build.py", "--quick", "--cpu-threads", "1", "--worker", "configs/front_axle.yaml"),
    ("evaluation.py", "--quick", "--cpu-threads", "1", "--worker", "per entry"),
    ("gradient_scaling.py", "--quick", "--cpu-threads", "1", "--worker"),
    ("gradient_scaling.py", "--quick", "--devices", "2", "--worker"),
    ("tuning_compile.py", "--quick", "--cpu-threads", "1", "--worker"),
    ("tuning_compile.py", "--rounds", "2", "--xla-flags", "--xla_cpu_x=true", "--worker"),
    ("fresh_roads.py", "results/run36/tune", "--against", "flc_cmaes", "--fresh-batches", "2"),
    ("narrow_seeds.py", "/tmp/narrow_seeds_not_written.json"),
    ("narrow_seeds.py", "--pairs", "0.03", "/tmp/narrow_seeds_not_written.json"),
]


def test_fresh_roads_refuses_a_folder_without_a_tune_run(tmp_path):
    out = _run("fresh_roads.py", str(tmp_path), "--fresh-batches", "2")
    assert out.returncode == 1 and "give one folder that holds a tune run" in out.stderr
    assert "blocked by the test" not in out.stderr  # refused before JAX


@pytest.mark.parametrize("invocation", ACCEPTED, ids=lambda inv: " ".join(inv))
def test_documented_options_are_accepted(invocation):
    out = _run(*invocation)
    # past the check: stopped at the first blocked import (or a benchmark extra not installed)
    assert out.returncode == 1, out.stderr[-2000:]
    assert "blocked by the test" in out.stderr or "No module named" in out.stderr
    assert "not an option" not in out.stderr


@pytest.mark.parametrize("value", ["1,x", "1,1", ""])
def test_bad_seeds_are_refused_by_name(value):
    out = _run("derivative_free.py", "--seeds", value)
    assert out.returncode == 1, out.stderr[-2000:]
    assert f"--seeds {value!r}: allowed is a comma-separated list of distinct" in out.stderr
    assert "blocked by the test" not in out.stderr  # refused before any import


@pytest.mark.parametrize(
    "argv", [("--handoff", "0,6000"), ("--handoff", "24000"), ("--quick", "--handoff", "5000")]
)
def test_a_handoff_outside_the_cma_budget_is_refused_by_name(argv):
    out = _run("basins.py", *argv)
    assert out.returncode == 1, out.stderr[-2000:]
    assert "allowed are simulation counts > 0 and below --cma-budget" in out.stderr
    assert "blocked by the test" not in out.stderr  # refused before any import


@pytest.mark.parametrize(
    "argv",
    [
        ["--seed-from"],
        ["--seed-from", "results/run36/narrow_sets_seeds.json"],
        ["--seed-from", "results/run36/narrow_sets_seeds.json", "--quick"],
        ["--seed-from", "results/run36/no_such_file.json", "thesis_ze2cm_pb4cm"],
    ],
)
def test_a_bad_seed_from_is_refused_by_name(argv):
    out = _run("derivative_free.py", *argv)
    assert out.returncode in (1, 2), out.stderr[-2000:]
    assert "--seed-from" in out.stderr
    assert "blocked by the test" not in out.stderr  # refused before any import


@pytest.mark.parametrize("value", ["0", "x", "nan", None])
def test_a_bad_pairs_sigma_is_refused_by_name(value):
    out = _run("narrow_seeds.py", "--pairs", *([value] if value else []))
    assert out.returncode == 1, out.stderr[-2000:]
    assert "--pairs: got" in out.stderr and "give the narrowed sets' sigma" in out.stderr
    assert "blocked by the test" not in out.stderr  # refused before any import


def test_a_bad_train_batch_is_refused_by_name():
    out = _run("derivative_free.py", "--train-batch", "0")
    assert out.returncode == 1, out.stderr[-2000:]
    assert "--train-batch: got '0'; give a whole number >= 1" in out.stderr
    assert "blocked by the test" not in out.stderr  # refused before any import


def test_an_lbfgs_warm_up_without_lbfgs_is_refused_by_name():
    out = _run("derivative_free.py", "--lbfgs-warmup", "10")
    assert out.returncode == 1, out.stderr[-2000:]
    assert "--lbfgs-warmup 10: only with --lbfgs" in out.stderr
    assert "blocked by the test" not in out.stderr  # refused before any import


def test_options_and_their_values_are_read_in_order(common, capsys):
    check = common.check_options
    # the options' values are skipped, whatever they look like (--xla-flags "--xla_...")
    check(
        ["--xla-flags", "--xla_cpu_x=true", "--rounds", "2", "--worker"],
        {"--xla-flags": 1, "--rounds": 1, "--worker": 0},
    )
    check(["--child", "1024", "5.0", "--calls", "3", "--quick"], {"--child": 2, "--calls": 1})
    check([], {})
    for argv, options, bad in (
        (["--rounds", "2", "3"], {"--rounds": 1}, "'3'"),  # a stray value
        (["--worker", "x"], {"--worker": 0}, "'x'"),
        (["--quick", "-q"], {}, "'-q'"),
        (["--cpu-threads=1"], {}, "'--cpu-threads=1'"),
    ):
        with pytest.raises(SystemExit) as stop:
            check(argv, options)
        assert stop.value.code == 2, bad
        assert capsys.readouterr().err.startswith(f"{bad}: not an option"), bad


def test_xla_flags_variants_are_split_and_a_missing_value_is_refused(common):
    read = common.xla_flags_option
    assert read(["--xla-flags", "--xla_a=1; --xla_b=2;", "--rounds", "2"]) == [
        "--xla_a=1",
        "--xla_b=2",
    ]
    assert read(["--rounds", "2"]) == []
    with pytest.raises(SystemExit, match="--xla-flags: give the extra XLA_FLAGS"):
        read(["--rounds", "2", "--xla-flags"])


def test_a_variant_appends_its_xla_flags_to_the_environment(common, monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_a=1")
    assert common.xla_flags_env("--xla_b=2")["XLA_FLAGS"] == "--xla_a=1 --xla_b=2"
    monkeypatch.delenv("XLA_FLAGS")
    assert common.xla_flags_env("")["XLA_FLAGS"] == ""


def test_a_common_option_written_with_equals_is_read(common):
    assert common._split_common("--cpu-threads=2") == ["--cpu-threads", "2"]
    assert common._split_common("--retain-memory") == ["--retain-memory"]
    assert common._split_common("--widths=1,2") == ["--widths=1,2"]  # not a common option


def test_a_run_of_its_own_leaves_the_results_folder_as_it_was(tmp_path):
    """``run_all.py --results DIR``: every job's JSON (``_common.RESULTS``, from the
    environment variable run_all sets for its jobs) and summary.md go to DIR, so a whole
    run does not overwrite the files that earlier runs left in benchmarks/results."""
    results = tmp_path / "run"
    results.mkdir()
    run = BENCHMARKS / "results" / "run23"
    for name in ("ceiling.json", "closed_loop.json"):  # run 23's: the ceiling's line needs both
        (results / name).write_text((run / name).read_text())
    dfo = (BENCHMARKS / "results" / "run31" / "derivative_free.json").read_text()
    (results / "derivative_free.json").write_text(dfo)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in (BENCHMARKS / "results").iterdir())
    out = _run("run_all.py", "--summary", "--results", str(results))
    assert out.returncode == 0, out.stderr[-2000:]
    summary = (results / "summary.md").read_text()
    assert summary.startswith("Machine: AMD EPYC, 2 cores"), summary
    assert "Ceiling: float32 matrix product 125 GFLOP/s" in summary, summary
    assert "| closed loop: fast | 1024 | 14.77 M |" in summary, summary
    # run 31's derivative-free file (ten seeds, its levels table)
    assert "| 1 | 2.4542 | 2400 | 10 of 10 | 2.7 | 4.8 | 12.8 |" in summary, summary
    assert "(the mean of its last 5, 2.4542) in 1 of 10 seeds." in summary, summary
    assert "| 4 | 2.4536 | 2400 | 9 of 10 | 2.8 | 5.2 | 34.2 | 9.09 | 0 of 10 |" in summary, summary
    assert summary in out.stdout
    after = sorted((p.name, p.stat().st_mtime_ns) for p in (BENCHMARKS / "results").iterdir())
    assert after == before
    # a path that is a file is refused by name, before anything runs
    out = _run("run_all.py", "--results", str(results / "ceiling.json"))
    assert out.returncode == 2 and "exists and is not a folder" in out.stderr, out.stderr
    assert not out.stdout

    # the scripts' own folder: the variable's, else benchmarks/results
    probe = "import sys; sys.path.insert(0, sys.argv[1]); import _common; print(_common.RESULTS)"
    for env, want in (
        ({}, BENCHMARKS / "results"),
        ({"SUSPJAX_BENCHMARK_RESULTS": str(results)}, results),
    ):
        got = subprocess.run(
            [sys.executable, "-c", probe, str(BENCHMARKS)],
            capture_output=True,
            text=True,
            env={k: v for k, v in os.environ.items() if k != "SUSPJAX_BENCHMARK_RESULTS"} | env,
            timeout=60,
        )
        assert got.returncode == 0, got.stderr
        assert Path(got.stdout.strip()) == want.resolve()


@pytest.fixture(scope="module")
def batches():
    """benchmarks/derivative_free_batches.py, imported (numpy only, no JAX)."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location(
            "_bench_dfo_batches", BENCHMARKS / "derivative_free_batches.py"
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module


def test_the_batch_reader_reproduces_run31s_own_stream_table(batches):
    """Read at its own batch, each of run 31's gradient streams against its CMA-ES seeds
    gives derivative_free.py's stream_summary (written by the run): ratios, reach, 10×."""
    run = batches.load(str(BENCHMARKS / "results" / "run31"))
    assert run["train_batch"] == 16  # written before --train-batch: the config's
    for grad, written in zip(batches.streams(run), run["tuner_streams"], strict=True):
        got = batches.pair(run["seed_heldout_cost"], grad, run["seeds"])
        assert got["median"] == pytest.approx(written["ratio_median"], rel=1e-12)
        assert got["median_99"] == pytest.approx(written["ratio_median_99"], rel=1e-12)
        assert f"{got['reached']} of 10" == written["reached"]
        assert f"{got['better']} of {got['covered']}" == written["better"]


def test_the_batch_reader_pairs_runs_across_batches_and_refuses_what_does_not_compare(
    batches, tmp_path
):
    run31 = BENCHMARKS / "results" / "run31"
    out = _run("derivative_free_batches.py", str(run31), str(BENCHMARKS / "results/run32/batch8"))
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line for line in out.stdout.splitlines() if line.startswith("| 16 | 2.4542")]
    assert len(rows) == 2  # the 16-road gradient runs against CMA-ES at 8 and 16 roads
    assert rows[1].startswith(
        "| 16 | 2.4542 (2.4536–2.4546) | 2400 (1776–2400) | 2400 (1856–2400) | 16 | 5.2"
    )
    # the matrix: CMA-ES at 8 roads against the 16-road gradient runs, then at 16
    assert "| 16 | 5.2 (3.4–5.6) | 5.2 (4.3–6.5), 49 of 50 |" in out.stdout, out.stdout
    # a folder without the file, and runs whose seed FLC scores differ, are refused
    out = _run("derivative_free_batches.py", str(tmp_path))
    assert out.returncode == 1 and "no derivative_free.json there" in out.stderr, out.stderr
    same = batches.load(str(run31))
    with pytest.raises(SystemExit, match="two runs of one gradient tuner"):
        batches.cross([batches.load(str(run31)), same])
    other = dict(same, train_batch=8, seed_heldout_cost=same["seed_heldout_cost"] + 0.01)
    with pytest.raises(SystemExit, match="score the seed FLC differently"):
        batches.cross([batches.load(str(run31)), other])
    other = dict(same, train_batch=8, options=dict(same["options"], score_every=5))
    with pytest.raises(SystemExit, match="differ in score_every"):
        batches.cross([batches.load(str(run31)), other])
    # runs from another seed FLC (derivative_free.py --seed-from) do not pair either
    other = dict(same, train_batch=8, options=dict(same["options"], seed_from="e (0123)"))
    with pytest.raises(SystemExit, match="differ in seed_from"):
        batches.cross([batches.load(str(run31)), other])


def test_the_batch_reader_reads_a_gradient_only_run_against_another_runs_cma_es(batches):
    """A ``--no-cma`` run (here run 31's gradient streams relabelled lbfgs, its seeds
    dropped) is a gradient tuner row of its own, read against the runs that have CMA-ES
    seeds, with the same figures as the run it came from; runs that leave CMA-ES with no
    seeds, or twice at one batch, are refused."""
    run31 = batches.load(str(BENCHMARKS / "results" / "run31"))
    only = dict(run31, seeds=[], gradient_optimiser="lbfgs")
    rows = batches.cross([run31, only])
    assert [(r["gradient_batch"], r["cma_batch"]) for r in rows] == [("16", 16), ("16 (lbfgs)", 16)]
    for key in ("ratio", "ratio_99", "ratio_settled", "reached", "better"):
        assert rows[0][key] == rows[1][key], key
    assert [b["cma_batch"] for b in batches.budgets([run31, only])] == [16]
    with pytest.raises(SystemExit, match="no run has CMA-ES seeds"):
        batches.cross([only])
    with pytest.raises(SystemExit, match="two CMA-ES runs at the same batch"):
        batches.cross([run31, dict(run31, gradient_optimiser="lbfgs")])


def test_the_batch_reader_reads_at_10x_only_seeds_whose_budget_got_there(batches):
    run = batches.load(str(BENCHMARKS / "results" / "run31"))
    grad, seeds = run["gradient"], run["seeds"]
    full = batches.pair(run["seed_heldout_cost"], grad, seeds)
    assert full["covered"] == 10 and full["better"] == 1  # run 31's "1 of 10"
    short = [dict(s, simulations_run=10 * grad["simulations_run"] - 1) for s in seeds]
    got = batches.pair(run["seed_heldout_cost"], grad, short)
    assert got["covered"] == 0 and got["better"] == 0
    assert got["median"] == full["median"]  # the crossings are read all the same
    # settled: the gradient tuner's own window reaches its last 5 by its last step
    assert batches.first_reaching(batches.settled(grad["curve"]), grad["heldout_last5"])


def test_the_basins_reader_reads_a_hand_off_run_and_refuses_other_folders(tmp_path):
    import json
    import re
    import shutil

    run = BENCHMARKS / "results" / "run35" / "handoff_seed1_batch8"
    script = str(BENCHMARKS / "basins_read.py")  # (with JAX: it rebuilds the parameters)
    saved = tmp_path / "params.json"
    tuned = BENCHMARKS / "results" / "run36" / "tune"  # a tune run's folder: its FLCs' sets
    screened = BENCHMARKS / "results" / "run38" / "screen" / "seed0" / "out"  # and a screen
    # ... and a copy of it in which start sets_0_1 stopped at step 30 (ranked last, null)
    stopped = tmp_path / "stopped"
    shutil.copytree(screened, stopped)
    lines = (stopped / "screen.csv").read_text().splitlines(keepends=True)
    (stopped / "screen.csv").write_text(
        "".join(
            line
            for line in lines
            if not line.startswith("flc_screened.sets_0_1,") or int(line.split(",")[1]) < 30
        )
    )
    record = json.loads((stopped / "screen.json").read_text())
    start = next(x for x in record["flc_screened"]["starts"] if x["label"] == "sets_0_1")
    start.update(window_cost=None, steps=30, stopped="non_finite")
    (stopped / "screen.json").write_text(json.dumps(record))
    out = subprocess.run(
        [sys.executable, script, str(run), str(stopped), str(screened), str(tuned)]
        + ["--params-json", str(saved)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    rows = {line.split(" | ")[0][2:]: line for line in out.stdout.splitlines()}
    # the thesis seed's middle set: σ = 1 (scaled input) at an input scaling of 1, i.e. 1 m
    assert rows["thesis seed"].endswith("| 100.0 | – | – |")
    # CMA-ES's mean after 9 000 simulations, then 71 steps × 16 roads; CMA-ES's own mean
    # first scores as low after 25 800, and never as low as the 12 000 hand-off's end
    after = "gradient tuner from CMA-ES's mean after"
    assert rows[f"{after} 9000 simulations"].endswith("| 1.2 | 10136 | 25800 |")
    assert rows[f"{after} 12000 simulations"].endswith("| 1.4 | 13472 | – |")
    # run 36's tune from CMA-ES's end: the deflection's five sets, the middle one narrow,
    # their centres, and its last 20 steps' training cost against flc_tuned's (history.csv)
    assert rows["flc_cmaes_tuned"] == (
        "| flc_cmaes_tuned | 2.4401 | 90 | plateau | 165.8, 32.8, 1.7, 192.0, 2.8 "
        "| -22.4, -10.8, -2.3, 8.4, 17.0 | -0.0164 |"
    )
    assert rows["flc_tuned"].endswith("| +0.0000 |")  # the reference itself
    assert rows["flc_cmaes"].endswith("| – |")  # loaded, not tuned: no history
    # run 38's screen (screen.json, screen.csv): the kept start, its tuning's wall time, the
    # ranked window's s.d. alone and paired with the seed start; every start's time together
    assert rows["flc_screened.sets_2_3 (kept)"] == (
        "| flc_screened.sets_2_3 (kept) | +0.0000 | 6.38 | 0.0405 | 0.0075 |"
    )
    assert rows["flc_screened.seed"].startswith("| flc_screened.seed | +0.0201 |")
    assert rows["flc_screened: every start"] == "| flc_screened: every start | – | 63.2 | – | – |"
    # the stopped copy's start (its rows come before the original's, which the dict keeps):
    # no ranked cost, no window to take a standard deviation over
    pattern = r"\| flc_screened\.sets_0_1 \| – \| [0-9.]+ \| – \| – \|"
    assert sum(bool(re.fullmatch(pattern, line)) for line in out.stdout.splitlines()) == 1
    # --params-json: every row's FLC, loadable by a config entry's params_from: the thesis
    # seed's row is the preset (through the Tunable and back), CMA-ES's end is not
    import jax
    import numpy as np

    from suspjax.build import build_all
    from suspjax.config import load_config
    from suspjax.controllers import fuzzy
    from suspjax.params_file import to_json

    entries = json.loads(saved.read_text())
    basins = json.loads((run / "basins.json").read_text())["controllers"]
    assert len(entries) == sum("raw" in r for r in basins) >= 3
    seed, cma = "handoff_seed1_batch8/thesis_seed", "handoff_seed1_batch8/cma_es_seed_1_8_roads"
    assert entries[seed]["heldout_cost"] == pytest.approx(2.6101, abs=1e-4)
    cfg = {
        "model": {"type": "front_axle"},
        "simulation": {"duration": 0.1},
        "scenarios": [{"name": "s", "road": {"type": "step", "start": 0.02}}],
        "controllers": [
            {"name": name, "type": "fuzzy", "params_from": {"file": str(saved), "controller": name}}
            for name in (seed, cma)
        ],
    }
    loaded = build_all(load_config(cfg))[3]
    preset = jax.tree_util.tree_leaves(fuzzy.thesis_params("thesis"))
    for built, close_to_preset in zip(loaded, (True, False), strict=True):
        leaves = jax.tree_util.tree_leaves(built.params)
        assert to_json(built.params) == entries[built.name]["params"]  # float32, exactly
        near = all(
            np.allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)
            for a, b in zip(leaves, preset, strict=True)
        )
        assert near == close_to_preset, built.name
    out = _run("basins_read.py", str(tmp_path))  # refused before any import
    assert out.returncode == 1 and "give folders that hold basins.json" in out.stderr
    assert "blocked by the test" not in out.stderr


_SEED_FROM_CHECK = """
import hashlib, json, sys
sys.argv = [sys.argv[0]]
sys.path.insert(0, "benchmarks")
import tuning  # before JAX: its setup sets the environment JAX reads
import jax, numpy as np
from suspjax.params_file import to_json
file = "benchmarks/results/run36/narrow_sets_seeds.json"
s = tuning.setup_config((file, "thesis_ze2cm_pb4cm"))
entry = json.load(open(file))["thesis_ze2cm_pb4cm"]["params"]
tuned = jax.tree_util.tree_leaves(s["tunable"].to_params(s["tunable"].raw, s["vehicle"])[1])
seed = jax.tree_util.tree_leaves(s["seed"].params)
print(json.dumps({
    "seed_from": s["seed_from"],
    "sha256": hashlib.sha256(open(file, "rb").read()).hexdigest(),
    # the entry's values in the simulation's float32, exactly
    "loaded": np.array_equal(
        np.float32(jax.tree_util.tree_leaves(to_json(s["seed"].params))),
        np.float32(jax.tree_util.tree_leaves(entry)),
    ),
    "through_tunable": max(
        float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.maximum(np.abs(b), 1.0)))
        for a, b in zip(tuned, seed)
    ),
    "thesis": tuning.setup_config()["seed_from"],
}))
try:
    tuning.setup_config((file, "no_such_entry"))
except SystemExit as err:
    print(err)
"""


def test_benchmarks_load_the_seed_flc_from_a_params_json():
    """derivative_free.py --seed-from: benchmarks/tuning.py's setup_config builds the config's
    FLC seed from a params.json entry (params_from) and records which; a bad entry exits
    with the config's message, naming the option."""
    import json

    out = subprocess.run(
        [sys.executable, "-c", _SEED_FROM_CHECK],
        capture_output=True,
        text=True,
        cwd=BENCHMARKS.parent,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    got, refusal = out.stdout.strip().splitlines()[-2:]
    got = json.loads(got)
    assert got["seed_from"]["controller"] == "thesis_ze2cm_pb4cm"
    assert got["seed_from"]["sha256"] == got["sha256"]
    assert got["loaded"]
    assert got["through_tunable"] < 1e-6  # its raw parameters give the seed back (float32)
    assert got["thesis"] is None  # without it: the config's thesis preset
    assert refusal.startswith("--seed-from: controllers[2].params_from.controller")
    assert "thesis_ze2cm_pb4cm" in refusal  # the file's entries are listed


def test_the_screen_reader_reproduces_run31s_reading_of_the_tuned_flc():
    """benchmarks/screen_vs_cma.py, given a tune run's plain tuned FLC (run 38's stream 0:
    the config's tuner, held-out 2.4542 as in run 31) and run 31's CMA-ES, reads its seeds'
    first crossings as derivative_free.py did (ratio_vs_gradient: 2.7-12.8x, median 4.8x)
    and each seed's last score by 10x (derivative_free.py's heldout_at_multiple)."""
    import json

    out = _run("screen_vs_cma.py", "results/run38/screen/seed0/out", "flc_tuned", "results/run31")
    assert out.returncode == 0, out.stderr
    assert "held-out cost 2.4542 with 2400 simulations (150 steps × 16 roads)" in out.stdout
    assert "| results/run31 | 16 | 40.00× | 10 of 10 | 2.70× | 4.80× | 2 of 10 |" in out.stdout
    run31 = json.loads((BENCHMARKS / "results" / "run31" / "derivative_free.json").read_text())
    target = run31["target_heldout_cost"]
    for seed in run31["seeds"]:
        row = next(
            line
            for line in out.stdout.splitlines()
            if line.startswith(f"| results/run31 | {seed['seed']} |")
        )
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[5]) == pytest.approx(seed["ratio_vs_gradient"], abs=0.05)
        assert cells[6] == ("yes" if seed["heldout_at_multiple"] <= target else "no")


def test_the_screen_reader_counts_a_screens_simulations_and_refuses_what_it_cannot_read(
    tmp_path,
):
    out = _run(
        "screen_vs_cma.py", "results/run38/screen/seed0/out", "flc_screened", "results/run31"
    )
    assert out.returncode == 0, out.stderr
    assert "with 10560 simulations (11 starts × 60 steps × the batch)" in out.stdout
    # stream 1's end, scored on the config's cost scale in run 38's heldout run
    out = _run(
        "screen_vs_cma.py",
        *("results/run38/screen/seed1/out", "flc_screened", "results/run31"),
        *("--heldout-from", "results/run38/heldout/out", "screen_seed1_flc_screened"),
    )
    assert out.returncode == 0, out.stderr
    assert "held-out cost 2.4424, scored as screen_seed1_flc_screened" in out.stdout
    # --prefix-of: run 38's longer CMA-ES at 16 roads repeats run 31's seeds bit for bit
    out = _run(
        "screen_vs_cma.py",
        *("results/run38/screen/seed0/out", "flc_screened", "results/run38/cma16"),
        *("--prefix-of", "results/run31"),
    )
    assert out.returncode == 0, out.stderr
    seeds = [
        line for line in out.stdout.splitlines() if line.startswith("| results/run38/cma16 | ")
    ]
    seeds = [line for line in seeds if line.split(" | ")[2] == "110400"]  # per-seed rows
    assert len(seeds) == 10 and all(
        line.endswith(" | yes | " + line.split(" | ")[-1]) for line in seeds
    )
    assert seeds[6].endswith("| yes | 2.4490 |")  # seed 7's lowest within run 31's budget
    for argv, message in (
        (("results/run38/screen/seed0/out", "flc_screened"), "give RUN NAME CMA"),
        (("results/run38/screen/seed0/out", "nope", "results/run31"), "no controller 'nope'"),
        (("results/run38/screen/seed0/out", "flc_tuned", str(tmp_path)), "no derivative_free.json"),
        ((str(tmp_path), "flc_tuned", "results/run31"), "no metrics.json"),
        (
            ("results/run38/screen/seed1/out", "flc_screened", "results/run31", "--heldout-from"),
            "needs a folder and an entry",
        ),
        (
            ("results/run38/screen/seed1/out", "flc_screened", "results/run31")
            + ("--heldout-from", "results/run38/heldout/out", "nope"),
            "no controller 'nope'",
        ),
    ):
        out = _run("screen_vs_cma.py", *argv)
        assert out.returncode == 1 and message in out.stderr, out.stderr


def test_the_screen_reader_pools_the_runs_of_one_batch_and_budget():
    """Run 38's CMA-ES at 2 roads ran as two runs of five seeds; the reader's pooled row
    gives the crossings and median of all ten, recomputed here from the JSON histories."""
    import json

    runs = [f"results/run38/cma2_long_{half}" for half in "ab"]
    out = _run(
        "screen_vs_cma.py",
        *("results/run38/screen/seed0/out", "flc_screened", *runs),
        *("--heldout-from", "results/run38/heldout/out", "screen_seed0_flc_screened"),
    )
    assert out.returncode == 0, out.stderr
    metrics = json.loads(
        (BENCHMARKS / "results" / "run38" / "heldout" / "out" / "metrics.json").read_text()
    )
    target = metrics["screen_seed0_flc_screened"]["iso_c_heldout"]["cost"]
    crossings = []
    for run in runs:
        for seed in json.loads((BENCHMARKS / run / "derivative_free.json").read_text())["seeds"]:
            hit = [h["simulations"] for h in seed["history"] if h["heldout_cost"] <= target]
            crossings.append(hit[0] / 10560 if hit else float("inf"))
    assert len(crossings) == 10
    budget = 110400 / 10560  # a seed that never crossed: at least this
    ordered = sorted(min(c, budget) for c in crossings)
    median = (ordered[4] + ordered[5]) / 2
    row = next(line for line in out.stdout.splitlines() if line.startswith("| pooled:"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    reached = sum(c < float("inf") for c in crossings)
    assert cells[3] == f"{reached} of 10"
    bound = sorted(crossings)[5] == float("inf")  # the upper middle seed never crossed
    assert cells[5] == ("≥ " if bound else "") + f"{median:.2f}×"


def test_the_screen_reader_reads_each_seed_from_its_longest_run(tmp_path):
    """Runs of one batch with different budgets (a shorter run extended for some seeds):
    the "longest per seed" row takes each seed from its longest run, counts a seed that
    never crossed as at least its own budget (the median exact where the middle seeds
    crossed below every such bound), and refuses runs whose shared seeds' scores differ."""
    import json

    metrics = json.loads(
        (BENCHMARKS / "results" / "run38" / "screen" / "seed0" / "out" / "metrics.json").read_text()
    )
    target = metrics["flc_screened"]["iso_c_heldout"]["cost"]  # 10 560 simulations
    above, below = target + 0.02, target - 0.005

    def run(name, budget, seeds):
        folder = tmp_path / name
        folder.mkdir()
        payload = {
            "options": {"train_batch": 2, "cma_budget": budget, "seed_from": None},
            "budget_simulations": budget,
            "seeds": [
                {
                    "seed": seed,
                    "simulations_run": budget,
                    "history": [{"simulations": s, "heldout_cost": c} for s, c in scores],
                }
                for seed, scores in seeds.items()
            ],
        }
        (folder / "derivative_free.json").write_text(json.dumps(payload))
        return str(folder)

    def summary_of(*folders):
        out = _run("screen_vs_cma.py", "results/run38/screen/seed0/out", "flc_screened", *folders)
        assert out.returncode == 0, out.stderr
        table = out.stdout.split("\n\n")[1]  # the header line, the summary, the seeds
        return {
            cells[0]: cells
            for cells in (
                [c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()
            )
        }

    short = run(
        "short",
        21120,
        {
            1: [(10560, above), (21120, below)],  # crosses at 2x
            2: [(10560, above), (21120, above + 0.01)],
            3: [(10560, above), (21120, above + 0.02)],
        },
    )
    long = run(
        "long",
        105600,
        {
            2: [(10560, above), (21120, above + 0.01), (52800, below), (105600, below)],  # 5x
            3: [(10560, above), (21120, above + 0.02), (105600, above)],  # never: >= 10x
        },
    )
    rows = summary_of(short, long)
    assert rows[short][2:6] == ["2.00×", "1 of 3", "2.00×", "≥ 2.00×"]
    merged = rows[f"longest per seed: {short} + {long}"]
    assert merged[2:6] == ["2.00× – 10.00×", "2 of 3", "2.00×", "5.00×"]
    assert merged[6] == "1 of 2"  # the two seeds run to 10x: seed 2 as low there, seed 3 not

    # the same folder twice is read once (no pooled row of it with itself)
    assert list(summary_of(short, short)) == ["CMA-ES run", "---", short]
    # A tie between a crossing at a run's last score and a seed that never crossed: the
    # uncrossed one's ratio is above its bound, whichever order the seeds are listed in.
    ties = run("ties", 21120, {2: [(21120, above)], 1: [(21120, below)], 3: [(21120, above)]})
    assert summary_of(ties)[ties][5] == "≥ 2.00×"
    # An uncrossed seed from a shorter run, its bound below the middle seeds' crossings:
    # the median is a bound, not exact.
    low = run("low", 21120, {4: [(21120, above)]})
    high = run("high", 105600, {5: [(52800, below)], 6: [(63360, below)]})
    assert summary_of(low, high)[f"longest per seed: {low} + {high}"][5] == "≥ 5.00×"
    other = run("other", 105600, {3: [(10560, above + 0.001), (105600, above)]})
    out = _run("screen_vs_cma.py", "results/run38/screen/seed0/out", "flc_screened", short, other)
    assert out.returncode == 1
    assert f"seed 3: {other} does not begin with {short}'s scores" in out.stderr
