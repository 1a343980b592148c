"""suspjax: differentiable closed-loop simulation and tuning of active vehicle suspensions.

The public API, named explicitly (submodules hold the details):

* models — :func:`quarter_car`, :func:`front_axle`, :func:`full_car` and their parameter
  pytrees;
* roads — :mod:`suspjax.roads` (steps, bumps, sweeps, ISO 8608 random roads);
* controllers — :mod:`suspjax.controllers` (passive, skyhook, fuzzy, fuzzy PD, LQR, faults);
* simulation — :func:`simulate`, :func:`simulate_batch`;
* scoring — :func:`compute_metrics`, :func:`metrics_batch`, :data:`METRICS`;
* tuning — :mod:`suspjax.cost`, :mod:`suspjax.parameterise`, :mod:`suspjax.tuning`.
"""

from suspjax import controllers, roads
from suspjax.metrics import METRICS, compute_metrics, metrics_batch
from suspjax.models import (
    FrontAxleParams,
    FullCarParams,
    Model,
    QuarterCarParams,
    front_axle,
    full_car,
    quarter_car,
)
from suspjax.rollout import SimResult, simulate, simulate_batch

__version__ = "0.1.0"

__all__ = [
    "METRICS",
    "FrontAxleParams",
    "FullCarParams",
    "Model",
    "QuarterCarParams",
    "SimResult",
    "__version__",
    "compute_metrics",
    "controllers",
    "front_axle",
    "full_car",
    "metrics_batch",
    "quarter_car",
    "roads",
    "simulate",
    "simulate_batch",
]
