"""What every vehicle model provides, and the pieces they share.

A model is a :class:`Model`: a NamedTuple of pure functions plus static facts
(number of corners, their names, the state size). Its parameters are a separate
frozen pytree (the vehicle is an explicit argument, as in brax's
``pipeline.step(sys, state, act)``), so ``vmap`` over vehicles needs no wrapper.

State vectors are flat arrays in *physical* coordinates (displacements measured
from static equilibrium, positive up, then velocities, then — with an actuator
lag — the actuator forces). The thesis's relative state basis (SPEC §3.2) is
used only by :func:`Model.linearise`, for LQR design.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

GRAVITY = 9.81  # m/s^2, only used for static tire loads (SPEC §2)

FORCE_LIMIT_MODES = (None, "clip", "smooth")


class Model(NamedTuple):
    """A vehicle model: static facts and pure functions of ``(params, ...)``.

    Attributes:
        name: short name, e.g. ``"quarter_car"``.
        corner_names: one name per actuated corner, e.g. ``("left", "right")``; the
            metric suffixes. The quarter car has ``("",)``.
        n_state: length of the state vector.
        default_params: ``() -> params`` with the seed document's values.
        derivative: ``(params, state, command, road) -> d state/dt``; ``command`` is the
            commanded force per corner (N), ``road`` the road height under each wheel (m).
        observe: ``(params, state, road, force) -> dict`` of per-corner sensor signals
            (see :data:`suspjax.controllers.base.OBSERVATION_KEYS`); ``force`` is the
            command held over the previous step.
        outputs: ``(params, state, command, road) -> dict`` of per-corner signals the
            metrics use (body displacement/velocity/acceleration, suspension deflection and
            velocity, dynamic tire load, static tire load, actuator force, roll).
        linearise: ``params -> (A, B, E)``, the small-angle, no-lift-off, no-lag model in the
            thesis's relative state basis: ``dx/dt = A x + B u + E dz_r/dt``.
        static_tire_load: ``params -> (n_corners,)`` static tire loads, N.
        state_names: names of the state vector's entries (for reports and errors).
        relative_basis: ``None`` when the ``4 n_corners`` relative states of
            :func:`linearise` are a minimal state (quarter car, front axle); otherwise
            ``params -> W``, shape ``(4 n_corners, n)``, whose columns span the relative
            states the vehicle's own motion reaches (the full car's 16 have 2 redundant
            directions); LQR is designed on that subspace.
    """

    name: str
    corner_names: tuple[str, ...]
    n_state: int
    state_names: tuple[str, ...]
    default_params: Callable[[], Any]
    derivative: Callable
    observe: Callable
    outputs: Callable
    linearise: Callable
    static_tire_load: Callable
    relative_basis: Callable | None = None

    @property
    def n_corners(self) -> int:
        return len(self.corner_names)

    def initial_state(self, params=None, dtype=None) -> jnp.ndarray:
        """The static equilibrium (all zeros), shape ``(n_state,)``."""
        del params
        return jnp.zeros((self.n_state,), dtype=dtype or jnp.result_type(float))


def limit_force(command, force_limit, mode: str | None, sharpness: float = 0.02):
    """Actuator force limit ``|u| <= force_limit`` (N), differentiable.

    ``mode``: ``None`` (no limit), ``"clip"`` (exact clip; gradient 0 when saturated,
    1 inside) or ``"smooth"`` (a softplus-rounded clip whose corners have width
    ``sharpness * force_limit``; exact to within that width elsewhere).
    """
    if mode is None:
        return command
    if mode == "clip":
        return jnp.clip(command, -force_limit, force_limit)
    if mode == "smooth":
        width = sharpness * force_limit
        lo, hi = -force_limit, force_limit
        return (
            lo
            + width * jax.nn.softplus((command - lo) / width)
            - width * jax.nn.softplus((command - hi) / width)
        )
    raise ValueError(f"force_limit mode {mode!r} is not one of {FORCE_LIMIT_MODES}")


def tire_force(tire_stiffness, tire_deflection, static_load, liftoff: bool, width):
    """Dynamic tire force on the unsprung mass (N, up positive), ``-k_t (z_u - z_r)``.

    With ``liftoff`` the total tire load ``static_load + dynamic`` cannot go below zero;
    ``max(., 0)`` is replaced by ``width * softplus(./width)`` so gradients exist
    (``width`` in N; the error is below ``width * log 2`` and vanishes away from 0).
    """
    dynamic = -tire_stiffness * tire_deflection
    if not liftoff:
        return dynamic
    total = static_load + dynamic
    return width * jax.nn.softplus(total / width) - static_load


def check_force_limit(force_limit) -> None:
    """Refuse a force-limit mode that is not one of :data:`FORCE_LIMIT_MODES`."""
    if force_limit not in FORCE_LIMIT_MODES:
        raise ValueError(f"force_limit={force_limit!r} is not one of {FORCE_LIMIT_MODES}")


def actuated(dynamics: Callable, n_q: int, force_limit: str | None, actuator_lag: bool):
    """``(applied_force, derivative)`` of a model, from its mechanical part.

    ``dynamics(p, q, force, road) -> (dq/dt, tire_force)`` is the vehicle with the force
    applied at each corner; this adds the actuator options every model takes (SPEC §3.3):
    the force limit on the command, and with ``actuator_lag`` a first-order lag, whose
    applied forces are the last ``n_corners`` state entries (after the ``n_q`` mechanical
    ones), ``d u/dt = (limit(command) − u) / tau_a``.

    Returns:
        ``applied_force(p, state, command)`` (N per corner) and the model's
        ``derivative(p, state, command, road)``.

    Raises:
        ValueError: ``force_limit`` is not one of :data:`FORCE_LIMIT_MODES`.
    """
    check_force_limit(force_limit)

    def applied_force(p, state, command):
        if actuator_lag:
            return state[n_q:]
        return limit_force(command, p.force_limit, force_limit)

    def derivative(p, state, command, road):
        force = applied_force(p, state, command)
        dq, _ = dynamics(p, state[:n_q], force, road)
        if actuator_lag:
            target = limit_force(command, p.force_limit, force_limit)
            return jnp.concatenate([dq, (target - force) / p.actuator_time_constant])
        return dq

    return applied_force, derivative
