"""Passive suspension: no actuator force (the spring and damper are in the model)."""

from __future__ import annotations

import jax.numpy as jnp

from suspjax.controllers.base import Controller


def passive() -> Controller:
    """The passive controller, ``u = 0`` on every corner. Its params are ``()``."""

    def init(params):
        del params
        return ()

    def apply(params, observation, state):
        del params
        return jnp.zeros_like(observation["susp_deflection"]), state

    return Controller(init, apply)
