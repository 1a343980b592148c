"""Controllers: each a :class:`~suspjax.controllers.base.Controller` ``(init, apply)`` pair."""

from suspjax.controllers.base import OBSERVATION_KEYS, Controller, Observation
from suspjax.controllers.faults import dead_corner, single_controller
from suspjax.controllers.fuzzy import (
    FuzzyParams,
    fuzzy_controller,
    fuzzy_inference,
    local_stiffness_damping,
    params_from_levels,
    thesis_params,
)
from suspjax.controllers.fuzzy_pd import FuzzyPDParams, fuzzy_pd
from suspjax.controllers.lqr import (
    LQRParams,
    LQRWeights,
    lqr_gain,
    physical_weights,
    state_feedback,
    thesis_printed_gain,
    thesis_weights,
)
from suspjax.controllers.passive import passive
from suspjax.controllers.riccati import solve_care
from suspjax.controllers.skyhook import SkyhookParams, skyhook

__all__ = [
    "OBSERVATION_KEYS",
    "Controller",
    "FuzzyPDParams",
    "FuzzyParams",
    "LQRParams",
    "LQRWeights",
    "Observation",
    "SkyhookParams",
    "dead_corner",
    "fuzzy_controller",
    "fuzzy_inference",
    "fuzzy_pd",
    "local_stiffness_damping",
    "lqr_gain",
    "params_from_levels",
    "passive",
    "physical_weights",
    "single_controller",
    "skyhook",
    "solve_care",
    "state_feedback",
    "thesis_params",
    "thesis_printed_gain",
    "thesis_weights",
]
