"""``python -m suspjax.docs``: regenerate the generated reference pages in ``docs/``."""

from __future__ import annotations

import sys
from pathlib import Path

from suspjax.config import config_markdown
from suspjax.io import write_atomic


def main(argv=None) -> int:
    root = Path(argv[0]) if argv else Path("docs")
    write_atomic(root / "CONFIG.md", config_markdown())
    from suspjax.metrics import metrics_table_markdown

    write_atomic(root / "METRICS.md", metrics_table_markdown())
    print(f"wrote {root}/CONFIG.md and {root}/METRICS.md")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
