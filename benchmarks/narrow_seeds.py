"""Write run 36's narrow-set seeds: the thesis FLC presets with some of the deflection
input's membership sets narrowed, as a params.json that a config loads (``params_from``).

Each entry is ``suspjax.controllers.fuzzy.thesis_params(preset)`` with the named sets'
σ (scaled-input units; at the preset's input scaling of 1, metres of deflection) replaced:
NB, ZE and PB are the deflection's sets 0, 2 and 4. docs/PERFORMANCE.md's run 36 tunes
from them (benchmarks/results/run36/narrow_sets_a/, narrow_sets_b/).

    python benchmarks/narrow_seeds.py [FILE]   # default: results/run36/narrow_sets_seeds.json
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

from _common import setup  # noqa: I001

_args = [a for a in sys.argv[1:] if a.startswith("-")]
setup(_args, doc=__doc__, options={})
FILE = Path(
    next(
        (a for a in sys.argv[1:] if not a.startswith("-")),
        Path(__file__).parent / "results" / "run36" / "narrow_sets_seeds.json",
    )
)

from suspjax.controllers import fuzzy  # noqa: E402
from suspjax.io import write_json  # noqa: E402
from suspjax.params_file import to_json  # noqa: E402

#: The deflection's set indices.
NB, ZE, PB = 0, 2, 4
#: name -> (preset, {set index: σ}).
SEEDS = {
    "thesis_ze1cm": ("thesis", {ZE: 0.01}),
    "thesis_ze2cm": ("thesis", {ZE: 0.02}),
    "thesis_ze5cm": ("thesis", {ZE: 0.05}),
    "thesis_ze2cm_pb4cm": ("thesis", {ZE: 0.02, PB: 0.04}),
    "thesis_pb4cm": ("thesis", {PB: 0.04}),
    "thesis_nb4cm": ("thesis", {NB: 0.04}),
    "thesis_ze2cm_nb4cm": ("thesis", {ZE: 0.02, NB: 0.04}),
    "thesis_antisymmetric_pb4cm": ("thesis_antisymmetric", {PB: 0.04}),
}


def main():
    out = {}
    for name, (preset, sigmas) in SEEDS.items():
        params = copy.deepcopy(to_json(fuzzy.thesis_params(preset)))
        for j, sigma in sigmas.items():
            params["widths"][0][j] = sigma
        out[name] = {"type": "fuzzy", "params": params}
    write_json(FILE, out)
    print(f"wrote {FILE} ({len(out)} seeds)")


if __name__ == "__main__":
    main()
