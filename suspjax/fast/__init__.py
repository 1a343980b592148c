"""The batched closed-loop core: fast forward and gradient over many roads (docs/PERFORMANCE.md).

The same models, controllers, metrics and cost as the per-road code (:mod:`suspjax.rollout`,
:mod:`suspjax.metrics`, :mod:`suspjax.cost`), restructured over ``(B,)`` arrays with the
metrics and cost accumulated inside the scan:

* :func:`simulate` — one batch of roads → per-road metrics, cost terms, divergence flags
  (and full trajectories only when asked for);
* models — :func:`front_axle`, :func:`quarter_car` (the per-road models' parameter pytrees);
* controllers — :func:`passive`, :func:`skyhook`, :func:`fuzzy_controller`,
  :func:`state_feedback` (LQR), :func:`dead_corner`, :func:`single_controller` (the
  per-road controllers' parameter pytrees);
* roads — :func:`iso8608_batch`, the same roads as :func:`suspjax.roads.iso8608_batch`,
  generated much faster on the simulation grid;
* tuning — :func:`make_loss`, a drop-in for :func:`suspjax.tuning.make_loss`, and
  :func:`make_stacked_loss`, the loss of several points at once (a screen's starts);
* sweeps — :func:`sweep`: roads × parameter sets × cost weightings, sharded over every
  device (:mod:`suspjax.sharding`).
"""

from suspjax.fast.controllers import (
    FastController,
    centre_average,
    dead_corner,
    fuzzy_controller,
    passive,
    single_controller,
    skyhook,
    state_feedback,
)
from suspjax.fast.core import FastResult, pick_chunk, simulate
from suspjax.fast.models import FastModel, front_axle, quarter_car, rk4
from suspjax.fast.roads import iso8608_batch
from suspjax.fast.sweep import SweepResult, sweep
from suspjax.fast.tuning import make_loss, make_stacked_loss, references_from

__all__ = [
    "FastController",
    "FastModel",
    "FastResult",
    "SweepResult",
    "centre_average",
    "dead_corner",
    "front_axle",
    "iso8608_batch",
    "make_loss",
    "make_stacked_loss",
    "fuzzy_controller",
    "passive",
    "pick_chunk",
    "quarter_car",
    "references_from",
    "rk4",
    "simulate",
    "single_controller",
    "skyhook",
    "state_feedback",
    "sweep",
]
