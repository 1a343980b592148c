"""Fault cases (thesis §6.4–6.5, SPEC §5.2): wrappers around any controller.

* :func:`dead_corner` — one controller stops performing: its corner's force is 0 (the
  passive spring and damper remain, they are in the model).
* :func:`single_controller` — one controller, fed with one wheel's observations only,
  drives every actuator with the same force (the thesis's "single controller with an
  input only from the left (right) wheel").

Both wrap ``init``/``apply`` and keep the wrapped controller's params and state, so they
work for any :class:`~suspjax.controllers.base.Controller` and stay differentiable.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from suspjax.controllers.base import PREVIEW_KEY, Controller


def _check_corner(corner: int, n_corners: int, what: str) -> None:
    if not 0 <= corner < n_corners:
        raise ValueError(f"{what}={corner} is not a corner index in 0 … {n_corners - 1}")


def dead_corner(controller: Controller, corner: int) -> Controller:
    """``controller`` with the actuator at ``corner`` (an index into the model's corners,
    e.g. 0 = left, 1 = right on the front axle) dead: its force is exactly 0.

    The wrapped controller still runs on every corner (its state evolves as before); only
    the commanded force at ``corner`` is replaced by 0.
    """
    corner = int(corner)

    def init(params):
        return controller.init(params)

    def apply(params, observation, state):
        force, state = controller.apply(params, observation, state)
        force = jnp.asarray(force)
        _check_corner(corner, force.shape[-1], "corner")
        alive = jnp.arange(force.shape[-1]) != corner
        return jnp.where(alive, force, jnp.zeros_like(force)), state

    return Controller(init, apply, getattr(controller, "preview", None))


#: Fault kinds, the prefix of a fault name ``f"{kind}_{corner}"`` (e.g. ``dead_front_left``).
FAULT_KINDS = ("dead", "single")


def fault_names(corner_names: tuple[str, ...]) -> tuple[str, ...]:
    """Every fault name for a model's corners: ``dead_<corner>``, then ``single_<corner>``."""
    return tuple(f"{kind}_{corner}" for kind in FAULT_KINDS for corner in corner_names if corner)


def from_name(controller: Controller, name: str, corner_names: tuple[str, ...]) -> Controller:
    """``controller`` with the fault ``name`` (see :func:`fault_names`) on the model whose
    corners are ``corner_names``: ``dead_<corner>`` is :func:`dead_corner` and
    ``single_<corner>`` :func:`single_controller` at that corner's index."""
    for kind, wrap in (("dead", dead_corner), ("single", single_controller)):
        corner = name.removeprefix(f"{kind}_")
        if corner != name and corner in corner_names:
            return wrap(controller, corner_names.index(corner))
    raise ValueError(
        f"fault={name!r} is not allowed: the corners {corner_names} have the faults "
        f"{fault_names(corner_names)}"
    )


def single_controller(controller: Controller, source_corner: int) -> Controller:
    """One controller, fed with corner ``source_corner``'s observations only, drives every
    actuator with the same force.

    Every observation entry is replaced by its value at ``source_corner``, repeated on all
    corners; the wrapped controller runs on that, and its force at ``source_corner`` is
    applied on every corner. (For per-corner controllers every corner then computes the same
    force; per-corner parameters are those of ``source_corner``.)
    """
    source_corner = int(source_corner)

    def init(params):
        return controller.init(params)

    def apply(params, observation, state):
        replicated = {}
        for key, value in observation.items():
            value = jnp.asarray(value)
            # The road preview is (n_corners, n_points): its corner axis is the second last.
            axis = value.ndim - 2 if key == PREVIEW_KEY else value.ndim - 1
            _check_corner(source_corner, value.shape[axis], "source_corner")
            one = jax.lax.slice_in_dim(value, source_corner, source_corner + 1, axis=axis)
            replicated[key] = jnp.broadcast_to(one, value.shape)
        force, state = controller.apply(params, replicated, state)
        force = jnp.asarray(force)
        one = force[..., source_corner : source_corner + 1]
        return jnp.broadcast_to(one, force.shape), state

    return Controller(init, apply, getattr(controller, "preview", None))
