"""ISO 2631-1 Wk: analog gains against the standard's table, digital filter against analog."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

from suspjax.iso2631 import (
    WK_TABLE,
    wk_digital_transfer,
    wk_filter,
    wk_gain,
    wk_sos,
    wk_transfer,
)

DT = 1e-3


def test_wk_gain_matches_iso_table():
    # Table 3 prints the factors to three significant digits (x 1000): 0.5 % covers the
    # rounding of every entry, 0.1 Hz to 400 Hz.
    freqs = np.array(list(WK_TABLE))
    table = np.array(list(WK_TABLE.values()))
    np.testing.assert_allclose(wk_gain(freqs), table, rtol=5e-3)


@pytest.mark.parametrize(
    "f, gain",
    [
        (0.5, 0.418),
        (1.0, 0.482),
        (2.0, 0.531),
        (4.0, 0.967),
        (6.3, 1.054),
        (8.0, 1.036),
        (16.0, 0.768),
        (31.5, 0.405),
        (63.0, 0.186),
    ],
)
def test_wk_spot_values(f, gain):
    # within one unit of the last printed digit (the table gives factor x 1000)
    assert abs(wk_gain(f) - gain) <= 1e-3


def test_wk_shape_and_asymptotes():
    assert abs(wk_gain(1.0) - 0.48) < 0.005
    assert abs(wk_gain(6.3) - 1.05) < 0.005
    h = wk_transfer(np.array([[1.0, 2.0], [3.0, 4.0]]))
    assert h.shape == (2, 2) and np.iscomplexobj(h)
    # band limited: vanishes at very low and very high frequency
    assert wk_gain(1e-3) < 1e-4 and wk_gain(1e4) < 1e-4


def test_sos_layout_and_stability():
    sos = wk_sos(DT)
    assert sos.shape == (4, 6)
    np.testing.assert_array_equal(sos[:, 3], 1.0)
    for row in sos:
        assert np.all(np.abs(np.roots(row[3:])) < 1.0)
    with pytest.raises(ValueError):
        wk_sos(0.0)


def test_digital_response_matches_analog_band():
    """Bilinear with prewarping at dt = 1e-3: < 0.1 % to 20 Hz, 0.6 % to 50 Hz, 1.5 % to 80 Hz."""
    for f_max, tol in ((20.0, 1e-3), (50.0, 6e-3), (80.0, 1.5e-2), (100.0, 3.5e-2)):
        f = np.geomspace(0.05, f_max, 300)
        ratio = np.abs(wk_digital_transfer(f, DT)) / wk_gain(f)
        assert np.max(np.abs(ratio - 1.0)) < tol, f_max


@pytest.fixture(scope="module")
def sine_bank():
    freqs = np.array([1.0, 6.3, 20.0, 50.0])
    t = np.arange(10_000) * DT
    x = np.sin(2 * np.pi * t[:, None] * freqs[None, :])
    y = np.asarray(jax.jit(wk_filter, static_argnums=1)(jnp.asarray(x), DT))
    return freqs, t, x, y


def _fit(t, y, f):
    basis = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
    (s, c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return s + 1j * c  # complex amplitude relative to sin(2 pi f t)


def test_filtered_sinusoids_match_analog_gain(sine_bank):
    freqs, t, _, y = sine_bank
    tail = t >= 6.0  # the 0.4 Hz high pass has decayed (time constant ~0.56 s)
    for i, f in enumerate(freqs):
        amp = _fit(t[tail], y[tail, i], f)
        # against the analog weighting: within 1 % up to 50 Hz
        assert abs(abs(amp) / wk_gain(f) - 1.0) < 1e-2, f
        # against the digital filter's own response: the scan implements it exactly
        h = wk_digital_transfer(f, DT)
        assert abs(amp - h) < 1e-6 * abs(h), f


def test_filter_matches_scipy_sosfilt(sine_bank):
    _, _, x, y = sine_bank
    np.testing.assert_allclose(y, scipy.signal.sosfilt(wk_sos(DT), x, axis=0), atol=1e-12)


def test_filter_trailing_shapes_and_dtype():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((400, 2, 3))
    y = np.asarray(wk_filter(jnp.asarray(x), DT))
    assert y.shape == x.shape
    y_flat = np.asarray(wk_filter(jnp.asarray(x[:, 1, 2]), DT))
    np.testing.assert_allclose(y[:, 1, 2], y_flat, atol=1e-14)
    y32 = wk_filter(jnp.asarray(x[:, 0, 0], dtype=jnp.float32), DT)
    assert y32.dtype == jnp.float32


def test_filter_float32_close_to_float64():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(20_000)
    y64 = np.asarray(wk_filter(jnp.asarray(x), DT))
    y32 = np.asarray(wk_filter(jnp.asarray(x, dtype=jnp.float32), DT), dtype=np.float64)
    # normal-form sections: ~1e-6 (a direct form gives ~5e-4 here)
    assert np.sqrt(np.mean((y32 - y64) ** 2)) < 1e-5 * np.sqrt(np.mean(y64**2))


def test_filter_is_linear_and_differentiable():
    rng = np.random.default_rng(2)
    x = jnp.asarray(rng.standard_normal(300))
    v = jnp.asarray(rng.standard_normal(300))
    primal, tangent = jax.jvp(lambda s: wk_filter(s, DT), (x,), (v,))
    np.testing.assert_allclose(tangent, wk_filter(v, DT), atol=1e-12)
    grad = jax.grad(lambda s: jnp.sum(wk_filter(s, DT) ** 2))(jnp.zeros(300))
    assert np.all(np.isfinite(grad))
    # the adjoint of a linear filter: <H x, v> = <x, H^T v>
    _, vjp = jax.vjp(lambda s: wk_filter(s, DT), x)
    np.testing.assert_allclose(jnp.vdot(primal, v), jnp.vdot(x, vjp(v)[0]), rtol=1e-10)
