"""``python -m suspjax.reproduce``: see :mod:`suspjax.reproduce.cli`."""

import sys

from suspjax.reproduce.cli import main

sys.exit(main())
