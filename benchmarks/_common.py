"""Shared helpers of the benchmarks: XLA flags, timing, machine facts, JSON, tables.

Import this module *before* JAX: :func:`setup` sets ``XLA_FLAGS`` for this process only:
with ``--flag``, the internal ``--xla_cpu_use_fusion_emitters=false`` (not used by default:
docs/PERFORMANCE.md measures that it no longer helps the batched core), and with
``devices`` the number of host CPU devices; ``--cpu-threads N`` sizes XLA's CPU thread pool
(:func:`suspjax.runtime.limit_cpu_threads`; default: every CPU); ``--retain-memory`` sets
glibc to keep freed memory (:func:`suspjax.runtime.retain_freed_memory`).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The environment variable naming the folder the JSON results go to (``run_all.py
#: --results DIR`` sets it for its jobs: a whole run in a folder of its own, and the files
#: earlier runs left in ``benchmarks/results`` as they were).
RESULTS_ENV = "SUSPJAX_BENCHMARK_RESULTS"
RESULTS = Path(os.environ.get(RESULTS_ENV) or ROOT / "benchmarks" / "results").resolve()
FLAG = "--xla_cpu_use_fusion_emitters=false"
_STATE: dict = {}


def int_option(argv, name: str, minimum: int = 1) -> int | None:
    """The whole number (>= ``minimum``) after ``name`` in ``argv``, ``None`` when absent; a
    missing or bad value exits with a message naming the option."""
    if name not in argv:
        return None
    i = argv.index(name) + 1
    value = argv[i] if i < len(argv) else None
    try:
        number = int(value)
    except (TypeError, ValueError):
        number = None
    if number is None or number < minimum:
        raise SystemExit(f"{name}: got {value!r}; give a whole number >= {minimum}")
    return number


def int_list_option(argv, name: str, default: list[int]) -> list[int]:
    """The comma-separated distinct whole numbers after ``name`` in ``argv`` (``default``
    when absent); a missing or bad value exits with a message naming the option."""
    if name not in argv:
        return list(default)
    i = argv.index(name) + 1
    text = argv[i] if i < len(argv) else ""
    try:
        numbers = [int(part) for part in text.split(",")]
    except ValueError:
        numbers = []
    if not numbers or len(set(numbers)) != len(numbers):
        raise SystemExit(
            f"{name} {text!r}: allowed is a comma-separated list of distinct whole numbers "
            "(e.g. 1,2,3)"
        )
    return numbers


def without(argv: list[str], name: str) -> list[str]:
    """``argv`` without the option ``name`` and the value after it."""
    if name not in argv:
        return list(argv)
    i = argv.index(name)
    return argv[:i] + argv[i + 2 :]


def against_option(argv) -> str | None:
    """The folder after ``--against`` (another suspjax checkout, e.g. a ``git worktree`` of
    an earlier commit) as an absolute path, ``None`` when absent; a missing or bad value
    exits with a message naming the option."""
    if "--against" not in argv:
        return None
    i = argv.index("--against") + 1
    value = argv[i] if i < len(argv) else None
    if value is None or not os.path.isdir(value):
        raise SystemExit(f"--against: give the folder of a suspjax checkout (got {value!r})")
    return os.path.abspath(value)


def seed_from_option(argv) -> tuple[str, str] | None:
    """``(file, entry)`` after ``--seed-from`` (a params.json, as an absolute path, and the
    name of one of its entries: the FLC seed that benchmarks/tuning.py's ``setup_config``
    loads instead of the thesis preset), ``None`` when absent; a missing value or file
    exits with a message naming the option (the entry is checked when the config loads)."""
    if "--seed-from" not in argv:
        return None
    i = argv.index("--seed-from") + 1
    file, entry = (argv[i : i + 2] + [None, None])[:2]
    if file is None or entry is None or entry.startswith("-") or not os.path.isfile(file):
        raise SystemExit(
            f"--seed-from: got {argv[i : i + 2]!r}; give a params.json file that exists "
            "and the name of one of its entries (--seed-from FILE ENTRY)"
        )
    return os.path.abspath(file), entry


def xla_flags_option(argv) -> list[str]:
    """The extra ``XLA_FLAGS`` settings after ``--xla-flags`` (``";"``-separated, one per
    variant), ``[]`` when absent; a missing value exits with a message naming the option."""
    if "--xla-flags" not in argv:
        return []
    i = argv.index("--xla-flags") + 1
    if i >= len(argv):
        raise SystemExit('--xla-flags: give the extra XLA_FLAGS of each variant, ";"-separated')
    return [f.strip() for f in argv[i].split(";") if f.strip()]


def xla_flags_env(flags: str) -> dict:
    """This process's environment with ``flags`` appended to its ``XLA_FLAGS``, for a worker
    (XLA reads its flags once per process)."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + flags).strip()
    return env


def commit_of(path: str) -> str:
    """The short commit of the git checkout at ``path`` (``path`` itself where it is none)."""
    import subprocess

    rev = subprocess.run(
        ["git", "-C", path, "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    return rev.stdout.strip() if rev.returncode == 0 else path


def checkout_worker(cmd: list[str], path: str | None, env: dict | None = None) -> dict | None:
    """:func:`worker` importing the ``suspjax`` of the checkout at ``path`` (put first on
    ``PYTHONPATH``; ``None``: the one this interpreter finds). Exits when the worker
    imported another one: its result's ``"suspjax"`` is the module's file."""
    env = dict(os.environ if env is None else env)
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [path, env.get("PYTHONPATH")]))
    result = worker(cmd, env)
    if result is not None and path is not None and not result["suspjax"].startswith(path + os.sep):
        raise SystemExit(f"{path}: the worker imported {result['suspjax']}")
    return result


def worker(cmd: list[str], env: dict | None = None) -> dict | None:
    """Run a benchmark's worker process; its result is the JSON on its last stdout line
    (``None``, after echoing the end of its stderr, when it failed)."""
    import subprocess

    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode:
        sys.stderr.write(out.stderr[-4000:])
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


#: The options :func:`setup` reads in every benchmark, each with the number of values after it.
COMMON_OPTIONS = {"--flag": 0, "--quick": 0, "--cpu-threads": 1, "--retain-memory": 0}


def check_options(argv, options: dict[str, int]) -> None:
    """Exit naming the first argument of ``argv`` that is neither one of ``options`` (the
    script's own, each with the number of values after it) nor of :data:`COMMON_OPTIONS`:
    a script that reads its options by hand would otherwise ignore a mistyped one and run
    the benchmark without it (``--retain-memroy``), writing its results file."""
    allowed = {**COMMON_OPTIONS, **options}
    i = 0
    while i < len(argv):
        if argv[i] not in allowed:
            print(
                f"{argv[i]!r}: not an option of this benchmark; its options: "
                f"{', '.join(sorted(allowed))} (-h: its usage)",
                file=sys.stderr,
            )
            raise SystemExit(2)  # a usage error, as argparse's
        i += 1 + allowed[argv[i]]


def _split_common(arg: str) -> list[str]:
    """``["--cpu-threads", "1"]`` for ``"--cpu-threads=1"`` (a common option with a value
    written as argparse also accepts it), ``[arg]`` otherwise."""
    name, eq, value = arg.partition("=")
    return [name, value] if eq and COMMON_OPTIONS.get(name) == 1 else [arg]


def exit_on_help(argv, doc: str | None, options: dict[str, int] | None = None) -> None:
    """With ``-h`` / ``--help`` in ``argv`` and a ``doc`` (the script's docstring, its usage):
    print it and exit, before anything runs or writes a results file. With ``options``:
    then refuse an argument that is not one of them (:func:`check_options`)."""
    if doc is not None and ("-h" in argv or "--help" in argv):
        print(doc.strip())
        raise SystemExit(0)
    if options is not None:
        check_options(argv, options)


def setup(
    argv=None,
    *,
    devices: int | None = None,
    doc: str | None = None,
    options: dict[str, int] | None = None,
) -> dict:
    """Parse ``--flag`` / ``--quick`` / ``--cpu-threads N`` / ``--retain-memory`` from
    ``argv``, set ``XLA_FLAGS``, the allocator and the CPU thread pool (before JAX).

    ``doc``, ``options``: for scripts that read their options by hand (no ``argparse``):
    ``-h`` / ``--help`` prints ``doc`` (the script's docstring) and exits, instead of
    running the whole benchmark and overwriting its results file; an argument that is not
    one of ``options`` (the script's own, each with the number of values after it) or of
    :data:`COMMON_OPTIONS` is refused (:func:`exit_on_help`)."""
    argv = sys.argv[1:] if argv is None else argv
    if _STATE:  # already set up in this process (a benchmark importing another)
        return dict(_STATE)
    exit_on_help(argv, doc, options)
    # an argparse script accepts "--cpu-threads=1": read it as this function reads options
    argv = [part for a in argv for part in _split_common(a)]
    use_flag = "--flag" in argv
    flags = os.environ.get("XLA_FLAGS", "").split()
    if use_flag and FLAG not in flags:
        flags.append(FLAG)
    if devices:
        flags.append(f"--xla_force_host_platform_device_count={devices}")
    os.environ["XLA_FLAGS"] = " ".join(flags)
    if "jax" in sys.modules:
        raise RuntimeError("benchmarks._common.setup must run before JAX is imported")
    retain = "--retain-memory" in argv
    if retain:  # before JAX starts its threads (suspjax.runtime)
        from suspjax.runtime import retain_freed_memory

        if not retain_freed_memory():
            raise SystemExit("--retain-memory: needs glibc")
    threads = None
    if "--cpu-threads" in argv:
        # XLA's CPU pool is sized when JAX starts: limit it now (suspjax.runtime)
        from suspjax.runtime import limit_cpu_threads

        threads = limit_cpu_threads(int_option(argv, "--cpu-threads"))
    _STATE.update(
        {
            "xla_flag": use_flag,
            "quick": "--quick" in argv,
            "xla_flags": os.environ["XLA_FLAGS"],
            "cpu_threads": threads,
            "retain_memory": retain,
        }
    )
    return dict(_STATE)


def threads_suffix() -> str:
    """``"_1thread"`` (etc.) for result files of a ``--cpu-threads`` run, else ``""``."""
    threads = _STATE.get("cpu_threads")
    return f"_{threads}thread" if threads else ""


def machine() -> dict:
    """The facts a reader needs to compare numbers across machines."""
    import jax

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": __import__("jaxlib").__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "cpu_threads": _STATE.get("cpu_threads"),
        "retain_memory": _STATE.get("retain_memory", False),
    }


def block(x):
    import jax

    return jax.block_until_ready(x)


def alternate(programs: dict, calls: int, clock=time.perf_counter) -> tuple[dict, dict]:
    """Programs compared in one process: ``programs`` maps a key to ``(fn, args)``; after one
    warm-up call each, ``calls`` rounds call every program once in turn. Returns each key's
    minimum time (``clock``: wall by default, ``time.process_time`` for CPU) and its output,
    so what the process and the machine do to all of them cancels."""
    (best,), out = alternate_clocks(programs, calls, (clock,))
    return best, out


def alternate_clocks(programs: dict, calls: int, clocks) -> tuple[tuple[dict, ...], dict]:
    """:func:`alternate` read on several ``clocks`` at once (e.g. ``(time.perf_counter,
    time.process_time)``): each key's minimum under each clock, one dict per clock, and its
    output."""
    best = tuple(dict.fromkeys(programs, float("inf")) for _ in clocks)
    out = {}
    for fn, args in programs.values():
        block(fn(*args))
    for _ in range(calls):
        for key, (fn, args) in programs.items():
            starts = [clock() for clock in clocks]
            out[key] = block(fn(*args))
            for b, clock, t0 in zip(best, clocks, starts, strict=True):
                b[key] = min(b[key], clock() - t0)
    return best, out


def abs_sum(tree) -> float:
    """Σ|x| over a pytree's leaves: equal sums say two programs computed the same."""
    import jax
    import jax.numpy as jnp

    return float(sum(jnp.sum(jnp.abs(x)) for x in jax.tree.leaves(tree)))


def timed(fn, *args, repeats: int = 3, warmup: int = 1, barrier=None) -> dict:
    """Median wall and process-CPU seconds of ``fn(*args)`` over ``repeats`` (after warm-up).

    CPU seconds are reported because the machine is shared: when other processes hold the
    cores, wall time stretches while the CPU time this process needed stays close.
    ``barrier(tag)``, when given, runs before and after each timed call (inside the timing).
    """
    for _ in range(warmup):
        block(fn(*args))
    walls, cpus = [], []
    for _ in range(repeats):
        if barrier:
            barrier("start")
        c0, t0 = time.process_time(), time.perf_counter()
        block(fn(*args))
        if barrier:
            barrier("end")
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return _summary(walls, cpus)


def _summary(walls, cpus) -> dict:
    return {
        "wall_s": statistics.median(walls),
        "cpu_s": statistics.median(cpus),
        "walls": walls,
        "cpus": cpus,
    }


def timed_together(fn, *args, repeats: int = 3, warmup: int = 1) -> dict:
    """:func:`timed` over every process of a ``jax.distributed`` run: a barrier before and
    after each call, so a call's wall time runs until the slowest process is done (the
    largest over the processes is kept) and its CPU seconds are summed over the processes."""
    import numpy as np
    from jax.experimental import multihost_utils

    def barrier(tag):
        multihost_utils.sync_global_devices(f"timed_together: {tag}")

    mine = timed(fn, *args, repeats=repeats, warmup=warmup, barrier=barrier)
    every = multihost_utils.process_allgather(np.asarray([mine["walls"], mine["cpus"]]))
    # every: (processes, 2, repeats)
    return _summary(
        [float(w) for w in every[:, 0].max(axis=0)], [float(c) for c in every[:, 1].sum(axis=0)]
    )


def pin_to_cpu(worker: int) -> int:
    """Pin this process to one of the CPUs it may use (``worker`` modulo their number), before
    JAX starts: XLA's CPU thread pool then has one thread (suspjax.runtime). Returns the CPU."""
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[worker % len(allowed)]
    os.sched_setaffinity(0, {cpu})
    return cpu


def compile_timed(jitted, *args):
    """``(compiled, seconds)``: ``jitted.lower(*args).compile()`` timed."""
    compiled, wall, _ = compile_timed_cpu(jitted, *args)
    return compiled, wall


def compile_timed_cpu(jitted, *args):
    """``(compiled, wall s, process CPU s)`` of ``jitted.lower(*args).compile()``: compiling
    is single-threaded, so on a loaded machine its CPU seconds are the steadier number."""
    c0, t0 = time.process_time(), time.perf_counter()
    compiled = jitted.lower(*args).compile()
    return compiled, time.perf_counter() - t0, time.process_time() - c0


def compile_durations() -> list[float]:
    """A list that every later XLA compile of this process appends its seconds to
    (``jax.monitoring``; the count is the number of programs compiled)."""
    import jax

    durations: list[float] = []

    def listener(event, duration, **_):
        if event == "/jax/core/compile/backend_compile_duration":
            durations.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listener)
    return durations


def first_reaching(curve: list[dict], cost: float) -> int | None:
    """The ``simulations`` of the first entry of a scored tuner run (a list of dicts with
    ``simulations`` and ``heldout_cost``, as derivative_free.py writes them) at or below
    ``cost`` (None: never)."""
    return next((c["simulations"] for c in curve if c["heldout_cost"] <= cost), None)


def heldout_by(history: list[dict], simulations: int) -> list[float]:
    """The held-out scores of a scored tuner run made within ``simulations``."""
    return [h["heldout_cost"] for h in history if h["simulations"] <= simulations]


def write_json(name: str, payload: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(payload, indent=2, default=float) + "\n")
    return path


def table(rows: list[dict], columns: list[tuple[str, str]]) -> str:
    """A markdown table: ``columns`` = ``[(key, header)]``; numbers formatted compactly."""

    def fmt(v):
        if v is None:
            return "–"
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            if v == 0:
                return "0"
            a = abs(v)
            if a >= 1e6:
                return f"{v / 1e6:.2f} M"
            if a >= 1e3:
                return f"{v / 1e3:.1f} k"
            if a >= 10:
                return f"{v:.1f}"
            if a >= 0.01:
                return f"{v:.3g}"
            return f"{v:.2e}"
        return str(v)

    head = "| " + " | ".join(h for _, h in columns) + " |"
    rule = "|" + "|".join("---" for _ in columns) + "|"
    body = ["| " + " | ".join(fmt(r.get(k)) for k, _ in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
