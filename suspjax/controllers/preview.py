"""Preview control: a base controller plus a linear term on the road ahead.

A camera, a lidar or — for the rear axle — the front axle can see the road before the
wheel meets it. :func:`with_preview` wraps any controller and asks the simulator for a
look-ahead window (:data:`~suspjax.controllers.base.PREVIEW_KEY`): at ``t_k`` each corner
sees the road height ``j·step`` seconds ahead, relative to the road under its wheel now,

    w_ij = z_r,i(t_k + j·step) − z_r,i(t_k),   j = 1 … n_points     (m)

and the wrapper adds a finite-impulse-response term to the base force,

    u_i = u_base,i + Σ_j g_j · w_ij                                  (N)

with gains ``g_j`` (N/m) shared by the corners (each corner applies them to its own track).
Relative heights make a level road, however high, give no preview force (a constant
offset would only shift the ride height) and are what a vehicle-mounted sensor measures
relative to the ground under the wheel. With all gains zero the force is exactly the base
controller's. The gains are tuned by gradient with the rest (group ``preview`` in
:mod:`suspjax.parameterise`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from suspjax.controllers.base import PREVIEW_KEY, Controller, PreviewSpec


class PreviewParams(NamedTuple):
    """Params of a preview-wrapped controller.

    Attributes:
        base: the base controller's params.
        gains: preview gains ``g_j``, shape ``(n_points,)``, N/m (shared by the corners).
    """

    base: Any
    gains: jnp.ndarray


def preview_spec(horizon: float, step: float) -> PreviewSpec:
    """The spec of a window reaching ``horizon`` s ahead in steps of ``step`` s."""
    if not step > 0:
        raise ValueError(f"preview step must be > 0 s, got {step!r}")
    n = horizon / step
    if not horizon > 0 or abs(n - round(n)) > 1e-6 * max(n, 1.0):
        raise ValueError(
            f"preview horizon {horizon!r} s must be a positive multiple of the step {step!r} s"
        )
    return PreviewSpec(int(round(n)), float(step))


def with_preview(base: Controller, n_points: int, step: float) -> Controller:
    """``base`` plus the linear preview term of the module docstring.

    Args:
        base: any controller (its own ``preview`` must be ``None``).
        n_points: look-ahead samples (>= 1); the horizon is ``n_points * step``.
        step: time between them, s (a multiple of ``dt / 2`` when simulated).

    Returns:
        A controller whose params are :class:`PreviewParams` and whose ``preview`` is
        ``PreviewSpec(n_points, step)``.
    """
    if getattr(base, "preview", None) is not None:
        raise ValueError("the base controller already has a preview")
    if int(n_points) != n_points or n_points < 1:
        raise ValueError(f"n_points must be an integer >= 1, got {n_points!r}")
    if not step > 0:
        raise ValueError(f"preview step must be > 0 s, got {step!r}")
    spec = PreviewSpec(int(n_points), float(step))

    def init(params):
        return base.init(params.base)

    def apply(params, observation, state):
        force, state = base.apply(params.base, observation, state)
        window = observation[PREVIEW_KEY]  # (n_corners, n_points)
        gains = jnp.asarray(params.gains, window.dtype)
        return force + window @ gains, state

    return Controller(init, apply, spec)


def zero_gains(n_points: int, dtype=None) -> jnp.ndarray:
    """The neutral preview gains (the base controller exactly)."""
    return jnp.zeros((int(n_points),), dtype)


def base_params(params: Any) -> Any:
    """The base controller's params of a preview-wrapped controller (else ``params``)."""
    return params.base if isinstance(params, PreviewParams) else params


__all__ = [
    "PREVIEW_KEY",
    "PreviewParams",
    "PreviewSpec",
    "base_params",
    "preview_spec",
    "with_preview",
    "zero_gains",
]
