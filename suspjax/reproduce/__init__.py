"""``python -m suspjax.reproduce [--out DIR] [--doc FILE] [CONFIG ...]``: rerun the seed documents.

Runs every config in ``configs/reproduce/`` (or the ones named) through the library —
:func:`suspjax.config.load_config`, :func:`suspjax.build.build_all`,
:func:`suspjax.evaluate.evaluate` — and writes into DIR (default ``docs/figures``):

* figures laid out like the seeds' (the thesis's Figs. 6.2–6.16: road, sprung-mass
  displacement and velocity and control force, left and right, controllers overlaid;
  paper 001's Figs. 4–7: body displacement, body acceleration, suspension deflection and
  control force), plus two sensitivity figures for the paper's open parameters;
* ``reproduction.json``: every number used — per config the metrics of
  :func:`~suspjax.evaluate.evaluate`, derived step-response numbers computed here from
  the simulated signals (:func:`derived_metrics`), facts about the controllers (LQR gains
  and closed-loop eigenvalues, the FLC's local stiffness and damping), and every claim of
  the seeds with its checks and verdict (:func:`evaluate_claims`);

and renders ``docs/REPRODUCTION.md`` from that JSON (``--doc``), so that every number in
the document is one of the JSON's. ``--claims-only`` re-evaluates the claims and re-renders
the document from an existing JSON without simulating (no figures). Neither file records
when, where or how long the command ran (the run time is printed instead), so a rerun on the
same machine leaves both unchanged.

A claim's verdict is mechanical: *holds* when every check holds, *does not hold* when none
does, *holds partly* otherwise. Sensitivity rows (other readings of what the seeds leave
open) are reported beside the checks and do not change the verdict.
"""

from suspjax.reproduce.checks import ALIKE_PCT, FASTER_FACTOR, Claim, Numbers
from suspjax.reproduce.claims import all_claims, evaluate_claims
from suspjax.reproduce.cli import main
from suspjax.reproduce.figures import paper_figure, thesis_figure, write_figures
from suspjax.reproduce.markdown import COMMAND, render_markdown
from suspjax.reproduce.runs import (
    BAND,
    CONFIG_DIR,
    Run,
    config_paths,
    controller_facts,
    derived_metrics,
    run_config,
    summarise,
)
from suspjax.reproduce.seeds import CASES, CORNERS, PAPER_MAIN_SCENARIO, THESIS_FIGURES

__all__ = [
    "ALIKE_PCT",
    "BAND",
    "CASES",
    "COMMAND",
    "CONFIG_DIR",
    "CORNERS",
    "FASTER_FACTOR",
    "PAPER_MAIN_SCENARIO",
    "THESIS_FIGURES",
    "Claim",
    "Numbers",
    "Run",
    "all_claims",
    "config_paths",
    "controller_facts",
    "derived_metrics",
    "evaluate_claims",
    "main",
    "paper_figure",
    "render_markdown",
    "run_config",
    "summarise",
    "thesis_figure",
    "write_figures",
]
