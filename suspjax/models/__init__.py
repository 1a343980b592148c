"""Vehicle models: each a :class:`~suspjax.models.base.Model` plus a parameter pytree."""

from suspjax.models.base import GRAVITY, Model, limit_force, tire_force
from suspjax.models.front_axle import FrontAxleParams, front_axle
from suspjax.models.full_car import FULL_CAR_CORNERS, FullCarParams, full_car
from suspjax.models.quarter_car import QuarterCarParams, quarter_car

__all__ = [
    "GRAVITY",
    "FULL_CAR_CORNERS",
    "FrontAxleParams",
    "FullCarParams",
    "Model",
    "QuarterCarParams",
    "front_axle",
    "full_car",
    "limit_force",
    "quarter_car",
    "tire_force",
]
