"""The vocabulary the claims are written in: look-ups into the numbers, relations, claims.

A check is one relation ``lhs op rhs`` between numbers of the JSON, recorded with both
sides, where they came from and whether it holds.
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable
from typing import NamedTuple

from suspjax.reproduce.seeds import CORNERS

#: "Settles (much) faster", "much slower", "quickly": at least 10 % shorter settling time.
FASTER_FACTOR = 0.9
#: "Hardly any difference" (thesis §6.4–6.5): the largest gap between two sprung-mass
#: displacement traces, in % of the step height, below which two responses count as alike.
ALIKE_PCT = 5.0
#: The columns of a step-response table.
STEP_COLUMNS = ("settling_time", "overshoot", "rms_body_acc", "peak_body_acc", "peak_force")

_OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}


class Numbers:
    """Look-ups into the ``configs`` part of the JSON, by (config, scenario, controller, key).

    ``scenario`` ``"_facts"`` reads :func:`~suspjax.reproduce.runs.controller_facts`; a key
    found in the derived numbers is read there, otherwise in the library's metrics.
    """

    def __init__(self, configs: dict):
        self.configs = configs

    def has(self, config: str) -> bool:
        return config in self.configs

    def get(self, config: str, scenario: str, controller: str, key: str) -> float:
        entry = self.configs[config]
        if scenario == "_facts":
            return float(entry["facts"][controller][key])
        derived = entry["derived"].get(scenario, {}).get(controller, {})
        if key in derived:
            return float(derived[key])
        row = entry["metrics"][controller][scenario]
        if row.get("diverged"):
            raise ValueError(f"{controller} diverged on {config}/{scenario}")
        return float(row[key])


class Claim(NamedTuple):
    """A claim of a seed document and how it is checked.

    ``checks`` and ``sensitivity`` map the data (:class:`Numbers`) to check records;
    ``table`` lists ``(config, scenarios, controllers, metric base names)`` to show;
    ``note`` maps the data to the text under the verdict (with :func:`field` placeholders).
    """

    id: str
    seed: str
    source: str
    quote: str
    setup: str
    figures: tuple[str, ...]
    checks: Callable[[Numbers], list[dict]]
    table: tuple
    note: Callable[[Numbers], str]
    sensitivity: Callable[[Numbers], list[dict]] = lambda d: []


def value_check(
    label: str, lhs: float, op: str, rhs: float, lhs_ref: str, rhs_ref: str, **scaling: float
) -> dict:
    """The record of the relation ``lhs op rhs`` between two numbers already looked up."""
    return {
        "label": label,
        "lhs": float(lhs),
        "lhs_ref": lhs_ref,
        "op": op,
        "rhs": float(rhs),
        "rhs_ref": rhs_ref,
        **scaling,
        "holds": bool(_OPS[op](lhs, rhs)),
    }


def check(
    d: Numbers, label: str, lhs: tuple, op: str, rhs: tuple | float, factor: float = 1.0
) -> dict:
    """One relation ``lhs op factor·rhs``; refs are (config, scenario, controller, key)."""
    value = d.get(*lhs)
    if isinstance(rhs, tuple):
        raw = d.get(*rhs)
        rhs_ref = (f"{factor:g} × " if factor != 1.0 else "") + "/".join(rhs)
    else:
        raw = float(rhs)
        rhs_ref = "constant"
    return value_check(
        label,
        value,
        op,
        factor * raw,
        "/".join(lhs),
        rhs_ref,
        factor=factor,
        rhs_unscaled=raw,
    )


def _on_corners(d, config, scenario, label, lhs, op, rhs, corners, factor=1.0) -> list[dict]:
    """:func:`check` on each corner. ``lhs`` and ``rhs`` are ``(controller, metric base
    name)``, read as ``<base>_<corner>`` (``rhs`` may be a constant); ``label`` maps the
    corner to the check's label."""

    def ref(side, corner):
        controller, base = side
        return (config, scenario, controller, f"{base}_{corner}")

    return [
        check(
            d,
            label(corner),
            ref(lhs, corner),
            op,
            ref(rhs, corner) if isinstance(rhs, tuple) else rhs,
            factor,
        )
        for corner in corners
    ]


def faster(d, config, scenario, fast, slow, corners=CORNERS, key="settling_time"):
    """``fast``'s ``key`` below ``slow``'s on each corner: for settling times by at least
    10 % (:data:`FASTER_FACTOR`), for anything else (overshoot) strictly."""
    factor = FASTER_FACTOR if key.startswith("settling") else 1.0
    what = key.replace("_", " ")
    rel = f"≤ {factor:g} ×" if factor != 1.0 else "<"
    return _on_corners(
        d,
        config,
        scenario,
        lambda corner: f"{what} {corner}: {fast} {rel} {slow} ({scenario})",
        (fast, key),
        "<=" if factor != 1.0 else "<",
        (slow, key),
        corners,
        factor,
    )


def stable(d, config, scenario, controller, corners=CORNERS):
    """Settles inside the run: settling time < the run's length after the onset."""
    return _on_corners(
        d,
        config,
        scenario,
        lambda corner: f"{controller} settles within the run, {corner} ({scenario})",
        (controller, "settling_time"),
        "<",
        (controller, "run_after_onset"),
        corners,
    )


def alike(d, config, scenario, controller, corners=CORNERS):
    """Sprung-mass displacement within :data:`ALIKE_PCT` % of h of the two FLCs' on each corner."""
    return _on_corners(
        d,
        config,
        scenario,
        lambda corner: f"max |Δz_s| {corner} vs two FLCs ≤ {ALIKE_PCT:g} % of h ({scenario})",
        (controller, "max_diff_vs_flc_pct"),
        "<=",
        ALIKE_PCT,
        corners,
    )


_FIELD = re.compile(r"\{([^{}:/]+/[^{}:/]+/[^{}:/]+/[^{}:/]+)(?::([^{}]+))?\}")


def field(*ref: str, fmt: str = ".2f") -> str:
    """A ``{config/scenario/controller/key:fmt}`` placeholder for :func:`fill`."""
    return "{" + "/".join(ref) + ":" + fmt + "}"


def fill(d: Numbers, text: str) -> str:
    """Replace every ``{config/scenario/controller/key:fmt}`` in ``text`` by its number."""
    return _FIELD.sub(lambda m: format(d.get(*m.group(1).split("/")), m.group(2) or ".2f"), text)
