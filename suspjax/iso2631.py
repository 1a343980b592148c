"""ISO 2631-1 frequency weighting Wk (vertical, whole-body vibration), analog and digital.

ISO 2631-1:1997, Annex A defines Wk (s = j 2 pi f, omega_i = 2 pi f_i) as the product of

* band limiting, 2nd-order Butterworth high pass at f1 and low pass at f2::

      Hh(s) = 1 / (1 + sqrt(2) omega1 / s + (omega1 / s)^2)
      Hl(s) = 1 / (1 + sqrt(2) s / omega2 + (s / omega2)^2)

* the acceleration-velocity transition::

      Ht(s) = (1 + s / omega3) / (1 + s / (Q4 omega4) + (s / omega4)^2)

* the upward step::

      Hs(s) = (1 + s / (Q5 omega5) + (s / omega5)^2) / (1 + s / (Q6 omega6) + (s / omega6)^2)
              * (omega5 / omega6)^2

with f1 = 0.4 Hz, f2 = 100 Hz, f3 = f4 = 12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz, Q5 = 0.91,
f6 = 3.35 Hz, Q6 = 0.91 (:data:`WK_PARAMETERS`). The gain is 0.482 at 1 Hz and 1.054 at
6.3 Hz and matches the standard's table of weighting factors (Table 3, 0.1-400 Hz) to the
printed three digits, within one unit of the last (:data:`WK_TABLE`; at most 0.3 %).

:func:`wk_filter` applies a causal digital version to a time signal: each of the four
analog 2nd-order sections is mapped by the bilinear transform with frequency prewarping
at its own characteristic frequency (capped at a quarter of the sampling rate); the
cascade runs in one ``jax.lax.scan`` over time, each section realised in normal (coupled)
state-space form, which keeps float32 round-off small (~1e-6 relative). At
``dt = 1e-3 s`` its gain is within 0.1 % of :func:`wk_transfer` up to 20 Hz, 0.6 % up to
50 Hz, 1.5 % up to 80 Hz and 3.2 % up to 100 Hz (the bilinear transform compresses the
band towards the 500 Hz Nyquist frequency, where Wk < 0.09 anyway); at ``dt = 2e-3 s``:
0.3 % up to 20 Hz, 2.1 % up to 50 Hz. See :func:`wk_digital_transfer` for any ``dt``.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

#: Parameters of Wk (ISO 2631-1:1997, Annex A, Table A.2): frequencies in Hz.
WK_PARAMETERS: dict[str, float] = {
    "f1": 0.4,
    "f2": 100.0,
    "f3": 12.5,
    "f4": 12.5,
    "Q4": 0.63,
    "f5": 2.37,
    "Q5": 0.91,
    "f6": 3.35,
    "Q6": 0.91,
}

#: ISO 2631-1:1997 Table 3, Wk weighting factors (the printed factor x 1000 / 1000) at the
#: nominal one-third-octave frequencies (Hz).
WK_TABLE: dict[float, float] = {
    0.1: 0.0312,
    0.125: 0.0486,
    0.16: 0.0790,
    0.2: 0.121,
    0.25: 0.182,
    0.315: 0.263,
    0.4: 0.352,
    0.5: 0.418,
    0.63: 0.459,
    0.8: 0.477,
    1.0: 0.482,
    1.25: 0.484,
    1.6: 0.494,
    2.0: 0.531,
    2.5: 0.631,
    3.15: 0.804,
    4.0: 0.967,
    5.0: 1.039,
    6.3: 1.054,
    8.0: 1.036,
    10.0: 0.988,
    12.5: 0.902,
    16.0: 0.768,
    20.0: 0.636,
    25.0: 0.513,
    31.5: 0.405,
    40.0: 0.314,
    50.0: 0.246,
    63.0: 0.186,
    80.0: 0.132,
    100.0: 0.0887,
    125.0: 0.0540,
    160.0: 0.0285,
    200.0: 0.0152,
    250.0: 0.0079,
    315.0: 0.00398,
    400.0: 0.00195,
}


def _analog_sections() -> list[
    tuple[tuple[float, float, float], tuple[float, float, float], float]
]:
    """The four analog sections of Wk as ``(num, den, prewarp_hz)``.

    ``num = (b0, b1, b2)`` and ``den = (a0, a1, a2)`` are the coefficients of
    ``b0 + b1 s + b2 s^2`` over ``a0 + a1 s + a2 s^2``.
    """
    p = WK_PARAMETERS
    w1, w2, w3, w4, w5, w6 = (2.0 * math.pi * p[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6"))
    sqrt2 = math.sqrt(2.0)
    step_gain = (w5 / w6) ** 2
    return [
        # high pass s^2 / (s^2 + sqrt2 w1 s + w1^2), normalised by w1^2
        ((0.0, 0.0, 1.0 / w1**2), (1.0, sqrt2 / w1, 1.0 / w1**2), p["f1"]),
        # low pass
        ((1.0, 0.0, 0.0), (1.0, sqrt2 / w2, 1.0 / w2**2), p["f2"]),
        # acceleration-velocity transition
        ((1.0, 1.0 / w3, 0.0), (1.0, 1.0 / (p["Q4"] * w4), 1.0 / w4**2), p["f4"]),
        # upward step
        (
            (step_gain, step_gain / (p["Q5"] * w5), step_gain / w5**2),
            (1.0, 1.0 / (p["Q6"] * w6), 1.0 / w6**2),
            math.sqrt(p["f5"] * p["f6"]),
        ),
    ]


def wk_transfer(f) -> np.ndarray:
    """The analog Wk frequency response ``H(j 2 pi f)`` (complex, dimensionless).

    Args:
        f: frequency or array of frequencies, Hz (> 0).

    Returns:
        numpy complex array of the shape of ``f``; ``abs`` of it is the weighting factor.
    """
    s = 2j * np.pi * np.asarray(f, dtype=float)
    h = np.ones_like(s)
    for (b0, b1, b2), (a0, a1, a2), _ in _analog_sections():
        h = h * (b0 + b1 * s + b2 * s**2) / (a0 + a1 * s + a2 * s**2)
    return h


def wk_gain(f) -> np.ndarray:
    """``abs(wk_transfer(f))``: the Wk weighting factor at ``f`` (Hz)."""
    return np.abs(wk_transfer(f))


@functools.lru_cache(maxsize=64)
def _sos_rows(dt: float) -> tuple[tuple[float, ...], ...]:
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0, got {dt}")
    rows = []
    for (b0, b1, b2), (a0, a1, a2), f_warp in _analog_sections():
        wp = 2.0 * math.pi * min(f_warp, 0.25 / dt)
        k = wp / math.tan(wp * dt / 2.0)
        num = [b0 + b1 * k + b2 * k**2, 2.0 * (b0 - b2 * k**2), b0 - b1 * k + b2 * k**2]
        den = [a0 + a1 * k + a2 * k**2, 2.0 * (a0 - a2 * k**2), a0 - a1 * k + a2 * k**2]
        rows.append(tuple([c / den[0] for c in num] + [1.0] + [c / den[0] for c in den[1:]]))
    return tuple(rows)


def wk_sos(dt: float) -> np.ndarray:
    """Digital Wk as second-order sections for sample interval ``dt`` (s).

    Bilinear transform of each analog section, ``s = K (1 - z^-1) / (1 + z^-1)`` with
    ``K = w_p / tan(w_p dt / 2)``, prewarped at ``w_p = 2 pi min(f_section, 1 / (4 dt))``
    (each section's gain is exact at its own characteristic frequency as long as that lies
    below a quarter of the sampling rate): the high pass at f1, the low pass at f2, the
    transition at f4, the step at sqrt(f5 f6).

    Returns:
        float64 array of shape ``(4, 6)``, rows ``[b0, b1, b2, 1, a1, a2]`` (scipy's ``sos``
        layout), for ``H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``.
    """
    return np.array(_sos_rows(float(dt)), dtype=np.float64)


@functools.lru_cache(maxsize=64)
def _normal_form(dt: float) -> tuple[tuple[float, ...], ...]:
    """Each section of :func:`wk_sos` as a normal-form (coupled) state-space realisation.

    ``H(z) = d + (r1 z + r2) / (z^2 + a1 z + a2)`` with poles ``sigma +- j omega``::

        y      = c1 x1 + c2 x2 + d u
        x1'    = sigma x1 - omega x2 + u
        x2'    = omega x1 + sigma x2

    with ``c1 = r1``, ``c2 = (r2 + r1 sigma) / omega``. Unlike a direct form, whose
    round-off reaches the output through ``1 / A(z)`` (a gain of ~1e5 at DC for the 0.4 Hz
    high pass at 1 kHz), the rotation keeps round-off noise small: float32 is accurate.
    Rows ``(sigma, omega, c1, c2, d)``.
    """
    rows = []
    for b0, b1, b2, _, a1, a2 in _sos_rows(dt):
        disc = a2 - 0.25 * a1**2
        if not disc > 0.0:  # the bilinear transform keeps Wk's complex pole pairs complex
            raise ValueError(f"Wk section with real poles at dt={dt}")
        sigma, omega = -0.5 * a1, math.sqrt(disc)
        r1, r2 = b1 - b0 * a1, b2 - b0 * a2
        rows.append((sigma, omega, r1, (r2 + r1 * sigma) / omega, b0))
    return tuple(rows)


def wk_digital_transfer(f, dt: float) -> np.ndarray:
    """The frequency response of the digital filter :func:`wk_filter` uses (complex).

    Args:
        f: frequency or array of frequencies, Hz (below the Nyquist frequency ``0.5 / dt``).
        dt: sample interval, s.
    """
    z_inv = np.exp(-2j * np.pi * np.asarray(f, dtype=float) * dt)
    h = np.ones_like(z_inv)
    for b0, b1, b2, _, a1, a2 in wk_sos(dt):
        h = h * (b0 + b1 * z_inv + b2 * z_inv**2) / (1.0 + a1 * z_inv + a2 * z_inv**2)
    return h


def wk_filter(signal: jnp.ndarray, dt: float) -> jnp.ndarray:
    """Wk-weight a time signal with the causal digital filter (zero initial state).

    Pure, ``jit``-able and differentiable (a ``lax.scan`` over time; no Python loop over
    samples). The filter starts at rest, which matches a simulation that starts at static
    equilibrium; the 0.4 Hz high pass has a time constant of about 0.6 s.

    Args:
        signal: acceleration (m/s^2), time along axis 0 with any trailing shape.
        dt: sample interval, s (a Python float: static).

    Returns:
        The weighted signal, same shape and dtype as ``signal`` (m/s^2).
    """
    signal = jnp.asarray(signal)
    if not jnp.issubdtype(signal.dtype, jnp.inexact):
        signal = signal.astype(jnp.result_type(float))
    sections = _normal_form(float(dt))
    state0 = jnp.zeros((len(sections), 2) + signal.shape[1:], signal.dtype)

    def step(state, u):
        new_state = []
        for i, (sigma, omega, c1, c2, d) in enumerate(sections):  # static: 4 sections
            x1, x2 = state[i, 0], state[i, 1]
            y = c1 * x1 + c2 * x2 + d * u
            new_state.append(jnp.stack([sigma * x1 - omega * x2 + u, omega * x1 + sigma * x2]))
            u = y
        return jnp.stack(new_state), u

    _, out = jax.lax.scan(step, state0, signal)
    return out
