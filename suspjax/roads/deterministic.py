"""Deterministic road inputs: steps, the paper's obstacle, bumps and sine sweeps (SPEC §4).

Every function takes the sample times ``t`` (s, 1-D, usually :func:`time_grid`) and
returns road heights (m, positive up, measured from the level road) of shape
``(len(t), n_wheels)``. Wheel 0 is the left wheel and wheel 1 the right one; with
``n_wheels=1`` (quarter car) ``side`` must be ``"both"``. ``side="left"`` /
``"right"`` puts the input under one wheel only and leaves the other at 0 (the
thesis's "different bumps on both wheels"). With ``n_wheels=4`` (full car: front left,
front right, rear left, rear right) the rear wheels meet the same road ``rear_delay``
seconds (wheelbase / speed) after the front ones: rear wheel ``i + 2`` sees wheel ``i``'s
profile evaluated at ``t - rear_delay``; ``side`` then picks the left or right track.

All functions are pure ``jax.numpy`` (they ``jit``, ``vmap`` and differentiate with
respect to the heights, times and lengths); option strings and ``n_wheels`` are
static.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from suspjax.roads._util import (
    as_time,
    check_choice,
    check_nonnegative,
    check_positive,
    check_rear_delay,
    check_value,
    concrete_float,
    smooth_unit_step,
    spread,
)

#: Instantaneous-frequency laws of :func:`sine_sweep`.
SWEEP_METHODS: tuple[str, ...] = ("linear", "log")

#: Shapes of :func:`bump`.
BUMP_SHAPES: tuple[str, ...] = ("cosine", "half_sine")


def step(
    t,
    *,
    height,
    start=0.0,
    rise_time=0.0,
    side: str = "both",
    n_wheels: int = 2,
    rear_delay=None,
) -> jnp.ndarray:
    """A step in road height.

    Args:
        t: sample times, s, shape ``(n_samples,)``.
        height: step height, m (positive up; negative for a drop).
        start: time the step starts, s.
        rise_time: duration of the rise, s (>= 0). ``0`` is the ideal step (``height``
            for ``t >= start``, 0 before); ``> 0`` is a raised-cosine ramp
            ``height (1 - cos(pi (t - start) / rise_time)) / 2`` from ``start`` to
            ``start + rise_time``, continuous in value and slope (C1), so integrators
            can be cross-checked on it.
        side: ``"both"``, ``"left"`` (wheel 0 only) or ``"right"`` (wheel 1 only).
        n_wheels: 1 (quarter car), 2 (front axle) or 4 (full car).
        rear_delay: with 4 wheels (required there), the time the rear wheels meet the road
            after the front ones, s (>= 0): wheelbase / speed.

    Returns:
        Road heights, m, shape ``(n_samples, n_wheels)``.
    """
    t = as_time(t)
    check_nonnegative("rise_time", rise_time)
    check_rear_delay(rear_delay, n_wheels)
    delay = 0.0 if rear_delay is None else rear_delay
    return _step(t, height, start, rise_time, delay, side=side, n_wheels=n_wheels)


@functools.partial(jax.jit, static_argnames=("side", "n_wheels"))
def _step(t, height, start, rise_time, rear_delay, *, side, n_wheels):
    def profile(tt):
        return jnp.asarray(height, t.dtype) * smooth_unit_step(tt, start, rise_time)

    return spread(profile, t, side, n_wheels, rear_delay)


def double_step(
    t,
    *,
    height,
    start,
    second_start,
    second_height=None,
    rise_time=0.0,
    side: str = "both",
    n_wheels: int = 2,
    rear_delay=None,
) -> jnp.ndarray:
    """Two consecutive steps (the thesis's "two consecutive step inputs", §6.3).

    The steps add up: the road rises by ``height`` at ``start`` and by a further
    ``second_height`` at ``second_start``, ending at ``height + second_height``.

    Args:
        t: sample times, s, shape ``(n_samples,)``.
        height: first step height, m.
        start: time of the first step, s.
        second_start: time of the second step, s (>= ``start``).
        second_height: second step height, m; ``None`` (default) repeats ``height``.
        rise_time: rise time of each step, s (>= 0; see :func:`step`).
        side: ``"both"``, ``"left"`` or ``"right"`` (both steps on the same wheels).
        n_wheels: 1, 2 or 4.
        rear_delay: with 4 wheels (required there), the rear wheels' delay, s (see
            :func:`step`).

    Returns:
        Road heights, m, shape ``(n_samples, n_wheels)``.
    """
    t = as_time(t)
    s1, s2 = concrete_float(start), concrete_float(second_start)
    if s1 is not None and s2 is not None and not s2 >= s1:
        raise ValueError(
            f"second_start={second_start!r} is not allowed with start={start!r}: "
            "second_start must be >= start"
        )
    second_height = height if second_height is None else second_height
    common = dict(rise_time=rise_time, side=side, n_wheels=n_wheels, rear_delay=rear_delay)
    first = step(t, height=height, start=start, **common)
    second = step(t, height=second_height, start=second_start, **common)
    return first + second


def obstacle(
    t,
    *,
    height=0.035,
    start=1.0,
    speed=20.0,
    ramp_length=0.5,
    n_wheels: int = 1,
    side: str = "both",
    rear_delay=None,
) -> jnp.ndarray:
    """Paper 001's obstacle: a rise of ``height`` met at ``start`` at ``speed``; it stays raised.

    Paper 001 drives its quarter car at V = 72 km/h = 20 m/s onto a road raised by
    h = 0.035 m at t = 1 s (its Fig. 2 and Table 1); the body then settles at ``h``.
    **The paper does not give the ramp's shape or length**: here the rise is a raised
    cosine (see :func:`step`) over ``ramp_length`` metres of road, i.e. over
    ``ramp_length / speed`` seconds starting at ``start``; ``ramp_length=0`` gives an
    ideal step. The default 0.5 m (25 ms at 20 m/s) is a choice, not the paper's.

    Args:
        t: sample times, s, shape ``(n_samples,)``.
        height: obstacle height, m (paper: 0.035).
        start: time the wheel reaches the foot of the ramp, s (paper: 1).
        speed: vehicle speed, m/s (> 0; paper: 20).
        ramp_length: horizontal length of the ramp, m (>= 0).
        n_wheels: 1 (quarter car, the paper's model; default), 2 or 4.
        side: ``"both"``, ``"left"`` or ``"right"``.
        rear_delay: with 4 wheels (required there), the rear wheels' delay, s: wheelbase /
            speed.

    Returns:
        Road heights, m, shape ``(n_samples, n_wheels)``.
    """
    check_positive("speed", speed)
    check_nonnegative("ramp_length", ramp_length)
    return step(
        t,
        height=height,
        start=start,
        rise_time=ramp_length / speed,
        side=side,
        n_wheels=n_wheels,
        rear_delay=rear_delay,
    )


def bump(
    t,
    *,
    height,
    length,
    speed,
    start=0.0,
    shape: str = "cosine",
    side: str = "both",
    n_wheels: int = 2,
    rear_delay=None,
) -> jnp.ndarray:
    """A single bump of given length and height, driven over at constant speed.

    With ``s = speed (t - start) / length`` the position on the bump (0 to 1), the
    height is ``height (1 - cos(2 pi s)) / 2`` for ``shape="cosine"`` (C1: smooth at
    both ends) or ``height sin(pi s)`` for ``shape="half_sine"`` (slope jumps at the
    ends), and 0 outside ``0 <= s <= 1``: the road is level again after the bump.
    Both peak at ``height`` at ``s = 1/2``. A negative ``height`` gives a pothole.

    Args:
        t: sample times, s, shape ``(n_samples,)``.
        height: peak height, m.
        length: bump length along the road, m (> 0).
        speed: vehicle speed, m/s (> 0).
        start: time the wheel meets the bump, s.
        shape: ``"cosine"`` (default) or ``"half_sine"``.
        side: ``"both"``, ``"left"`` or ``"right"``.
        n_wheels: 1, 2 or 4.
        rear_delay: with 4 wheels (required there), the rear wheels' delay, s (see
            :func:`step`).

    Returns:
        Road heights, m, shape ``(n_samples, n_wheels)``.
    """
    t = as_time(t)
    check_positive("length", length)
    check_positive("speed", speed)
    check_choice("shape", shape, BUMP_SHAPES)
    check_rear_delay(rear_delay, n_wheels)
    delay = 0.0 if rear_delay is None else rear_delay
    return _bump(t, height, length, speed, start, delay, shape=shape, side=side, n_wheels=n_wheels)


@functools.partial(jax.jit, static_argnames=("shape", "side", "n_wheels"))
def _bump(t, height, length, speed, start, rear_delay, *, shape, side, n_wheels):
    dtype = t.dtype

    def profile(tt):
        s = jnp.asarray(speed, dtype) * (tt - jnp.asarray(start, dtype))
        s = s / jnp.asarray(length, dtype)
        inside = (s >= 0.0) & (s <= 1.0)
        sc = jnp.clip(s, 0.0, 1.0)
        if shape == "cosine":
            unit = 0.5 * (1.0 - jnp.cos(2.0 * jnp.pi * sc))
        else:
            unit = jnp.sin(jnp.pi * sc)
        return jnp.asarray(height, dtype) * jnp.where(inside, unit, jnp.zeros_like(unit))

    return spread(profile, t, side, n_wheels, rear_delay)


def sweep_phase(tau, *, f_start, f_end, sweep_time, method: str = "linear"):
    """The phase (rad) of :func:`sine_sweep` at time ``tau`` (s) after the sweep's start.

    ``linear``: ``f(tau) = f_start + (f_end - f_start) tau / sweep_time``;
    ``log``: ``f(tau) = f_start (f_end / f_start) ** (tau / sweep_time)``; the phase is
    ``2 pi`` times the integral of ``f`` from 0 to ``tau`` (as ``scipy.signal.chirp``).
    """
    check_choice("method", method, SWEEP_METHODS)
    tau = jnp.asarray(tau)
    if not jnp.issubdtype(tau.dtype, jnp.floating):
        tau = tau.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    dtype = tau.dtype
    f0 = jnp.asarray(f_start, dtype)
    f1 = jnp.asarray(f_end, dtype)
    T = jnp.asarray(sweep_time, dtype)
    if method == "linear":
        return 2.0 * jnp.pi * (f0 * tau + 0.5 * (f1 - f0) * tau**2 / T)
    # log: 2 pi f0 T (k**(tau/T) - 1) / ln k with k = f1 / f0, and 2 pi f0 tau when k = 1.
    log_k = jnp.log(f1 / f0)
    small = jnp.abs(log_k) < 1e-12
    safe_log_k = jnp.where(small, jnp.ones_like(log_k), log_k)
    swept = 2.0 * jnp.pi * f0 * T * jnp.expm1(safe_log_k * tau / T) / safe_log_k
    return jnp.where(small, 2.0 * jnp.pi * f0 * tau, swept)


def sine_sweep(
    t,
    *,
    amplitude,
    f_start,
    f_end,
    sweep_time,
    start=0.0,
    method: str = "linear",
    taper=0.0,
    side: str = "both",
    n_wheels: int = 2,
    rear_delay=None,
) -> jnp.ndarray:
    """A sine sweep (chirp) in road height, for frequency-response tests.

    ``z = amplitude * sin(phase(t - start))`` for ``start <= t <= start + sweep_time``
    and 0 outside, with the phase of :func:`sweep_phase` (instantaneous frequency from
    ``f_start`` to ``f_end``, linear or logarithmic in time). The sweep starts at zero
    height with full slope; unless the final phase is a multiple of pi, it ends with a
    jump back to 0 — use ``taper`` to fade both ends. The amplitude is of road
    *displacement*: road velocity and acceleration grow with frequency.

    Args:
        t: sample times, s, shape ``(n_samples,)``.
        amplitude: height amplitude, m.
        f_start: instantaneous frequency at the start, Hz (>= 0; > 0 for ``log``).
        f_end: instantaneous frequency at the end, Hz (>= 0; > 0 for ``log``).
        sweep_time: duration of the sweep, s (> 0).
        start: time the sweep starts, s.
        method: ``"linear"`` or ``"log"`` (logarithmic: equal time per octave).
        taper: duration of a raised-cosine fade-in at the start and fade-out at the end,
            s (>= 0, at most ``sweep_time / 2``); 0 (default) for none.
        side: ``"both"``, ``"left"`` or ``"right"``.
        n_wheels: 1, 2 or 4.
        rear_delay: with 4 wheels (required there), the rear wheels' delay, s (see
            :func:`step`).

    Returns:
        Road heights, m, shape ``(n_samples, n_wheels)``.
    """
    t = as_time(t)
    check_choice("method", method, SWEEP_METHODS)
    check_positive("sweep_time", sweep_time)
    freq_check = check_positive if method == "log" else check_nonnegative
    freq_check("f_start", f_start)
    freq_check("f_end", f_end)
    check_nonnegative("taper", taper)
    tp, st = concrete_float(taper), concrete_float(sweep_time)
    if tp is not None and st is not None:
        check_value("taper", taper, lambda v: v <= 0.5 * st, f"<= sweep_time / 2 = {0.5 * st}")
    check_rear_delay(rear_delay, n_wheels)
    return _sine_sweep(
        t,
        amplitude,
        f_start,
        f_end,
        sweep_time,
        start,
        taper,
        0.0 if rear_delay is None else rear_delay,
        method=method,
        side=side,
        n_wheels=n_wheels,
    )


@functools.partial(jax.jit, static_argnames=("method", "side", "n_wheels"))
def _sine_sweep(
    t, amplitude, f_start, f_end, sweep_time, start, taper, rear_delay, *, method, side, n_wheels
):
    dtype = t.dtype
    T = jnp.asarray(sweep_time, dtype)

    def profile(tt):
        tau = tt - jnp.asarray(start, dtype)
        inside = (tau >= 0.0) & (tau <= T)
        tau_c = jnp.clip(tau, 0.0, T)
        phase = sweep_phase(tau_c, f_start=f_start, f_end=f_end, sweep_time=T, method=method)
        fade_out = 1.0 - smooth_unit_step(tau_c, T - taper, taper)
        window = smooth_unit_step(tau_c, 0.0, taper) * fade_out
        # With taper = 0 the fade-out factor would be 0 exactly at tau = T; keep the sample.
        window = jnp.where(jnp.asarray(taper, dtype) > 0, window, jnp.ones_like(window))
        z = jnp.asarray(amplitude, dtype) * jnp.sin(phase) * window
        return jnp.where(inside, z, jnp.zeros_like(z))

    return spread(profile, t, side, n_wheels, rear_delay)
