"""The benchmarks that read their options by hand refuse one they do not know.

A mistyped option (``--retain-memroy``) used to be ignored: the benchmark ran without it
and overwrote its results file. The scripts are not part of the package, so they are run
as a user runs them (a subprocess; the refusal comes before JAX is imported) and their
shared helper is loaded from its file.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.fixture(scope="module")
def common():
    spec = importlib.util.spec_from_file_location("_bench_common", BENCHMARKS / "_common.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("script", ["gradient.py", "closed_loop.py", "gradient_scaling.py"])
def test_a_mistyped_option_is_refused_by_name(script):
    out = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), "--cpu-threads", "1", "--retain-memroy"],
        capture_output=True,
        text=True,
        cwd=BENCHMARKS,
        timeout=120,
    )
    assert out.returncode == 2
    assert "'--retain-memroy': not an option of this benchmark" in out.stderr
    assert "--retain-memory" in out.stderr  # the allowed ones are listed
    assert not out.stdout  # nothing ran


def test_options_and_their_values_are_read_in_order(common, capsys):
    check = common.check_options
    # the options' values are skipped, whatever they look like (--xla-flags "--xla_...")
    check(
        ["--xla-flags", "--xla_cpu_x=true", "--rounds", "2", "--worker"],
        {
            "--xla-flags": 1,
            "--rounds": 1,
            "--worker": 0,
        },
    )
    check(["--child", "1024", "5.0", "--calls", "3", "--quick"], {"--child": 2, "--calls": 1})
    check([], {})
    for argv, options, bad in (
        (["--rounds", "2", "3"], {"--rounds": 1}, "'3'"),  # a stray value
        (["--worker", "x"], {"--worker": 0}, "'x'"),
        (["--quick", "-q"], {}, "'-q'"),
    ):
        with pytest.raises(SystemExit) as stop:
            check(argv, options)
        assert stop.value.code == 2, bad
        assert capsys.readouterr().err.startswith(f"{bad}: not an option"), bad
