"""Independent fuzzy-toolbox readers of the exported files, shared by the export tests
(tests/test_export.py) and the CLI tests (tests/test_cli.py).

* :func:`fuzzylite_exe` / :func:`fuzzylite_eval`: the fuzzylite command-line tool (Debian
  package ``fuzzylite``) on a ``.fis`` or FCL file::

      fuzzylite -i FILE -if {fis|fcl} -of fld -d INPUTS.fld -decimals 17 -dheader false
                -dinputs false

  (one output per line on stdout).
* :func:`fuzzylab_patched` / :func:`fuzzylab_eval`: fuzzylab's (pip) ``readfis`` +
  ``evalfis`` on a ``.fis``, its ``evalmf`` made to run under numpy >= 2.

A missing reader skips the test that asks for it.
"""

from __future__ import annotations

import contextlib
import importlib
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest


def fuzzylite_exe() -> str:
    """The fuzzylite command-line tool's path; skips the test when it is not on PATH."""
    exe = shutil.which("fuzzylite")
    if exe is None:
        pytest.skip("the fuzzylite command-line tool is not installed (apt-get install fuzzylite)")
    return exe


def fuzzylite_eval(exe: str, path: Path, fmt: str, x: np.ndarray, tmp_path: Path) -> np.ndarray:
    """fuzzylite's outputs at the rows of ``x`` (``(n, n_inputs)``) for the ``fmt`` (``"fis"``
    or ``"fcl"``) file ``path``; the inputs go through ``tmp_path / "inputs.fld"``."""
    data = tmp_path / "inputs.fld"
    data.write_text("\n".join(" ".join(repr(float(v)) for v in row) for row in x) + "\n")
    cmd = [exe, "-i", str(path), "-if", fmt, "-of", "fld", "-d", str(data)]
    cmd += ["-decimals", "17", "-dheader", "false", "-dinputs", "false"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert proc.returncode == 0 and len(lines) == len(x), proc.stdout + proc.stderr
    return np.array([float(v) for v in lines])


@contextlib.contextmanager
def fuzzylab_patched() -> Iterator:
    """fuzzylab, its evalfis made to run under numpy >= 2 (skips when it is not installed).

    fuzzylab 0.13's ``gaussmf`` returns a 1-element array, which ``evalfis`` stores into an
    array element; numpy 2 refuses ("setting an array element with a sequence"). The shim
    makes its ``evalmf`` return the scalar; parsing and inference stay fuzzylab's own. The
    patch is undone when the context exits.
    """
    lab = pytest.importorskip("fuzzylab", reason="fuzzylab (pip install fuzzylab) not installed")
    module = importlib.import_module("fuzzylab.evalfis")
    original = module.evalmf

    def evalmf_scalar(mf, x):
        value = np.asarray(original(mf, x), dtype=float)
        return float(value.reshape(-1)[0]) if value.size == 1 else value

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(module, "evalmf", evalmf_scalar)
        yield lab


def fuzzylab_eval(lab, path: Path, x: np.ndarray):
    """fuzzylab's ``readfis`` of ``path`` and its ``evalfis`` at the rows of ``x``:
    ``(fis, outputs)``. ``lab`` is the module from :func:`fuzzylab_patched`."""
    fis = lab.readfis(str(path))
    out = np.array([float(np.ravel(lab.evalfis(fis, row))[0]) for row in x])
    return fis, out
