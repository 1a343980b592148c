"""Tests of suspjax.roads: grids, deterministic inputs and ISO 8608 random roads."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import signal

from suspjax import roads
from suspjax.fast import roads as fast_roads

DT = 1e-3


#: One grid for the deterministic tests (every new shape recompiles each jnp operation).
T3 = roads.time_grid(3.0, DT)


@pytest.fixture(scope="module")
def t():
    return T3


# --------------------------------------------------------------------------- grid


def test_time_grid_shape_spacing_and_dtype():
    t = roads.time_grid(2.0, 1e-3)
    assert t.shape == (4001,)
    assert t.dtype == jnp.float64  # conftest enables x64
    np.testing.assert_allclose(np.diff(np.asarray(t)), 5e-4, rtol=1e-12)
    assert float(t[0]) == 0.0
    np.testing.assert_allclose(float(t[-1]), 2.0, rtol=1e-12)
    assert roads.time_grid(1.0, 0.1, dtype=jnp.float32).dtype == jnp.float32
    # n_steps = round(duration / dt)
    assert roads.time_grid(1.04, 0.1).shape == (21,)


@pytest.mark.parametrize(
    ("duration", "dt", "name"),
    [(0.0, 1e-3, "duration"), (-1.0, 1e-3, "duration"), (1.0, 0.0, "dt"), (1.0, -1e-3, "dt")],
)
def test_time_grid_rejects_nonpositive(duration, dt, name):
    with pytest.raises(ValueError, match=f"{name}="):
        roads.time_grid(duration, dt)


def test_time_grid_rejects_zero_steps_and_non_numbers():
    with pytest.raises(ValueError, match="at least 1 step"):
        roads.time_grid(1e-4, 1e-3)
    with pytest.raises(ValueError, match="dt="):
        roads.time_grid(1.0, "fast")


def test_stack_roads(t):
    a = roads.step(t, height=0.1)
    b = roads.bump(t, height=0.05, length=1.0, speed=10.0)
    batch = roads.stack_roads([a, b])
    assert batch.shape == (2, t.shape[0], 2)
    with pytest.raises(ValueError, match="one shape"):
        roads.stack_roads([a, a[:-2]])
    with pytest.raises(ValueError, match="at least one"):
        roads.stack_roads([])


# ------------------------------------------------------------------- deterministic

GENERATORS = {
    "step": lambda t, n: roads.step(t, height=0.1, start=0.5, n_wheels=n),
    "double_step": lambda t, n: roads.double_step(
        t, height=0.1, start=0.5, second_start=1.5, n_wheels=n
    ),
    "obstacle": lambda t, n: roads.obstacle(t, n_wheels=n),
    "bump": lambda t, n: roads.bump(t, height=0.05, length=2.0, speed=10.0, n_wheels=n),
    "sine_sweep": lambda t, n: roads.sine_sweep(
        t, amplitude=0.01, f_start=1.0, f_end=10.0, sweep_time=2.0, n_wheels=n
    ),
    "iso8608": lambda t, n: roads.iso8608(jax.random.key(0), t, n_wheels=n),
}


@pytest.mark.parametrize("name", sorted(GENERATORS))
@pytest.mark.parametrize("n_wheels", [1, 2])
def test_shapes_and_dtypes(name, n_wheels):
    t64 = T3
    road = GENERATORS[name](t64, n_wheels)
    assert road.shape == (t64.shape[0], n_wheels)
    assert road.dtype == jnp.float64
    assert bool(jnp.all(jnp.isfinite(road)))
    road32 = GENERATORS[name](t64.astype(jnp.float32), n_wheels)
    assert road32.dtype == jnp.float32
    np.testing.assert_allclose(road32, road, atol=2e-5 * max(1.0, float(jnp.max(jnp.abs(road)))))


def test_integer_times_become_float():
    road = roads.step(jnp.arange(4), height=0.1, start=2)
    assert jnp.issubdtype(road.dtype, jnp.floating)
    np.testing.assert_array_equal(road[:, 0], [0.0, 0.0, 0.1, 0.1])


def test_ideal_step_reaches_height(t):
    road = np.asarray(roads.step(t, height=0.08, start=1.0))
    tn = np.asarray(t)
    assert np.all(road[tn < 1.0] == 0.0)
    np.testing.assert_array_equal(road[tn >= 1.0], 0.08)


def test_smooth_step_is_c1_and_timed(t):
    h, t0, tr = 0.05, 1.0, 0.2
    road = np.asarray(roads.step(t, height=h, start=t0, rise_time=tr))[:, 0]
    tn = np.asarray(t)
    assert np.all(road[tn <= t0] == 0.0)
    np.testing.assert_allclose(road[tn >= t0 + tr], h, rtol=1e-12)
    np.testing.assert_allclose(road[np.argmin(np.abs(tn - (t0 + tr / 2)))], h / 2, rtol=1e-9)
    assert np.all(np.diff(road) >= 0.0)
    # C1: the slope is continuous (no jump at either end), peak pi h / (2 tr) in the middle.
    slope = np.diff(road) / np.diff(tn)
    assert np.max(np.abs(np.diff(slope))) < 0.01 * np.max(slope)
    np.testing.assert_allclose(np.max(slope), np.pi * h / (2 * tr), rtol=1e-3)


@pytest.mark.parametrize("side", ["left", "right"])
def test_one_sided_step_leaves_other_wheel_level(t, side):
    road = np.asarray(roads.step(t, height=0.1, start=0.5, side=side))
    bumped, level = (0, 1) if side == "left" else (1, 0)
    assert np.all(road[:, level] == 0.0)
    assert road[-1, bumped] == pytest.approx(0.1)


def test_side_errors(t):
    with pytest.raises(ValueError, match="n_wheels=1"):
        roads.step(t, height=0.1, side="left", n_wheels=1)
    with pytest.raises(ValueError, match="side='middle'.*'both', 'left', 'right'"):
        roads.step(t, height=0.1, side="middle")
    with pytest.raises(ValueError, match="n_wheels=4"):
        roads.step(t, height=0.1, n_wheels=4)
    with pytest.raises(ValueError, match="rise_time=-0.1"):
        roads.step(t, height=0.1, rise_time=-0.1)
    with pytest.raises(ValueError, match="1-D"):
        roads.step(jnp.zeros((3, 2)), height=0.1)


def test_double_step_is_cumulative(t):
    tn = np.asarray(t)
    road = np.asarray(roads.double_step(t, height=0.05, start=0.5, second_start=1.5))
    np.testing.assert_allclose(road[(tn >= 0.5) & (tn < 1.5)], 0.05)
    np.testing.assert_allclose(road[tn >= 1.5], 0.10)
    assert np.all(road[tn < 0.5] == 0.0)
    other = np.asarray(
        roads.double_step(
            t, height=0.05, start=0.5, second_start=1.5, second_height=-0.02, rise_time=0.1
        )
    )
    np.testing.assert_allclose(other[-1], 0.03, rtol=1e-12)
    with pytest.raises(ValueError, match="second_start=0.2"):
        roads.double_step(t, height=0.05, start=0.5, second_start=0.2)


def test_obstacle_ramp_timing(t):
    tn = np.asarray(t)
    road = np.asarray(roads.obstacle(t))  # paper 001: h = 0.035 m at 1 s, 20 m/s, L = 0.5 m
    assert road.shape == (t.shape[0], 1)
    z = road[:, 0]
    end = 1.0 + 0.5 / 20.0
    assert np.all(z[tn <= 1.0] == 0.0)
    ramp = (tn > 1.0) & (tn < end - 1e-9)
    assert np.all((z[ramp] > 0.0) & (z[ramp] < 0.035))
    np.testing.assert_allclose(z[tn >= end], 0.035, rtol=1e-12)  # stays raised
    ideal = np.asarray(roads.obstacle(t, ramp_length=0.0))[:, 0]
    np.testing.assert_array_equal(ideal, np.where(tn >= 1.0, 0.035, 0.0))
    with pytest.raises(ValueError, match="speed=0"):
        roads.obstacle(t, speed=0.0)


@pytest.mark.parametrize("shape", ["cosine", "half_sine"])
def test_bump_peak_and_back_to_zero(t, shape):
    h, length, speed, t0 = 0.06, 2.0, 10.0, 0.5
    road = np.asarray(
        roads.bump(t, height=h, length=length, speed=speed, start=t0, shape=shape, side="right")
    )
    tn = np.asarray(t)
    z = road[:, 1]
    assert np.all(road[:, 0] == 0.0)
    t_end = t0 + length / speed
    assert np.all(z[(tn < t0) | (tn > t_end + 1e-12)] == 0.0)
    np.testing.assert_allclose(z.max(), h, rtol=1e-12)
    np.testing.assert_allclose(tn[np.argmax(z)], t0 + length / (2 * speed), atol=1e-9)
    assert np.all(z >= 0.0)
    with pytest.raises(ValueError, match="shape='square'"):
        roads.bump(t, height=h, length=length, speed=speed, shape="square")
    with pytest.raises(ValueError, match="length=0"):
        roads.bump(t, height=h, length=0.0, speed=speed)


@pytest.mark.parametrize("method", ["linear", "log"])
def test_sine_sweep_matches_scipy_chirp(t, method):
    tn = np.asarray(t)
    t0, T, f0, f1, a = 0.5, 2.4, 0.5, 20.0, 0.01
    road = np.asarray(
        roads.sine_sweep(
            t, amplitude=a, f_start=f0, f_end=f1, start=t0, sweep_time=T, method=method
        )
    )
    np.testing.assert_array_equal(road[:, 0], road[:, 1])
    inside = (tn >= t0) & (tn <= t0 + T)
    assert np.all(road[~inside] == 0.0)
    scipy_method = "linear" if method == "linear" else "logarithmic"
    ref = a * signal.chirp(tn[inside] - t0, f0, T, f1, method=scipy_method, phi=-90)
    np.testing.assert_allclose(road[inside, 0], ref, atol=1e-9 * a)


def test_sine_sweep_frequency_from_zero_crossings(t):
    f0, f1, T = 2.0, 10.0, 3.0
    z = np.asarray(roads.sine_sweep(t, amplitude=0.02, f_start=f0, f_end=f1, sweep_time=T))[:, 0]
    tn = np.asarray(t)
    # Sign changes strictly inside the sweep, located by linear interpolation.
    idx = np.nonzero(np.signbit(z[1:-1]) != np.signbit(z[2:]))[0] + 1
    tc = tn[idx] - z[idx] * (tn[idx + 1] - tn[idx]) / (z[idx + 1] - z[idx])
    f_measured = 0.5 / np.diff(tc)  # half a period between zero crossings
    f_expected = f0 + (f1 - f0) * (0.5 * (tc[1:] + tc[:-1])) / T
    np.testing.assert_allclose(f_measured, f_expected, rtol=2e-3)


def test_sine_sweep_taper_and_errors(t):
    z = np.asarray(
        roads.sine_sweep(t, amplitude=0.01, f_start=2.0, f_end=7.0, sweep_time=2.0, taper=0.3)
    )[:, 0]
    tn = np.asarray(t)
    assert abs(z[np.argmin(np.abs(tn - 2.0))]) < 1e-12  # faded out at the end
    assert np.max(np.abs(z)) <= 0.01 + 1e-15
    with pytest.raises(ValueError, match="method='cubic'"):
        roads.sine_sweep(t, amplitude=0.01, f_start=1.0, f_end=2.0, sweep_time=1.0, method="cubic")
    with pytest.raises(ValueError, match="f_start=0"):
        roads.sine_sweep(t, amplitude=0.01, f_start=0.0, f_end=2.0, sweep_time=1.0, method="log")
    with pytest.raises(ValueError, match="taper=0.8"):
        roads.sine_sweep(t, amplitude=0.01, f_start=1.0, f_end=2.0, sweep_time=1.0, taper=0.8)


def test_deterministic_roads_are_differentiable_and_jit(t):
    def peak_energy(height, start, rise_time):
        return jnp.sum(roads.step(t, height=height, start=start, rise_time=rise_time) ** 2)

    g_h, g_s = jax.grad(peak_energy, argnums=(0, 1))(0.1, 1.0, 0.2)
    assert np.isfinite(g_h) and np.isfinite(g_s)
    eps = 1e-6
    fd = (peak_energy(0.1, 1.0 + eps, 0.2) - peak_energy(0.1, 1.0 - eps, 0.2)) / (2 * eps)
    np.testing.assert_allclose(g_s, fd, rtol=1e-5)
    heights = jnp.array([0.01, 0.02, 0.03])
    batch = jax.jit(jax.vmap(lambda h: roads.bump(t, height=h, length=1.0, speed=5.0)))(heights)
    assert batch.shape == (3, t.shape[0], 2)
    np.testing.assert_allclose(jnp.max(batch, axis=(1, 2)), heights, rtol=1e-12)


# ------------------------------------------------------------------------ ISO 8608


#: One small grid for the quick ISO 8608 tests (each new shape or option set recompiles).
SMALL_T = jnp.linspace(0.0, 5.0, 501)


def test_iso8608_class_table_and_psd():
    expected = [16, 64, 256, 1024, 4096, 16384, 65536, 262144]
    assert list(roads.ISO8608_CLASSES) == list("ABCDEFGH")
    np.testing.assert_allclose(list(roads.ISO8608_CLASSES.values()), np.array(expected) * 1e-6)
    assert roads.ISO8608_CLASS_BOUNDS["A"] == pytest.approx((8e-6, 32e-6))
    assert roads.ISO8608_CLASS_BOUNDS["C"] == pytest.approx((128e-6, 512e-6))
    n = jnp.array([0.05, 0.1, 0.2, 1.0])
    np.testing.assert_allclose(
        roads.class_psd("c", n), 256e-6 * np.array([4.0, 1.0, 0.25, 0.01]), rtol=1e-12
    )
    np.testing.assert_allclose(roads.class_psd(100e-6, 0.1), 100e-6)
    f = jnp.array([1.0, 10.0])
    np.testing.assert_allclose(
        roads.temporal_psd("D", f, speed=20.0), roads.class_psd("D", f / 20.0) / 20.0
    )
    # variance = integral of G_d over [n_min, n_max] = G_d(n0) n0^2 (1/n_min - 1/n_max)
    np.testing.assert_allclose(
        roads.class_variance("B"), 64e-6 * 0.01 * (1 / 0.011 - 1 / 2.83), rtol=1e-12
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"road_class": "X"}, r"road_class='X'.*'A', 'B'.*'H'.*case-insensitive"),
        ({"road_class": "AB"}, r"road_class='AB'"),
        ({"road_class": -1e-4}, r"road_class=-0.0001"),
        ({"tracks": "mirrored"}, r"tracks='mirrored'.*'identical', 'independent', 'correlated'"),
        ({"tracks": "correlated"}, r"correlation=None"),
        ({"tracks": "correlated", "correlation": 1.5}, r"correlation=1.5.*\[0, 1\]"),
        ({"tracks": "identical", "correlation": 0.5}, r"correlation=0.5.*tracks='identical'"),
        ({"n_wheels": 3}, r"n_wheels=3"),
        ({"speed": -5.0}, r"speed=-5.0"),
        ({"n_components": 0}, r"n_components=0"),
        ({"n_min": 1.0, "n_max": 0.5}, r"n_max=0.5"),
        ({"spacing": "octave"}, r"spacing='octave'"),
        ({"fade_in": -1.0}, r"fade_in=-1.0"),
        ({"n_wheels": 2.0}, r"n_wheels=2.0"),
        ({"n_max": float("inf")}, r"n_max=inf.*finite"),
        ({"waviness": "2"}, r"waviness='2'"),
        ({"speed": "20"}, r"speed='20'"),
    ],
)
def test_iso8608_errors(kwargs, match):
    t = SMALL_T
    with pytest.raises(ValueError, match=match):
        roads.iso8608(jax.random.key(0), t, **kwargs)
    if kwargs.get("n_wheels", 2) != 3:  # the fast generator refuses 3 wheels in its own words
        with pytest.raises(ValueError, match=match):
            fast_roads.iso8608_batch(jax.random.key(0), 0.01, 1e-3, 2, **kwargs)


def test_iso8608_class_letter_is_case_insensitive():
    t = SMALL_T
    key = jax.random.key(7)
    np.testing.assert_array_equal(
        roads.iso8608(key, t, road_class="d"), roads.iso8608(key, t, road_class=" D ")
    )
    with pytest.raises(ValueError, match="road_class='I'"):
        roads.class_psd("I", 0.1)


def test_iso8608_determinism_and_seeds():
    t = SMALL_T
    a = roads.iso8608(jax.random.key(42), t, tracks="independent")
    b = roads.iso8608(jax.random.key(42), t, tracks="independent")
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(roads.iso8608(42, t, tracks="independent"), a)  # int seed
    np.testing.assert_array_equal(roads.iso8608(jax.random.PRNGKey(42), t, tracks="independent"), a)
    c = roads.iso8608(jax.random.key(43), t, tracks="independent")
    assert float(jnp.max(jnp.abs(a - c))) > 1e-3
    assert float(jnp.max(jnp.abs(a[:, 0] - a[:, 1]))) > 1e-3  # independent tracks differ
    centred = roads.iso8608(jax.random.key(42), t, tracks="independent", jitter=False)
    assert bool(jnp.all(jnp.isfinite(centred))) and float(jnp.max(jnp.abs(centred - a))) > 1e-3


def test_iso8608_tracks_share_the_left_track():
    t = SMALL_T
    key = jax.random.key(3)
    same = roads.iso8608(key, t, tracks="identical")
    np.testing.assert_array_equal(same[:, 0], same[:, 1])
    quarter = roads.iso8608(key, t, n_wheels=1)
    assert quarter.shape == (SMALL_T.shape[0], 1)
    for tracks, rho in (("independent", None), ("correlated", 0.3)):
        other = roads.iso8608(key, t, tracks=tracks, correlation=rho)
        np.testing.assert_array_equal(other[:, 0], same[:, 0])
    np.testing.assert_array_equal(quarter[:, 0], same[:, 0])
    # A frequency-dependent correlation of 1 (0) is the identical (independent) case.
    full = roads.iso8608(key, t, tracks="correlated", correlation=jnp.ones_like)
    np.testing.assert_allclose(full[:, 1], same[:, 1], atol=1e-14)
    none = roads.iso8608(key, t, tracks="correlated", correlation=jnp.zeros_like)
    indep = roads.iso8608(key, t, tracks="independent")
    np.testing.assert_allclose(none, indep, atol=1e-14)


def test_iso8608_fade_in():
    t = T3
    key = jax.random.key(1)
    faded = np.asarray(roads.iso8608(key, t, road_class="E", fade_in=0.5))
    raw = np.asarray(roads.iso8608(key, t, road_class="E", fade_in=0.0))
    tn = np.asarray(t)
    np.testing.assert_array_equal(faded[0], 0.0)
    assert abs(raw[0, 0]) > 0.0
    np.testing.assert_array_equal(faded[tn >= 0.5], raw[tn >= 0.5])
    assert np.all(np.abs(faded) <= np.abs(raw) + 1e-15)


def test_iso8608_batch_matches_single_roads():
    t = SMALL_T
    key = jax.random.key(11)
    batch = roads.iso8608_batch(key, t, 3, road_class="B", tracks="correlated", correlation=0.5)
    assert batch.shape == (3, 501, 2)
    keys = jax.random.split(key, 3)
    for i in range(3):
        single = roads.iso8608(keys[i], t, road_class="B", tracks="correlated", correlation=0.5)
        np.testing.assert_allclose(batch[i], single, rtol=1e-12, atol=1e-15)
    assert float(jnp.max(jnp.abs(batch[0] - batch[1]))) > 1e-4
    with pytest.raises(ValueError, match="n_roads=0"):
        roads.iso8608_batch(key, t, 0)


def test_iso8608_jit_and_grad_wrt_speed():
    t = SMALL_T
    key = jax.random.key(5)
    f = jax.jit(lambda k, v: roads.iso8608(k, t, speed=v, road_class="C"))
    np.testing.assert_allclose(f(key, 15.0), roads.iso8608(key, t, speed=15.0), rtol=1e-12)

    def energy(v):
        return jnp.sum(roads.iso8608(key, t, speed=v) ** 2)

    g = jax.grad(energy)(15.0)
    eps = 1e-5
    fd = (energy(15.0 + eps) - energy(15.0 - eps)) / (2 * eps)
    np.testing.assert_allclose(g, fd, rtol=1e-5)


# Spectrum check. The sinusoid amplitudes are deterministic (only phases and in-bin
# frequencies are random), so every realisation carries the class PSD band by band:
# the Welch estimate deviates only through leakage across band edges and the beating
# of lines closer than the Welch resolution. Averaged over octave bands it is within a
# few per cent (measured: < 5 %); the test allows +-15 %, and the fitted log-log slope
# must be -2 +- 0.1.
OCTAVES = 0.04 * 2.0 ** np.arange(6)  # lower edges, cycles/m: 0.04 .. 2.56 cycles/m


@pytest.mark.parametrize(
    ("road_class", "speed", "seed"),
    [("B", 10.0, 0), ("B", 25.0, 1), ("E", 10.0, 2), ("E", 25.0, 3)],
)
def test_iso8608_spectrum_matches_class_psd(road_class, speed, seed):
    fs, duration = 200.0, 160.0  # Nyquist 100 Hz > speed * n_max = 71 Hz
    t = jnp.arange(int(duration * fs)) / fs
    z = roads.iso8608(
        jax.random.key(seed), t, road_class=road_class, speed=speed, n_wheels=1, fade_in=0.0
    )
    f, p = signal.welch(np.asarray(z[:, 0]), fs=fs, nperseg=int(20.0 * fs))  # 0.05 Hz bins
    n = f[1:] / speed  # spatial frequency, cycles/m
    g = np.asarray(roads.temporal_psd(road_class, f[1:], speed=speed))  # G_d(f/V) / V
    p = p[1:]
    ratios, centres, levels = [], [], []
    for lo in OCTAVES:
        band = (n >= lo) & (n < 2.0 * lo)
        ratios.append(p[band].mean() / g[band].mean())
        centres.append(np.sqrt(2.0) * lo)
        levels.append(p[band].mean() * speed)  # back to G_d, m^3
    np.testing.assert_allclose(ratios, 1.0, atol=0.15)
    slope = np.polyfit(np.log(centres), np.log(levels), 1)[0]
    assert slope == pytest.approx(-2.0, abs=0.1)
    # The total variance is the integral of G_d over [n_min, n_max].
    np.testing.assert_allclose(np.var(z), roads.class_variance(road_class), rtol=0.15)


def test_iso8608_linear_spacing_spectrum():
    fs, speed = 200.0, 20.0
    t = jnp.arange(int(160.0 * fs)) / fs
    z = roads.iso8608(jax.random.key(9), t, speed=speed, n_wheels=1, spacing="linear")
    f, p = signal.welch(np.asarray(z[:, 0]), fs=fs, nperseg=int(20.0 * fs))
    n = f[1:] / speed
    g = np.asarray(roads.temporal_psd("C", f[1:], speed=speed))
    for lo in OCTAVES[2:]:  # linear bins (0.011 cycles/m wide) resolve only the upper octaves
        band = (n >= lo) & (n < 2.0 * lo)
        assert p[1:][band].mean() / g[band].mean() == pytest.approx(1.0, abs=0.15)


@pytest.mark.parametrize("rho", [0.0, 0.6, 0.9])
def test_iso8608_coherence(rho):
    fs = 200.0
    t = jnp.arange(int(160.0 * fs)) / fs
    tracks = "independent" if rho == 0.0 else "correlated"
    z = np.asarray(
        roads.iso8608(
            jax.random.key(4),
            t,
            tracks=tracks,
            correlation=None if rho == 0.0 else rho,
            fade_in=0.0,
        )
    )
    f, coh = signal.coherence(z[:, 0], z[:, 1], fs=fs, nperseg=400)  # 0.5 Hz bins, 159 segs
    band = (f > 1.0) & (f < 50.0)
    # Magnitude-squared coherence = rho^2; the Welch estimate is biased up by ~1/K.
    assert coh[band].mean() == pytest.approx(rho**2, abs=0.05)


def test_iso8608_ensemble_variance_and_correlation():
    # Across many roads at fixed times: E[z^2] = class_variance, corr(left, right) = rho.
    t = jnp.array([1.0, 4.0, 7.0, 10.0])
    z = np.asarray(
        roads.iso8608_batch(
            jax.random.key(2),
            t,
            8000,
            road_class="C",
            tracks="correlated",
            correlation=0.6,
            fade_in=0.0,
            n_components=128,
        )
    )
    var = float(roads.class_variance("C"))
    left, right = z[:, :, 0].ravel(), z[:, :, 1].ravel()
    assert np.mean(left**2) / var == pytest.approx(1.0, abs=0.06)
    assert np.mean(right**2) / var == pytest.approx(1.0, abs=0.06)
    assert np.mean(left * right) / np.sqrt(np.mean(left**2) * np.mean(right**2)) == pytest.approx(
        0.6, abs=0.05
    )
