"""ISO 8608 roads on the simulation grid, fast: the roads of :func:`suspjax.roads.iso8608_batch`.

The per-road generator evaluates ``Σ_i A_i cos(2π n_i x_j + φ_i)`` directly: 256 cosines per
sample and track, ``2 × 256 × 6001`` for one 3 s front-axle road — it dominates a tuning
step (0.65 s for 16 roads here, against tens of ms for simulating them). On a uniform grid
``x_j = V h j`` (``h = dt / 2``) the sum factorises: with ``j = J L + l`` and
``θ_i = 2π n_i V h``,

    cos(θ_i (J L + l) + φ_i) = cos(θ_i J L + φ_i) cos(θ_i l) − sin(θ_i J L + φ_i) sin(θ_i l)

so each road is one matrix product ``[cos P, −sin P] (N/L × 2m) @ [cos Q; sin Q] (2m × L)``
with only ``m (N/L + L)`` sines and cosines (``L ≈ √N``). Frequencies, phases and
amplitudes are drawn exactly as :mod:`suspjax.roads.iso8608` draws them (same keys, same
``fold_in``/``split``/``uniform`` calls, through :mod:`suspjax.threefry`, which gives
``jax.random``'s bits without its rolled hash loop), so the roads are the same to rounding
(tested in float64); in float32 both carry the rounding of arguments up to ``2π n_max V t``
rad.
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp

from suspjax import threefry
from suspjax.roads._util import smooth_unit_step
from suspjax.roads.grid import time_grid

#: Wheel counts the fast generator covers (one track, or the two tracks of an axle).
FAST_WHEELS = (1, 2)

# The module (``suspjax.roads.iso8608`` the attribute is the function of that name).
_iso = importlib.import_module("suspjax.roads.iso8608")


def _track(freqs, weights, phases, speed, h, n_samples, block):
    """``Σ_i w_i cos(2π f_i V h j + φ_i)`` for ``j < n_samples`` by the factorised product.

    ``freqs``, ``weights``, ``phases``: ``(S, m)`` for ``S`` syntheses summed together.
    """
    n_blocks = -(-n_samples // block)
    theta = (2.0 * jnp.pi * speed * h) * freqs  # (S, m) rad per sample
    big = (theta * block)[:, None, :] * jnp.arange(n_blocks, dtype=freqs.dtype)[None, :, None]
    p = big + phases[:, None, :]  # (S, n_blocks, m)
    q = theta[:, :, None] * jnp.arange(block, dtype=freqs.dtype)[None, None, :]  # (S, m, L)
    w = weights[:, None, :]
    left = jnp.concatenate([w * jnp.cos(p), -w * jnp.sin(p)], axis=-1)  # (S, n_blocks, 2m)
    right = jnp.concatenate([jnp.cos(q), jnp.sin(q)], axis=1)  # (S, 2m, L)
    left = jnp.concatenate(list(left), axis=-1)  # (n_blocks, 2 m S)
    right = jnp.concatenate(list(right), axis=0)  # (2 m S, L)
    out = jnp.matmul(left, right, precision=jax.lax.Precision.HIGHEST)
    return out.reshape(-1)[:n_samples]


@functools.partial(
    jax.jit,
    static_argnames=(
        "n_roads",
        "n_samples",
        "h",
        "n_wheels",
        "tracks",
        "rho_fn",
        "m",
        "spacing",
        "jitter",
        "w",
        "dtype",
        "road_block",
    ),
)
def _generate(
    key,
    g0,
    speed,
    rho,
    n_min,
    n_max,
    fade_in,
    *,
    n_roads,
    n_samples,
    h,
    n_wheels,
    tracks,
    rho_fn,
    m,
    spacing,
    jitter,
    w,
    dtype,
    road_block,
):
    lower, upper, amplitudes = _iso._bins(g0, n_min, n_max, m, spacing, w, dtype)
    block = max(1, int(math.ceil(math.sqrt(n_samples))))
    t = jnp.arange(n_samples, dtype=dtype) * jnp.asarray(h, dtype)
    fade = smooth_unit_step(t, 0.0, fade_in)

    def one(road_key):
        f1, p1 = _iso._draws(threefry.fold_in(road_key, 0), m, dtype, lower, upper, spacing, jitter)
        left = _track(f1[None], amplitudes[None], p1[None], speed, h, n_samples, block)
        if n_wheels == 1:
            return (left * fade)[:, None]
        if tracks == "identical":
            return jnp.stack([left, left], axis=1) * fade[:, None]
        f2, p2 = _iso._draws(threefry.fold_in(road_key, 1), m, dtype, lower, upper, spacing, jitter)
        if rho_fn is not None:
            rho_1 = jnp.clip(jnp.asarray(rho_fn(f1), dtype), 0.0, 1.0)
            rho_2 = jnp.clip(jnp.asarray(rho_fn(f2), dtype), 0.0, 1.0)
            w1, w2 = rho_1 * amplitudes, jnp.sqrt(1.0 - rho_2**2) * amplitudes
        else:
            w1 = rho * amplitudes
            w2 = jnp.sqrt(1.0 - rho**2) * amplitudes
        right = _track(
            jnp.stack([f1, f2]),
            jnp.stack([w1, w2]),
            jnp.stack([p1, p2]),
            speed,
            h,
            n_samples,
            block,
        )
        return jnp.stack([left, right], axis=1) * fade[:, None]

    keys = threefry.split(key, n_roads)
    return jax.lax.map(one, keys, batch_size=min(road_block, n_roads))


def iso8608_batch(
    key,
    duration: float,
    dt: float,
    n_roads: int,
    *,
    road_class="C",
    speed=20.0,
    n_wheels: int = 2,
    tracks: str = "identical",
    correlation: float | Callable | None = None,
    n_components: int = 256,
    n_min=_iso.ISO8608_N_MIN,
    n_max=_iso.ISO8608_N_MAX,
    spacing: str = "log",
    jitter: bool = True,
    waviness: float = 2.0,
    fade_in=0.5,
    dtype=None,
    road_block: int = 64,
) -> jnp.ndarray:
    """``n_roads`` ISO 8608 roads on :func:`suspjax.roads.time_grid` ``(duration, dt)``.

    Equals ``suspjax.roads.iso8608_batch(key, time_grid(duration, dt), n_roads, **options)``
    (same keys and options; module docstring), shape ``(n_roads, 2 n_steps + 1, n_wheels)``,
    m. ``road_block`` roads are generated at a time (bounds the working memory).
    """
    if isinstance(n_wheels, bool) or n_wheels not in FAST_WHEELS:
        raise ValueError(
            f"n_wheels={n_wheels!r} is not allowed here: suspjax.fast.iso8608_batch generates "
            f"n_wheels in {FAST_WHEELS}; use suspjax.roads.iso8608_batch for others"
        )
    t = time_grid(duration, dt, dtype=dtype)
    dtype = t.dtype
    # Every option checked as the per-road generator checks it (no synthesis traced).
    g0, w = _iso._check_options(
        road_class=road_class,
        speed=speed,
        n_wheels=n_wheels,
        tracks=tracks,
        correlation=correlation,
        n_components=n_components,
        n_min=n_min,
        n_max=n_max,
        spacing=spacing,
        jitter=jitter,
        waviness=waviness,
        fade_in=fade_in,
        rear_delay=None,
    )
    _iso._check_int("n_roads", n_roads, 1)
    constant_rho = 0.0 if correlation is None or callable(correlation) else correlation
    return _generate(
        _iso._as_key(key),
        jnp.asarray(g0, dtype),
        jnp.asarray(speed, dtype),
        jnp.asarray(constant_rho, dtype),
        jnp.asarray(n_min, dtype),
        jnp.asarray(n_max, dtype),
        jnp.asarray(fade_in, dtype),
        n_roads=int(n_roads),
        n_samples=int(t.shape[0]),
        h=0.5 * float(dt),
        n_wheels=n_wheels,
        tracks="identical" if tracks == "identical" else "two",
        rho_fn=correlation if callable(correlation) else None,
        m=int(n_components),
        spacing=spacing,
        jitter=bool(jitter),
        w=w,
        dtype=dtype,
        road_block=int(road_block),
    )
