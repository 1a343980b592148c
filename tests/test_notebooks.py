"""The notebooks in notebooks/ run top to bottom in their quick setting, and are committed clean.

Each notebook reads ``SUSPJAX_QUICK``: ``1`` selects tiny grids, short roads and a few tuning
steps (what this test runs, with nbclient, in a fresh kernel of the current interpreter);
unset, the full setting users run. In the quick setting nearly all the time is XLA
compilation, so the kernels run with JAX's ``jax_disable_most_optimizations`` (faster
compiles, slower code, which these tiny runs do not notice) and inherit the suite's
persistent compilation cache (tests/conftest.py), so that the computations two notebooks have
in common compile once. The committed files carry no outputs, so that diffs stay readable;
to strip a notebook after running it in Jupyter:

    python -c "import nbformat as n, sys; p = sys.argv[1]; nb = n.read(p, 4); \\
    [c.update(outputs=[], execution_count=None) for c in nb.cells if c.cell_type == 'code']; \\
    n.write(nb, p)" notebooks/NAME.ipynb
"""

import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
#: Seconds a single cell may take in the quick setting before the test fails.
CELL_TIMEOUT = 600


def test_the_four_notebooks_exist():
    names = [p.stem for p in NOTEBOOKS]
    assert len(names) >= 4, names
    for topic in ("passive", "pareto", "fault", "fuzzy"):
        assert any(topic in name for name in names), (topic, names)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_clean_and_framed(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    for cell in code:
        assert cell.outputs == [] and cell.execution_count is None, (
            f"{path.name}: outputs are committed; strip them (see this file's docstring)"
        )
    # It opens with its question and ends with what it found, and has the quick switch.
    assert nb.cells[0].cell_type == "markdown" and "**Question" in nb.cells[0].source
    assert nb.cells[-1].cell_type == "markdown" and "What we found" in nb.cells[-1].source
    assert "PLACEHOLDER" not in nb.cells[-1].source
    assert any('os.environ.get("SUSPJAX_QUICK", "0") == "1"' in c.source for c in code)
    # No module beside the notebooks is imported: they run from the repo root or notebooks/.
    for cell in code:
        for line in cell.source.splitlines():
            if line.startswith(("import ", "from ")):
                module = line.split()[1].split(".")[0]
                assert not (NOTEBOOK_DIR / f"{module}.py").exists(), (path.name, line)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_runs_in_the_quick_setting(path, monkeypatch):
    monkeypatch.setenv("SUSPJAX_QUICK", "1")
    monkeypatch.setenv("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    start = time.perf_counter()
    client.execute()  # raises CellExecutionError, with the cell and traceback, on any error
    elapsed = time.perf_counter() - start
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert figures, f"{path.name} drew no figure"
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "QUICK=True" in text, "the notebook did not pick up SUSPJAX_QUICK=1"
    print(f"{path.name}: {elapsed:.1f} s, {len(figures)} figures")
