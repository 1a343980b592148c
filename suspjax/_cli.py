"""Shared plumbing of the ``python -m suspjax.*`` entry points: errors and exit codes.

Exit status: 0 success, 2 bad config or arguments (one line naming the key, the
value and what is allowed; no traceback unless ``--debug``), 3 a run diverged
(outputs for every other run are still written), 130 interrupted.
"""

from __future__ import annotations

import sys
import traceback
from collections.abc import Callable

from suspjax.schema import ConfigError

EXIT_CONFIG = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


def run_main(main: Callable[[], int], debug: bool) -> int:
    """Call ``main`` and map failures to exit statuses and one-line messages."""
    try:
        return main()
    except ConfigError as err:
        if debug:
            traceback.print_exc()
        print(f"config error: {err}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def enable_dtype(dtype: str) -> None:
    """Switch JAX to 64-bit before any array is made, when the config asks for float64."""
    if dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
