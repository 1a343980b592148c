"""The closed loop: RK4 step, zero-order hold, ``lax.scan`` over time, ``vmap`` over batches.

One road is an array of shape ``(2 * n_steps + 1, n_corners)``: the road height (m)
under each wheel sampled every ``dt / 2`` (RK4 needs the road at the start, middle
and end of each step; see :func:`suspjax.roads.time_grid`). A batch of roads adds a
leading axis.

Each step: the controller sees the observation at ``t_k`` (with the force held over
the previous step), returns a force that is held over ``[t_k, t_k + dt)``, and one
classic RK4 step advances the vehicle. No Python loop runs over time.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax.controllers.base import PREVIEW_KEY, Controller, PreviewSpec
from suspjax.models.base import Model

#: A state entry beyond this magnitude (m, rad, m/s, rad/s, N) counts as divergence.
DIVERGENCE_THRESHOLD = 1.0e6


class SimResult(NamedTuple):
    """What one closed-loop simulation returns (leading batch axes when vmapped).

    Attributes:
        time: sample times ``t_k = k dt``, shape ``(n_steps,)``, s.
        outputs: dict of per-step signals from :func:`Model.outputs` at ``t_k`` with the
            force applied over ``[t_k, t_k + dt)``; per-corner entries have shape
            ``(n_steps, n_corners)``, s, m, m/s, m/s^2, N as documented by the model.
        final_state: the state at ``t = n_steps dt``.
        diverged: ``True`` if the state went non-finite or beyond
            :data:`DIVERGENCE_THRESHOLD`.
        divergence_step: index of the first bad sample (``n_steps`` if none).
    """

    time: jnp.ndarray
    outputs: dict[str, jnp.ndarray]
    final_state: jnp.ndarray
    diverged: jnp.ndarray
    divergence_step: jnp.ndarray


def rk4_step(derivative, state, dt, road_start, road_mid, road_end):
    """One classic 4th-order Runge-Kutta step of ``d state/dt = derivative(state, road)``."""
    k1 = derivative(state, road_start)
    k2 = derivative(state + 0.5 * dt * k1, road_mid)
    k3 = derivative(state + 0.5 * dt * k2, road_mid)
    k4 = derivative(state + dt * k3, road_end)
    return state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def preview_stride(spec: PreviewSpec, dt: float) -> int:
    """Road samples (every ``dt / 2``) between two preview points; refuses a bad spec."""
    n_points, step = spec
    if int(n_points) != n_points or n_points < 1:
        raise ValueError(f"preview n_points must be an integer >= 1, got {n_points!r}")
    stride = 2.0 * float(step) / float(dt)
    if not stride >= 1.0 - 1e-9 or abs(stride - round(stride)) > 1e-6 * stride:
        raise ValueError(
            f"preview step {step!r} s must be a positive multiple of dt / 2 = {dt / 2:g} s "
            "(the road is sampled every dt / 2)"
        )
    return int(round(stride))


def preview_windows(road: jnp.ndarray, spec: PreviewSpec, dt: float) -> jnp.ndarray:
    """The look-ahead window of every step: shape ``(n_steps, n_corners, n_points)``, m.

    Entry ``[k, i, j - 1]`` is ``road(t_k + j·step) − road(t_k)`` at corner ``i`` (the road
    index ``2k + j·stride``, clipped to the last sample: past the end the road stays put).
    """
    stride = preview_stride(spec, dt)
    n_samples = road.shape[0]
    n_steps = (n_samples - 1) // 2
    now = 2 * np.arange(n_steps)
    ahead = np.minimum(now[:, None] + stride * np.arange(1, int(spec.n_points) + 1), n_samples - 1)
    window = road[ahead] - road[now][:, None, :]  # (n_steps, n_points, n_corners)
    return jnp.swapaxes(window, 1, 2)


def _healthy(state):
    return jnp.all(jnp.isfinite(state)) & jnp.all(jnp.abs(state) < DIVERGENCE_THRESHOLD)


def simulate(
    model: Model,
    vehicle: Any,
    controller: Controller,
    controller_params: Any,
    road: jnp.ndarray,
    dt: float,
    *,
    initial_state: jnp.ndarray | None = None,
    checkpoint: bool = False,
) -> SimResult:
    """Simulate one road in closed loop (pure; ``jit`` and ``vmap`` it as you need).

    Args:
        model: the vehicle model (static).
        vehicle: the model's parameter pytree.
        controller: the controller (static).
        controller_params: the controller's parameter pytree.
        road: road heights, shape ``(2 * n_steps + 1, n_corners)``, m, every ``dt / 2``.
        dt: step, s (a Python float: it is static).
        initial_state: defaults to static equilibrium (zeros).
        checkpoint: rematerialise each step in reverse mode (``jax.checkpoint``), which
            trades a little compute for far less memory when differentiating long runs.

    A controller with a ``preview`` spec also sees ``observation["road_preview"]``
    (:func:`preview_windows`); for every other controller the loop is unchanged.

    Returns:
        A :class:`SimResult`.
    """
    road = jnp.asarray(road)
    if road.ndim != 2 or road.shape[1] != model.n_corners or road.shape[0] % 2 != 1:
        raise ValueError(
            f"road must have shape (2 * n_steps + 1, {model.n_corners}), got {road.shape}"
        )
    n_steps = (road.shape[0] - 1) // 2
    dtype = road.dtype
    state0 = model.initial_state(dtype=dtype) if initial_state is None else initial_state
    force0 = jnp.zeros((model.n_corners,), dtype)
    ctrl_state0 = controller.init(controller_params)
    road_start, road_mid, road_end = road[0:-1:2], road[1::2], road[2::2]
    preview = getattr(controller, "preview", None)
    xs = (road_start, road_mid, road_end)
    if preview is not None:
        xs = xs + (preview_windows(road, preview, dt),)

    def step(carry, road_k):
        state, ctrl_state, held_force = carry
        r0, r_half, r1 = road_k[:3]
        observation = model.observe(vehicle, state, r0, held_force)
        if preview is not None:
            observation = {**observation, PREVIEW_KEY: road_k[3]}
        command, ctrl_state = controller.apply(controller_params, observation, ctrl_state)
        command = jnp.asarray(command, dtype)
        out = model.outputs(vehicle, state, command, r0)

        def derivative(s, r):
            return model.derivative(vehicle, s, command, r)

        new_state = rk4_step(derivative, state, dt, r0, r_half, r1)
        return (new_state, ctrl_state, command), (out, _healthy(state))

    if checkpoint:
        step = jax.checkpoint(step)
    (final_state, _, _), (outputs, healthy) = jax.lax.scan(step, (state0, ctrl_state0, force0), xs)
    healthy = jnp.append(healthy, _healthy(final_state))
    divergence_step = jnp.argmin(healthy)  # first False; 0 if all True ...
    diverged = ~jnp.all(healthy)
    divergence_step = jnp.where(diverged, divergence_step, n_steps)
    time = jnp.arange(n_steps, dtype=dtype) * dt
    return SimResult(time, outputs, final_state, diverged, divergence_step)


def simulate_batch(
    model: Model,
    vehicle: Any,
    controller: Controller,
    controller_params: Any,
    roads: jnp.ndarray,
    dt: float,
    *,
    batch_params: bool = False,
    batch_vehicles: bool = False,
    checkpoint: bool = False,
) -> SimResult:
    """:func:`simulate` vmapped over roads of shape ``(n_roads, 2 n_steps + 1, n_corners)``.

    With ``batch_params`` (``batch_vehicles``) the controller (vehicle) parameter pytree
    carries the same leading axis, one parameter set per road.
    """

    def one(vehicle_, params_, road_):
        return simulate(model, vehicle_, controller, params_, road_, dt, checkpoint=checkpoint)

    return jax.vmap(one, in_axes=(0 if batch_vehicles else None, 0 if batch_params else None, 0))(
        vehicle, controller_params, roads
    )
