"""Ideal skyhook damping, ``u = -c_sky * dz_s/dt`` per corner (SPEC §5.5).

The actuator emulates a damper between the body and an inertial "sky": the
classic reference for ride comfort (Karnopp 1974).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from suspjax.controllers.base import Controller


class SkyhookParams(NamedTuple):
    """Skyhook gain.

    Attributes:
        sky_damping: skyhook damping coefficient ``c_sky``, N·s/m; a scalar (all corners)
            or an array of shape ``(n_corners,)``.
    """

    sky_damping: jnp.ndarray | float = 2000.0


def skyhook() -> Controller:
    """The skyhook controller; params are :class:`SkyhookParams`."""

    def init(params):
        del params
        return ()

    def apply(params, observation, state):
        velocity = observation["body_velocity"]
        return -jnp.asarray(params.sky_damping, velocity.dtype) * velocity, state

    return Controller(init, apply)
