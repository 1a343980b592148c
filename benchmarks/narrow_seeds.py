"""Write run 36's narrow-set seeds: the thesis FLC presets with some of the deflection
input's membership sets narrowed, as a params.json that a config loads (``params_from``).

Each entry is ``suspjax.controllers.fuzzy.thesis_params(preset)`` with the named sets'
σ (scaled-input units; at the preset's input scaling of 1, metres of deflection) replaced:
NB, ZE and PB are the deflection's sets 0, 2 and 4. docs/PERFORMANCE.md's run 36 tunes
from them (benchmarks/results/run36/narrow_sets_a/, narrow_sets_b/).

With ``--pairs SIGMA``: instead, the thesis preset with each of the ten pairs of its
deflection sets narrowed to σ = SIGMA (scaled-input units, m at the preset's scaling), the
other three left as they are (docs/PERFORMANCE.md, run 37: is ZE with PB the one pair?).

    python benchmarks/narrow_seeds.py [FILE]   # default: results/run36/narrow_sets_seeds.json
    python benchmarks/narrow_seeds.py --pairs 0.03 [FILE]   # default: results/run37/pair_seeds.json
"""

from __future__ import annotations

import copy
import itertools
import sys
from pathlib import Path

from _common import setup  # noqa: I001

_argv = sys.argv[1:]
_pairs_at = _argv.index("--pairs") + 1 if "--pairs" in _argv else None
_args = [a for i, a in enumerate(_argv) if a.startswith("-") or i == _pairs_at]
setup(_args, doc=__doc__, options={"--pairs": 1})
PAIRS_SIGMA = None
if _pairs_at is not None:
    _value = _argv[_pairs_at] if _pairs_at < len(_argv) else None
    try:
        PAIRS_SIGMA = float(_value)
    except (TypeError, ValueError):
        PAIRS_SIGMA = -1.0
    if not PAIRS_SIGMA > 0:  # also refuses nan
        raise SystemExit(f"--pairs: got {_value!r}; give the narrowed sets' sigma (> 0, m)")
FILE = Path(
    next(
        (a for i, a in enumerate(_argv) if not a.startswith("-") and i != _pairs_at),
        Path(__file__).parent
        / "results"
        / ("run37/pair_seeds.json" if PAIRS_SIGMA else "run36/narrow_sets_seeds.json"),
    )
)

from suspjax.controllers import fuzzy  # noqa: E402
from suspjax.io import write_json  # noqa: E402
from suspjax.params_file import to_json  # noqa: E402

#: The deflection's sets by index (the seeds' names use them).
SET_NAMES = ("nb", "ns", "ze", "ps", "pb")
NB, ZE, PB = (SET_NAMES.index(name) for name in ("nb", "ze", "pb"))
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


def pair_seeds(sigma: float) -> dict:
    """name -> (preset, {set index: σ}): the thesis preset with each pair of its deflection
    sets at ``sigma``."""
    return {
        f"thesis_{SET_NAMES[i]}_{SET_NAMES[j]}": ("thesis", {i: sigma, j: sigma})
        for i, j in itertools.combinations(range(len(SET_NAMES)), 2)
    }


def main():
    out = {}
    seeds = pair_seeds(PAIRS_SIGMA) if PAIRS_SIGMA else SEEDS
    for name, (preset, sigmas) in seeds.items():
        params = copy.deepcopy(to_json(fuzzy.thesis_params(preset)))
        for j, sigma in sigmas.items():
            params["widths"][0][j] = sigma
        out[name] = {"type": "fuzzy", "params": params}
    write_json(FILE, out)
    print(f"wrote {FILE} ({len(out)} seeds)")


if __name__ == "__main__":
    main()
