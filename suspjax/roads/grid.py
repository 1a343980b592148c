"""The simulation time grid roads are sampled on, and batching of roads."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

from suspjax.roads._util import check_positive


def time_grid(duration: float, dt: float, *, dtype=None) -> jnp.ndarray:
    """The times at which a road is sampled for a simulation of ``duration`` with step ``dt``.

    RK4 needs the road at the start, the middle and the end of every step, so the grid
    has spacing ``dt / 2``: ``t_j = j dt / 2`` for ``j = 0 .. 2 n_steps`` with
    ``n_steps = round(duration / dt)``, i.e. ``2 n_steps + 1`` samples, the shape
    :func:`suspjax.rollout.simulate` expects along a road's first axis.

    Args:
        duration: simulated time, s (> 0, at least ``dt / 2`` so that one step is taken).
        dt: integration step, s (> 0).
        dtype: floating dtype of the result; default the JAX default float
            (float32, or float64 with ``jax_enable_x64``).

    Returns:
        The times, s, shape ``(2 n_steps + 1,)``.

    Raises:
        ValueError: naming the argument if ``duration`` or ``dt`` is not a finite
            number > 0, or if ``duration`` rounds to zero steps.
    """
    for name, value in (("duration", duration), ("dt", dt)):
        try:
            float(value)
        except (TypeError, ValueError, jax.errors.ConcretizationTypeError) as err:
            raise ValueError(
                f"{name}={value!r} is not allowed: {name} must be a number, s"
            ) from err
        check_positive(name, value)
    n_steps = round(float(duration) / float(dt))
    if n_steps < 1:
        raise ValueError(
            f"duration={duration!r} is not allowed with dt={dt!r}: round(duration / dt) must be "
            "at least 1 step"
        )
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64 if dtype is None else dtype)
    return jnp.arange(2 * n_steps + 1, dtype=dtype) * jnp.asarray(0.5 * float(dt), dtype)


def stack_roads(roads: Sequence[jnp.ndarray]) -> jnp.ndarray:
    """Stack roads of equal shape ``(n_samples, n_wheels)`` into a batch ``(n_roads, ...)``.

    Raises:
        ValueError: if ``roads`` is empty, a road is not 2-D, or the shapes differ (the
            message lists them).
    """
    roads = [jnp.asarray(r) for r in roads]
    if not roads:
        raise ValueError("stack_roads needs at least one road")
    shapes = [r.shape for r in roads]
    if any(len(s) != 2 for s in shapes) or len(set(shapes)) != 1:
        raise ValueError(
            "stack_roads needs roads of one shape (n_samples, n_wheels) on the same time grid, "
            f"got shapes {shapes}"
        )
    return jnp.stack(roads, axis=0)
