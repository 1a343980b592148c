"""Every claim of the seeds, checked against the numbers of a run, with its verdict.

A claim's verdict is mechanical: *holds* when every check holds, *does not hold* when none
does, *holds partly* otherwise. Sensitivity rows are reported beside the checks and do not
change the verdict.
"""

from __future__ import annotations

from suspjax.reproduce.checks import Claim, Numbers, fill
from suspjax.reproduce.fault_claims import fault_claims
from suspjax.reproduce.paper_claims import paper_claims
from suspjax.reproduce.thesis_claims import thesis_claims


def all_claims() -> list[Claim]:
    """Every claim of the two seeds that suspjax checks, thesis first."""
    return thesis_claims() + fault_claims() + paper_claims()


def verdict(checks: list[dict]) -> str:
    """*holds*, *does not hold* or *holds partly*: how many of ``checks`` hold."""
    n = sum(c["holds"] for c in checks)
    if n == len(checks):
        return "holds"
    return "does not hold" if n == 0 else "holds partly"


def evaluate_claims(configs: dict, claims: list[Claim] | None = None) -> list[dict]:
    """Check every claim against the numbers (the ``configs`` part of the JSON).

    A claim whose configs are missing (a partial run) is skipped; a sensitivity row whose
    config is missing is left out.
    """
    d = Numbers(configs)
    out = []
    for claim in claims or all_claims():
        try:
            checks = claim.checks(d)
        except KeyError:  # a config or key of a partial run is missing
            continue
        try:
            sensitivity = claim.sensitivity(d)
        except KeyError:
            sensitivity = []
        try:
            note = fill(d, claim.note(d))
        except KeyError as err:
            note = f"(needs {err} from a fuller run)"
        out.append(
            {
                "id": claim.id,
                "seed": claim.seed,
                "source": claim.source,
                "quote": claim.quote,
                "setup": claim.setup,
                "figures": list(claim.figures),
                "checks": checks,
                "sensitivity": sensitivity,
                "verdict": verdict(checks),
                "note": note,
                "table": [
                    {
                        "config": config,
                        "scenarios": list(scenarios),
                        "controllers": list(controllers),
                        "columns": list(columns),
                    }
                    for config, scenarios, controllers, columns in claim.table
                    if d.has(config)
                ],
            }
        )
    return out
