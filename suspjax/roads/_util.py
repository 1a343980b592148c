"""Private helpers shared by the road generators: argument checks, wheel masks, ramps."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

#: Which wheels a one-sided input acts on. Wheel 0 is left, wheel 1 right (SPEC §2); on
#: the full car "left" is wheels 0 and 2 (front and rear left), "right" wheels 1 and 3.
SIDES: tuple[str, ...] = ("both", "left", "right")

#: Wheel counts a road can have: 1 (quarter car), 2 (front axle: left, right) or 4 (full
#: car: front left, front right, rear left, rear right; the rear wheels see the front
#: wheels' road ``rear_delay = wheelbase / speed`` later).
N_WHEELS: tuple[int, ...] = (1, 2, 4)

_N_WHEELS_ALLOWED = (
    "(1 = quarter car, 2 = front axle with wheel 0 left and wheel 1 right, 4 = full car: "
    "front left, front right, rear left, rear right)"
)


def check_n_wheels(n_wheels) -> None:
    if (
        not isinstance(n_wheels, (int, np.integer))
        or isinstance(n_wheels, bool)
        or (n_wheels not in N_WHEELS)
    ):
        raise ValueError(
            f"n_wheels={n_wheels!r} is not allowed: n_wheels must be one of {N_WHEELS} "
            + _N_WHEELS_ALLOWED
        )


def check_rear_delay(rear_delay, n_wheels: int) -> None:
    """``rear_delay`` (s) is required with 4 wheels (>= 0) and refused otherwise."""
    if n_wheels == 4:
        if rear_delay is None:
            raise ValueError(
                "rear_delay=None is not allowed with n_wheels=4: give the time the rear wheels "
                "meet the road after the front ones, wheelbase / speed, in s"
            )
        check_nonnegative("rear_delay", rear_delay)
    elif rear_delay is not None:
        raise ValueError(
            f"rear_delay={rear_delay!r} is not allowed with n_wheels={n_wheels!r}: "
            "rear_delay is only used with n_wheels=4 (full car)"
        )


def concrete_float(value) -> float | None:
    """``float(value)`` when it is a concrete scalar, ``None`` when traced or not a scalar."""
    try:
        return float(value)
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return None


def check_value(name: str, value, ok: Callable[[float], bool], allowed: str) -> None:
    """Raise ``ValueError`` naming ``name``, ``value`` and ``allowed`` if a concrete value fails.

    Traced values (inside ``jit``/``vmap``/``grad``) cannot be checked and pass through.
    """
    v = concrete_float(value)
    # float("20") is 20.0: a string is refused here, not read as the number it spells
    if isinstance(value, (str, bytes)) or (v is not None and not ok(v)):
        raise ValueError(f"{name}={value!r} is not allowed: {name} must be {allowed}")


def check_positive(name: str, value) -> None:
    check_value(name, value, lambda v: v > 0.0 and np.isfinite(v), "a finite number > 0")


def check_nonnegative(name: str, value) -> None:
    check_value(name, value, lambda v: v >= 0.0 and np.isfinite(v), "a finite number >= 0")


def check_choice(name: str, value, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(f"{name}={value!r} is not allowed: {name} must be one of {allowed}")


def as_time(t) -> jnp.ndarray:
    """The time samples as a 1-D floating-point array (s); integers become the default float."""
    t = jnp.asarray(t)
    if t.ndim != 1:
        raise ValueError(f"t must be a 1-D array of times in s, got shape {t.shape}")
    if not jnp.issubdtype(t.dtype, jnp.floating):
        t = t.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    return t


def wheel_mask(side: str, n_wheels: int) -> np.ndarray:
    """0/1 weights, shape ``(n_wheels,)``: which wheels an input with ``side`` acts on."""
    check_n_wheels(n_wheels)
    check_choice("side", side, SIDES)
    if n_wheels == 1:
        if side != "both":
            raise ValueError(
                f"side={side!r} is not allowed with n_wheels=1: a quarter car has one wheel, "
                "so side must be 'both'"
            )
        return np.ones((1,))
    axle = {
        "both": np.array([1.0, 1.0]),
        "left": np.array([1.0, 0.0]),
        "right": np.array([0.0, 1.0]),
    }[side]
    return np.tile(axle, n_wheels // 2)


def to_wheels(profile: jnp.ndarray, side: str, n_wheels: int) -> jnp.ndarray:
    """Spread a 1-D profile ``(n_samples,)`` onto wheels: ``(n_samples, n_wheels)``."""
    mask = jnp.asarray(wheel_mask(side, n_wheels), profile.dtype)
    return profile.reshape(-1, 1) * mask.reshape(1, -1)


def spread(profile_at: Callable, t: jnp.ndarray, side: str, n_wheels: int, rear_delay):
    """A profile ``profile_at(times) -> (n_samples,)`` on the wheels, ``(n_samples, n_wheels)``.

    With 4 wheels the front wheels see ``profile_at(t)`` and the rear ones the same road
    ``rear_delay`` s later, ``profile_at(t - rear_delay)`` (exactly, not interpolated).
    """
    if n_wheels != 4:
        return to_wheels(profile_at(t), side, n_wheels)
    delay = jnp.asarray(rear_delay, t.dtype)
    axle = jnp.asarray(wheel_mask(side, 2), t.dtype).reshape(1, -1)
    front = profile_at(t).reshape(-1, 1) * axle
    rear = profile_at(t - delay).reshape(-1, 1) * axle
    return jnp.concatenate([front, rear], axis=1)


def smooth_unit_step(t: jnp.ndarray, start, rise_time) -> jnp.ndarray:
    """0 before ``start``, 1 after ``start + rise_time``, a raised-cosine (C1) ramp between.

    ``rise_time = 0`` gives the ideal step: 1 for ``t >= start``. Works with traced
    ``start`` and ``rise_time`` (the gradient with respect to ``start`` is zero for an
    ideal step).
    """
    dtype = t.dtype
    start = jnp.asarray(start, dtype)
    rise_time = jnp.asarray(rise_time, dtype)
    smooth = rise_time > 0
    safe_rise = jnp.where(smooth, rise_time, jnp.ones_like(rise_time))
    s = jnp.clip((t - start) / safe_rise, 0.0, 1.0)
    ramp = 0.5 * (1.0 - jnp.cos(jnp.pi * s))
    ideal = (t >= start).astype(dtype)
    return jnp.where(smooth, ramp, ideal)
