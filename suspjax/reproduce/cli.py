"""The command line of ``python -m suspjax.reproduce`` (see the package's docstring)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from suspjax._cli import EXIT_DIVERGED, run_main
from suspjax.config import load_config
from suspjax.io import write_atomic, write_json
from suspjax.reproduce.claims import evaluate_claims
from suspjax.reproduce.figures import write_figures
from suspjax.reproduce.markdown import COMMAND, render_markdown
from suspjax.reproduce.runs import Run, config_paths, run_config, summarise

DEFAULT_OUT = Path("docs/figures")
DEFAULT_DOC = Path("docs/REPRODUCTION.md")
JSON_NAME = "reproduction.json"


def parse_args(argv=None):
    import suspjax.reproduce

    parser = argparse.ArgumentParser(
        prog="python -m suspjax.reproduce", description=suspjax.reproduce.__doc__
    )
    parser.add_argument(
        "configs", nargs="*", help="config stems or paths (default: all of configs/reproduce)"
    )
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="figures and JSON folder")
    parser.add_argument(
        "--doc", default=str(DEFAULT_DOC), help="markdown report to write ('' to skip)"
    )
    parser.add_argument(
        "--claims-only",
        action="store_true",
        help="re-evaluate claims and re-render the report from the existing JSON (no runs)",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    return parser.parse_args(argv)


def _machine() -> str:
    import os
    import platform

    import jax

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{platform.machine()}, {cores} CPU cores, JAX {jax.__version__}"


def _run_all(names: list[str], out: Path) -> dict:
    """Run the configs, write the figures; the JSON's data without the claims."""
    import time

    import jax

    jax.config.update("jax_enable_x64", True)  # before any array; configs ask float64
    start = time.perf_counter()
    runs: dict[str, Run] = {}
    summaries: dict[str, dict] = {}
    for path in config_paths(names):
        cfg = load_config(path)
        print(f"running {path.name} ...", flush=True)
        run = run_config(path.stem, cfg)
        runs[path.stem] = run
        summaries[path.stem] = summarise(run, path)
    out.mkdir(parents=True, exist_ok=True)
    figures = write_figures(runs, out)
    # Run time and machine go to the console only: the JSON and the report stay the same
    # from one run to the next.
    print(f"ran {len(runs)} configs in {time.perf_counter() - start:.0f} s on {_machine()}")
    return {"command": COMMAND, "figures": figures, "configs": summaries}


def main(argv=None) -> int:
    args = parse_args(argv)

    def body() -> int:
        out = Path(args.out)
        json_path = out / JSON_NAME
        if args.claims_only:
            data = json.loads(json_path.read_text())
        else:
            data = _run_all(args.configs, out)
        data["claims"] = evaluate_claims(data["configs"])
        write_json(json_path, data)
        if args.doc:
            write_atomic(args.doc, render_markdown(data))
        for claim in data["claims"]:
            print(f"{claim['id']:>5}  {claim['verdict']:<14} {claim['source']}")
        print(f"wrote {json_path}" + (f" and {args.doc}" if args.doc else ""))
        diverged = [m for e in data["configs"].values() for m in e["divergences"]]
        for message in diverged:
            print("diverged: " + message, file=sys.stderr)
        return EXIT_DIVERGED if diverged else 0

    return run_main(body, args.debug)
