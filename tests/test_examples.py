"""The README's example is the file examples/quickstart.py, and it runs."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_block_is_the_example_file():
    readme = (ROOT / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    body = (ROOT / "examples" / "quickstart.py").read_text().split('"""', 2)[2].lstrip("\n")
    assert block == body


def test_quickstart_runs():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "quickstart.py")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    costs = [float(m) for m in re.findall(r"cost (\d+\.\d+)", proc.stdout)]
    assert len(costs) == 5 and all(c > 0 for c in costs)
