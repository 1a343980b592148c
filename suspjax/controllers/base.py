"""The controller interface every suspjax controller implements.

A controller is a pair of pure functions returned together (like optax's
``GradientTransformation``):

* ``init(params) -> state`` builds the controller's internal state (a pytree; an
  empty tuple for memoryless controllers);
* ``apply(params, observation, state) -> (force, state)`` maps one sample of the
  observation to the commanded actuator force of every corner.

``params`` is any pytree of arrays (tunable, vmappable). ``observation`` is an
:class:`Observation` mapping: each entry is an array of shape ``(n_corners,)``.
``force`` has shape ``(n_corners,)``, in newtons, **positive when it pushes the
sprung mass up and the unsprung mass down** (SPEC §2). Controllers written in
another sign convention (the thesis's) convert at their own boundary.

The simulator calls ``apply`` once per integration step and holds the force
over the step (zero-order hold), as a digital controller would.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax.numpy as jnp

#: Observation keys the harness offers, per corner, each of shape ``(n_corners,)``.
#: Units and definitions (all measured from static equilibrium, positive up):
OBSERVATION_KEYS: dict[str, str] = {
    "susp_deflection": "suspension deflection z_s - z_u at the corner, m (positive = extended)",
    "susp_velocity": "suspension velocity dz_s/dt - dz_u/dt, m/s",
    "body_displacement": "sprung-mass (body corner) displacement z_s, m",
    "body_velocity": "absolute body corner velocity dz_s/dt, m/s (integrated accelerometer)",
    "body_acc": (
        "body corner acceleration d2z_s/dt2, m/s^2, measured with the force held over the "
        "previous step (a digital controller cannot see the effect of the force it is computing)"
    ),
    "wheel_velocity": "absolute unsprung-mass velocity dz_u/dt, m/s",
    "tire_deflection": "tire deflection z_u - z_r, m (full-state feedback only: needs the road)",
    "roll": "body roll angle phi, rad, positive left side up (0 on the quarter car)",
    "roll_rate": "body roll rate dphi/dt, rad/s (0 on the quarter car)",
}

Observation = Mapping[str, jnp.ndarray]
Params = Any
State = Any


class PreviewSpec(NamedTuple):
    """A look-ahead window of the road (see :mod:`suspjax.controllers.preview`).

    Attributes:
        n_points: number of look-ahead samples ``j = 1 … n_points`` (>= 1).
        step: time between them, s; a positive multiple of ``dt / 2``. The window reaches
            ``n_points * step`` s ahead (the preview horizon).
    """

    n_points: int
    step: float


#: Observation key of the road preview, offered only to controllers with a ``preview``:
#: shape ``(n_corners, n_points)``, the road height ``z_r(t + j·step) − z_r(t)`` under each
#: wheel, m (relative to the road under the wheel now; past the road's end, its last sample).
PREVIEW_KEY = "road_preview"


class Controller(NamedTuple):
    """An ``(init, apply)`` pair of pure functions; see the module docstring.

    ``preview`` (default ``None``) asks the simulator for a road look-ahead window under
    :data:`PREVIEW_KEY` in every observation.
    """

    init: Callable[[Params], State]
    apply: Callable[[Params, Observation, State], tuple[jnp.ndarray, State]]
    preview: PreviewSpec | None = None
