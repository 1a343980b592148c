"""Run every benchmark (each in its own process) and print the summary table.

    python benchmarks/run_all.py [--quick]      # writes benchmarks/results/*.json, summary.md
    python benchmarks/run_all.py --results benchmarks/results/run24   # a run of its own

Each script can also be run alone (see its docstring). On a shared machine read the
road-steps per CPU-second columns and the ratios (measured within one process); wall-clock
rates stretch with the other processes' load.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from _common import RESULTS, RESULTS_ENV

HERE = Path(__file__).resolve().parent

JOBS = [
    ("ceiling.py", []),
    ("closed_loop.py", []),
    ("closed_loop.py", ["--flag", "--quick"]),
    ("closed_loop.py", ["--devices", "2"]),
    ("closed_loop.py", ["--processes", "2"]),
    ("closed_loop.py", ["--cpu-threads", "1"]),
    ("peers.py", []),
    ("gradient.py", []),
    ("gradient.py", ["--cpu-threads", "1"]),
    ("gradient_scaling.py", ["--cpu-threads", "1"]),
    ("gradient_scaling.py", ["--devices", "2"]),
    ("tuning.py", []),
    ("screen_time.py", []),
    ("derivative_free.py", []),
    ("evaluation.py", []),
    ("build.py", []),
    ("tuning_compile.py", []),
    ("store_or_recompute.py", ["--cpu-threads", "1"]),
]


def _load(results: Path, name: str):
    path = results / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def fmt(v, digits=3):
    if v is None:
        return "–"
    if isinstance(v, str):
        return v
    a = abs(v)
    if a >= 1e6:
        return f"{v / 1e6:.2f} M"
    if a >= 1e4:
        return f"{v / 1e3:.0f} k"
    if a >= 100:
        return f"{v:.0f}"
    return f"{v:.{digits}g}"


def summary(results: Path = RESULTS) -> str:
    """The table of the JSON files in ``results``."""

    def load(name):
        return _load(results, name)

    cl, nf, dev = load("closed_loop"), load("closed_loop_flag"), load("closed_loop_2dev")
    one, procs = load("closed_loop_1thread"), load("closed_loop_2proc")
    grad_one = load("gradient_1thread")
    scaling = load("gradient_scaling_1thread") or load("gradient_scaling")
    scaling_dev = load("gradient_scaling_2dev")
    scoring = load("evaluation")
    building = load("build")
    compiling = load("tuning_compile")
    peers, grad, tun, dfo, ceil = (
        load(n) for n in ("peers", "gradient", "tuning", "derivative_free", "ceiling")
    )
    screen = load("screen_time")
    lines = []
    m = (cl or {}).get("machine", {})
    lines.append(
        f"Machine: {m.get('cpu')}, {m.get('cores')} cores, jax {m.get('jax')}, "
        f"1-min load average when closed_loop.json was written {m.get('load_average_1min')}, "
        f"XLA_FLAGS `{m.get('xla_flags')}`."
    )
    lines.append("")
    lines.append("| measurement | B | road-steps/s (wall) | road-steps/CPU-s | compile s | note |")
    lines.append("|---|---|---|---|---|---|")

    def layout(row):
        # a sharded row's roads laid out before its timed calls (absent before session 29,
        # whose rows copied them in each call), and the copy that used to be timed
        laid, copy = row.get("layout_s"), row.get("copy_s")
        if laid is None:
            return ""
        note = f"roads laid out first ({laid * 1e3:.1f} ms)"
        return note if copy is None else f"{note}; copied device to device {copy * 1e3:.0f} ms"

    def add(label, row, note=""):
        lines.append(
            f"| {label} | {row.get('B', '–')} | {fmt(row.get('road_steps_per_s'))} | "
            f"{fmt(row.get('road_steps_per_cpu_s'))} | {fmt(row.get('compile_s'))} | "
            f"{note} |"
        )

    if cl:
        for r in cl["rows"]:
            if r.get("section") == "forward":
                extra = ""
                if r["row"] == "fast" and "flops_per_road_step" in r:
                    extra = f"{r['flops_per_road_step']:.0f} flops/step (XLA)"
                add(f"closed loop: {r['row']}", r, extra)
    if dev:
        for r in dev["rows"]:
            add("closed loop: fast, sharded over 2 host devices (1 per core)", r, layout(r))
    if one:
        for r in one["rows"]:
            if r.get("section") == "forward" and r["row"] == "fast":
                add("closed loop: fast, one XLA CPU thread (--cpu-threads 1)", r)
    if procs:
        for r in procs["rows"]:
            add(
                "closed loop: fast, 2 processes (jax.distributed), 1 pinned core each", r, layout(r)
            )
    if cl and nf:
        base = {r["B"]: r for r in cl["rows"] if r["row"] == "fast"}
        for r in nf["rows"]:
            if r["row"] == "fast" and r["B"] in base:
                ratio = r["road_steps_per_s"] / base[r["B"]]["road_steps_per_s"]
                add(
                    "closed loop: fast, with --xla_cpu_use_fusion_emitters=false",
                    r,
                    f"{ratio:.2f}x the default's wall rate",
                )
    if peers:
        for r in peers["rows"]:
            if not r["row"].startswith("(c)"):
                add(
                    r["row"],
                    r,
                    f"suspjax.fast is {r['fast_speedup_cpu']:.0f}x faster (CPU-s, same process)",
                )
    lines.append("")
    if grad:
        lines.append(
            "| gradient of the tuning cost | B × s | grad / forward | "
            "grad / fast forward | grad compile s | compile CPU s | temp MiB |"
        )
        lines.append("|---|---|---|---|---|---|---|")
        for r in grad["rows"]:
            cpu = r.get("grad_compile_cpu_s")
            lines.append(
                f"| {r['row']} | {r['B']} × {r['duration_s']:.0f} | "
                f"{r['grad_over_forward']:.2f} | {r['grad_over_fast_forward']:.2f} | "
                f"{r['grad_compile_s']:.1f} | {fmt(cpu)} | {r['grad_temp_MiB']:.1f} |"
            )
        for label, g in (("default thread pool", grad), ("one thread", grad_one)):
            for ab in (g or {}).get("interleaved", []):
                ratios = ", ".join(
                    f"{k} {v:.2f}" for k, v in ab["grad_over_forward"].items() if k != "forward"
                )
                lines.append(
                    f"\nInterleaved A/B ({label}, {ab['B']} × {ab['duration_s']:.0f} s, minimum "
                    f"CPU s of {ab['repeats']}): forward {ab['min_cpu_s']['forward'] * 1e3:.1f} "
                    f"ms; grad / forward: {ratios}."
                )
        for r in grad.get("tuning_step_compile", []):
            lines.append(
                f"\nCompile of the whole tuning step ({r['loss']} loss, compiler_options="
                f"{r.get('compiler_options', 'XLA defaults')}): {r['compile_s']:.1f} s wall, "
                f"{r['compile_cpu_s']:.1f} CPU s (load {r['load']:.1f})"
                + (f"; one step {r['step_s'] * 1e3:.1f} ms." if "step_s" in r else ".")
            )
        lines.append("")
    if scaling:
        lines.append(
            "| gradient against the batch (make_loss defaults, XLA_FLAGS) | B × s | "
            "grad / forward | launches ratio | operations ratio | grad ns per launch |"
        )
        lines.append("|---|---|---|---|---|---|")
        for r in scaling["rows"]:
            lines.append(
                f"| {r['xla_flags']} | {r['B']} × {r['duration_s']:.0f} | "
                f"{r['measured_ratio']:.2f} | {r['launches_ratio']:.2f} | "
                f"{r['ops_ratio']:.2f} | {r['gradient_ns_per_launch']:.0f} |"
            )
        lines.append("")
    if scaling_dev:
        lines.append(
            "| gradient against the batch, sharded over 2 host devices | B × s | "
            "grad / forward (wall) | forward wall s | gradient wall s | forward road-steps/s |"
        )
        lines.append("|---|---|---|---|---|---|")
        for r in scaling_dev["rows"]:
            lines.append(
                f"| {r['xla_flags']} | {r['B']} × {r['duration_s']:.0f} | "
                f"{r['measured_ratio']:.2f} | {fmt(r['forward_wall_s'])} | "
                f"{fmt(r['gradient_wall_s'])} | {fmt(r['forward_road_steps_per_s'])} |"
            )
        lines.append("")
    if tun:
        lines.append(
            "| tuning configs/front_axle.yaml (FLC) | steps | stop | wall s | "
            "s/step | held-out cost (seed "
            f"{tun['seed_heldout_cost']:.3f}) |"
        )
        lines.append("|---|---|---|---|---|---|")
        for r in tun["rows"]:
            wall = fmt(r["wall_s"])
            if "extrapolated_wall_s_to_same_steps" in r:
                wall += (
                    f" ({r['steps']} steps; {fmt(r['extrapolated_wall_s_to_same_steps'])} "
                    "extrapolated to the same steps)"
                )
            lines.append(
                f"| {r['row']} | {r['steps']} | {r['stopped']} | {wall} | "
                f"{r['per_step_s']:.3f} | {r['heldout_cost']:.4f} |"
            )
        lines.append("")
    if screen:
        lines.append(
            "| configs/front_axle_screen.yaml's screen (FLC) | starts × steps | wall s | "
            "1st step (compile) s | s/step, all starts | kept, held-out cost |"
        )
        lines.append("|---|---|---|---|---|---|")
        for r in screen["rows"]:
            lines.append(
                f"| {r['row']} | {r['starts']} × {r['steps']} | {fmt(r['wall_s'])} | "
                f"{fmt(r['first_step_s'])} | {r['per_step_all_starts_s']:.3f} | "
                f"{r['winner']}, {r['kept_heldout_cost']:.4f} |"
            )
        lines.append(f"Stacked: {screen['summary']['speedup']:.2f}x less wall time (medians).")
        lines.append("")
    if dfo and "seeds" in dfo:  # several CMA-ES seeds, both tuners scored alike
        every = dfo["options"]["score_every"]
        lines.append(
            f"Derivative-free ({dfo['optimiser']}, {dfo['dimension']} parameters, population "
            f"{dfo['popsize']}, {len(dfo['seeds'])} seeds, held-out scored "
            + (
                "after every step or generation"
                if every == 1
                else f"every {every} steps or generations"
            )
            + "): simulations to first "
            "reach a held-out cost, against the gradient tuner's (its final held-out cost "
            f"{dfo['target_heldout_cost']:.4f}, from the seed FLC's "
            f"{dfo['seed_heldout_cost']:.4f})."
        )
        lines.append("")
        lines.append(
            "| fraction of the gradient tuner's improvement | held-out cost | gradient tuner "
            "| CMA-ES seeds reaching it | CMA-ES / gradient: min | median | max |"
        )
        lines.append("|---|---|---|---|---|---|---|")
        for lv in dfo["levels"]:
            lines.append(
                f"| {lv['fraction']:g} | {lv['heldout_cost']:.4f} | "
                f"{lv['gradient_simulations']} | {lv['reached']} | {fmt(lv['ratio_min'])} | "
                f"{fmt(lv['ratio_median'])} | {fmt(lv['ratio_max'])} |"
            )
        lines.append("")
        if dfo.get("tuner_streams"):
            lines.append(
                "| gradient tuner's road stream | its final held-out cost | its simulations "
                "to it | CMA-ES seeds reaching it | CMA-ES / gradient: min | median | max | "
                "median at 99 % | CMA-ES "
                f"at {dfo['at_multiple']}x at or below it |"
            )
            lines.append("|---|---|---|---|---|---|---|---|---|")
            for st in dfo["tuner_streams"]:
                lines.append(
                    f"| {st['stream']} | {st['heldout_cost']:.4f} | "
                    f"{st['simulations_to_target']} | {st['reached']} | {fmt(st['ratio_min'])} | "
                    f"{fmt(st['ratio_median'])} | {fmt(st['ratio_max'])} | "
                    f"{fmt(st['ratio_median_99'])} | {st['better']} |"
                )
            lines.append("")
        lines.append(
            f"With {dfo['at_multiple']}x the gradient tuner's simulations, CMA-ES's mean scores "
            f"{dfo['heldout_at_multiple_median']:.4f} (the median over the seeds of their last "
            f"5 scores), at or below the gradient tuner's (the mean of its last 5, "
            f"{dfo['gradient']['heldout_last5']:.4f}) in "
            f"{dfo['seeds_better_at_multiple']} of {len(dfo['seeds'])} seeds."
        )
        lines.append("")
    elif dfo:  # one seed (runs 1-26)
        reached = dfo["simulations_to_target"]
        lines.append(
            f"Derivative-free ({dfo['optimiser']}, {dfo['dimension']} parameters, population "
            f"{dfo['popsize']}): target held-out cost {dfo['target_heldout_cost']:.4f} (the "
            f"gradient tuner's, {dfo['gradient_simulations']} closed-loop simulations): "
            + (
                f"reached after {reached} simulations, {dfo['ratio_vs_gradient']:.1f}x more."
                if reached
                else f"not reached within {dfo['budget_simulations']} simulations (> "
                f"{dfo['ratio_vs_gradient']:.0f}x), best {dfo['best_heldout']:.4f}."
            )
        )
        lines.append("")
    if scoring:
        lines.append(
            f"| scoring {scoring['config']} (evaluate) | entries | controller objects | "
            "XLA compiles | XLA compile s | evaluate s |"
        )
        lines.append("|---|---|---|---|---|---|")
        for r in scoring["rows"]:
            lines.append(
                f"| compiled {r['mode']} | {r['entries']} | {r['controller_objects']} | "
                f"{r['compiles']} | {r['compile_s']:.1f} | {r['wall_s']:.1f} |"
            )
        same = "identical" if scoring["metrics_identical"] else "NOT identical"
        lines.append(f"\nMetrics of the two modes: {same}.")
        lines.append("")
    if building:
        lines.append(
            "| building a config (build_all) | suspjax | LQR designs | XLA compiles | "
            "XLA compile s | build_all s |"
        )
        lines.append("|---|---|---|---|---|---|")
        for r in building["rows"]:
            lines.append(
                f"| {r['config']} | {r['code']} | {r['lqr_designs']} | {r['compiles']} | "
                f"{r['compile_s']:.1f} | {r['wall_s']:.1f} |"
            )
        lines.append("")
    if compiling:
        lines.append(
            "| compiling the tuning step (fresh processes, median) | suspjax | processes | "
            "trace s | lower s | XLA s | total s (range) | step |"
        )
        lines.append("|---|---|---|---|---|---|---|---|")
        for r in compiling["rows"]:
            lines.append(
                f"| front axle FLC, 16 × 3 s | {r['code']} | {r['rounds']} | "
                f"{r['trace_s']:.2f} | {r['lower_s']:.2f} | {r['xla_s']:.2f} | "
                f"{r['total_s']:.2f} ({r['total_range']}) | {r['step_s'] * 1e3:.1f} ms |"
            )
        lines.append("")
    if ceil and cl:
        fast_rows = {r["B"]: r for r in cl["rows"] if r["row"] == "fast"}
        lines.append(
            f"Ceiling: float32 matrix product {ceil['matmul_GFLOP_per_s']:.0f} GFLOP/s "
            "(both cores)."
        )
        for b, r in sorted(fast_rows.items()):
            if "flops_per_road_step" in r:
                achieved = r["flops_per_road_step"] * r["road_steps_per_s"] / 1e9
                lines.append(
                    f"- B = {b}: {r['flops_per_road_step']:.0f} flops per road-step x "
                    f"{fmt(r['road_steps_per_s'])} road-steps/s = {achieved:.1f} "
                    f"GFLOP/s, {100 * achieved / ceil['matmul_GFLOP_per_s']:.1f} % of "
                    "the matrix-product ceiling"
                )
        mem = [r for r in cl["rows"] if r["B"] == 8192 and "memory" in r]
        for r in mem:
            mm = r["memory"]
            lines.append(
                f"- memory, 8192 roads x 5 s, {r['row']}: arguments (the roads) "
                f"{mm['argument_MiB']:.0f} MiB, outputs {mm['output_MiB']:.1f} MiB, "
                f"XLA temporaries {mm['temp_MiB']:.1f} MiB"
            )
        lines.append(
            f"- peak RSS of the closed-loop benchmark process: {cl.get('peak_rss_MiB', 0):.0f} MiB"
        )
    return "\n".join(lines) + "\n"


def main():
    import argparse

    parser = argparse.ArgumentParser(
        description="Run every benchmark (each in its own process; writes "
        "benchmarks/results/*.json) and print/write the summary table (summary.md).",
        allow_abbrev=False,
    )
    parser.add_argument("--quick", action="store_true", help="shorter runs, fewer repeats")
    parser.add_argument(
        "--summary", action="store_true", help="only rebuild summary.md from the JSON files"
    )
    parser.add_argument(
        "--results",
        metavar="DIR",
        help=f"the folder for every job's JSON file and summary.md (default: ${RESULTS_ENV} "
        f"if set, else benchmarks/results; now {RESULTS}): a run of its own, leaving the "
        "files of earlier runs as they are",
    )
    args = parser.parse_args()
    results = RESULTS if args.results is None else Path(args.results).resolve()
    if results.exists() and not results.is_dir():
        parser.error(f"--results {args.results}: exists and is not a folder")
    quick = args.quick
    if not args.summary:
        results.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, **{RESULTS_ENV: str(results)})
        print(f"results: {results}", flush=True)
        for script, job_args in JOBS:
            cmd = [sys.executable, str(HERE / script), *job_args, *(["--quick"] if quick else [])]
            t0 = time.perf_counter()
            print(f"== {script} {' '.join(job_args)}", flush=True)
            done = subprocess.run(cmd, cwd=HERE, env=env)
            print(
                f"== {script}: exit {done.returncode} in {time.perf_counter() - t0:.0f} s",
                flush=True,
            )
    text = summary(results)
    (results / "summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
