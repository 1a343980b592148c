"""Random road profiles after ISO 8608, by a sum of sinusoids with random phases (SPEC §4).

ISO 8608 describes a road by the one-sided spatial displacement power spectral density

    G_d(n) = G_d(n0) (n / n0) ** (-w),   n0 = 0.1 cycles/m,  w = 2,

with ``n`` the spatial frequency (cycles/m) and ``G_d`` in m^2/(cycles/m) = m^3. The
classes A..H are given by the geometric mean of ``G_d(n0)`` (:data:`ISO8608_CLASSES`).
At speed ``V`` (m/s) a wheel sees the road at ``x = V t``; the temporal one-sided PSD is
``G(f) = G_d(f / V) / V`` (m^2/Hz), see :func:`temporal_psd`.

Synthesis. The band ``[n_min, n_max]`` is cut into ``n_components`` bins (equal in
``log n`` by default, or equal in ``n``). Bin ``i`` holds one cosine of frequency
``n_i`` (drawn uniformly inside the bin, in ``log n`` for log bins, so the road is
not periodic; or at the bin centre with ``jitter=False``), a uniformly random phase,
and the amplitude ``A_i = sqrt(2 * integral of G_d over the bin)``, so that the
road's variance in every bin — and in total, :func:`class_variance` — is exact:

    z(x) = sum_i A_i cos(2 pi n_i x + phi_i).

The amplitudes are deterministic (only phases and in-bin frequencies are random), so
the spectrum of every realisation matches ``G_d`` band by band, and the height is
close to Gaussian by the central limit theorem (it is not exactly Gaussian).

Two tracks (``n_wheels=2``, wheel 0 left, wheel 1 right): ``z_left = z_1`` and
``z_right = rho z_1 + sqrt(1 - rho**2) z_2`` with ``z_1``, ``z_2`` two independent
syntheses (their own phases and in-bin frequencies), ``rho = 1`` for ``"identical"``,
``0`` for ``"independent"`` and ``correlation`` for ``"correlated"``. Each track keeps
the class PSD; the correlation coefficient of the two heights is ``rho`` and their
magnitude-squared coherence ``rho**2`` at every frequency (``correlation`` may also be
a function of ``n``). The left track depends only on the key, not on ``tracks`` or
``n_wheels``: a quarter-car road equals the left track of the front-axle road drawn
with the same key and options.

Four wheels (``n_wheels=4``, the full car: front left, front right, rear left, rear
right): the front wheels are the two tracks above; each rear wheel runs in its front
wheel's track ``rear_delay`` seconds later (``rear_delay = wheelbase / speed``), i.e. it
sees the same synthesis at ``x = speed (t - rear_delay)`` with the fade-in delayed too,
so ``rear(t) = front(t - rear_delay)`` exactly (0 before the rear wheels start).

Everything is deterministic for a given ``jax.random`` key, pure ``jax.numpy``,
``jit``/``vmap``-able (option strings, ``n_wheels`` and ``n_components`` are static)
and differentiable with respect to ``speed``, the roughness and ``t``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from suspjax import threefry
from suspjax.roads._util import (
    as_time,
    check_choice,
    check_n_wheels,
    check_nonnegative,
    check_positive,
    check_rear_delay,
    check_value,
    concrete_float,
    smooth_unit_step,
)

#: Reference spatial frequency of ISO 8608, cycles/m.
ISO8608_N0: float = 0.1

#: Geometric mean of G_d(n0) per ISO 8608 class, m^3 (m^2 per cycle/m), n0 = 0.1 cycles/m.
ISO8608_CLASSES: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}

#: Class limits of G_d(n0), m^3: each class spans a factor 4 around its geometric mean.
#: ISO 8608 leaves A's lower and H's upper limit open; here they are the factor-2
#: extrapolations (8e-6 and 524288e-6).
ISO8608_CLASS_BOUNDS: dict[str, tuple[float, float]] = {
    letter: (0.5 * g, 2.0 * g) for letter, g in ISO8608_CLASSES.items()
}

#: Ways the left and right tracks relate.
TRACKS: tuple[str, ...] = ("identical", "independent", "correlated")

#: Bin spacings of the synthesis.
SPACINGS: tuple[str, ...] = ("log", "linear")

#: ISO 8608's spatial-frequency range, cycles/m (wavelengths 0.35 m to 91 m).
ISO8608_N_MIN: float = 0.011
ISO8608_N_MAX: float = 2.83


def class_roughness(road_class) -> float | jnp.ndarray:
    """``G_d(n0)``, m^3, of ``road_class``: a class letter A..H (any case) or a number > 0.

    A number is taken as ``G_d(n0)`` itself (m^3), for roads between classes; it may be
    a JAX array (e.g. to differentiate with respect to roughness).

    Raises:
        ValueError: naming the value and what is allowed.
    """
    allowed = (
        f"an ISO 8608 class letter, one of {tuple(ISO8608_CLASSES)} (case-insensitive), "
        "or a number > 0 taken as G_d(n0) in m^3"
    )
    if isinstance(road_class, str):
        letter = road_class.strip().upper()
        if letter not in ISO8608_CLASSES:
            raise ValueError(
                f"road_class={road_class!r} is not allowed: road_class must be {allowed}"
            )
        return ISO8608_CLASSES[letter]
    if isinstance(road_class, bool) or road_class is None:
        raise ValueError(f"road_class={road_class!r} is not allowed: road_class must be {allowed}")
    try:
        jnp.asarray(road_class)
    except TypeError as err:
        raise ValueError(
            f"road_class={road_class!r} is not allowed: road_class must be {allowed}"
        ) from err
    check_value("road_class", road_class, lambda v: v > 0.0 and np.isfinite(v), allowed)
    return road_class


def class_psd(road_class, n, *, waviness=2.0) -> jnp.ndarray:
    """ISO 8608 one-sided spatial displacement PSD ``G_d(n) = G_d(n0) (n / n0) ** -waviness``.

    Args:
        road_class: class letter A..H (case-insensitive) or ``G_d(n0)`` in m^3.
        n: spatial frequency, cycles/m (> 0).
        waviness: the exponent ``w`` (ISO 8608: 2).

    Returns:
        ``G_d(n)``, m^3 (m^2 per cycle/m), the shape of ``n``.
    """
    g0 = class_roughness(road_class)
    n = jnp.asarray(n)
    if not jnp.issubdtype(n.dtype, jnp.floating):
        n = n.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    return jnp.asarray(g0, n.dtype) * (n / ISO8608_N0) ** (-jnp.asarray(waviness, n.dtype))


def temporal_psd(road_class, f, *, speed, waviness=2.0) -> jnp.ndarray:
    """The one-sided temporal PSD a wheel sees at ``speed``: ``G(f) = G_d(f / V) / V``.

    Args:
        road_class: class letter A..H or ``G_d(n0)`` in m^3.
        f: temporal frequency, Hz (> 0).
        speed: vehicle speed ``V``, m/s (> 0).
        waviness: the exponent ``w`` (ISO 8608: 2).

    Returns:
        ``G(f)``, m^2/Hz, the shape of ``f``.
    """
    check_positive("speed", speed)
    f = jnp.asarray(f)
    if not jnp.issubdtype(f.dtype, jnp.floating):
        f = f.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    v = jnp.asarray(speed, f.dtype)
    return class_psd(road_class, f / v, waviness=waviness) / v


def _band_variance(g0, lo, hi, waviness: float):
    """Integral of ``g0 (n / n0) ** -w`` over ``[lo, hi]`` (cycles/m): variance, m^2."""
    if waviness == 1.0:
        return g0 * ISO8608_N0 * jnp.log(hi / lo)
    return (
        g0
        * ISO8608_N0**waviness
        * (hi ** (1.0 - waviness) - lo ** (1.0 - waviness))
        / (1.0 - waviness)
    )


def class_variance(
    road_class,
    *,
    n_min=ISO8608_N_MIN,
    n_max=ISO8608_N_MAX,
    waviness: float = 2.0,
) -> jnp.ndarray:
    """Variance (m^2) of the road height in ``[n_min, n_max]``: the integral of ``G_d``.

    Every :func:`iso8608` road with the same options has exactly this variance in
    expectation over its phases (its square root is the RMS road height, m).
    """
    check_positive("n_min", n_min)
    check_value("n_max", n_max, lambda v: v > float(n_min), f"a number > n_min = {n_min!r}")
    g0 = jnp.asarray(class_roughness(road_class))
    dtype = jnp.result_type(g0.dtype, jax.dtypes.canonicalize_dtype(jnp.float64))
    return _band_variance(
        g0.astype(dtype), jnp.asarray(n_min, dtype), jnp.asarray(n_max, dtype), float(waviness)
    )


def _as_key(key):
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        return jax.random.key(int(key))
    return key


def _check_int(name: str, value, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}={value!r} is not allowed: {name} must be an integer >= {minimum}")


#: Components summed per pass in :func:`_sum_of_cosines` (bounds the working memory).
_CHUNK = 16


def _sum_of_cosines(x, freqs, weights, phases):
    """``sum_i weights_i cos(2 pi freqs_i x + phases_i)`` for every ``x``: shape ``x.shape``.

    The components are summed ``_CHUNK`` at a time in a ``lax.scan`` (each pass
    rematerialised under differentiation), so the working memory is
    ``O(n_samples * _CHUNK)``, not ``O(n_samples * n_components)``, also when vmapped
    over a batch of roads.
    """
    m = freqs.shape[0]
    chunk = min(_CHUNK, m)
    n_chunks = -(-m // chunk)
    pad = n_chunks * chunk - m
    # Padded components have zero weight: they add nothing.
    freqs, weights, phases = (
        jnp.pad(a, (0, pad)).reshape(n_chunks, chunk) for a in (freqs, weights, phases)
    )
    x_col = x.reshape(-1, 1)

    @jax.checkpoint
    def add_chunk(total, chunk_params):
        f, w, p = chunk_params
        arg = 2.0 * jnp.pi * (x_col * f.reshape(1, -1)) + p.reshape(1, -1)
        return total + jnp.sum(w.reshape(1, -1) * jnp.cos(arg), axis=1), None

    total, _ = jax.lax.scan(add_chunk, jnp.zeros(x.shape, x.dtype), (freqs, weights, phases))
    return total


def _check_options(
    *,
    road_class,
    speed,
    n_wheels,
    tracks,
    correlation,
    n_components,
    n_min,
    n_max,
    spacing,
    jitter,
    waviness,
    fade_in,
    rear_delay,
):
    """:func:`iso8608`'s options checked (``ValueError`` naming the one that is not
    allowed); returns ``(g0, waviness)`` as numbers. Shared with :mod:`suspjax.fast.roads`,
    which checks them without tracing a synthesis."""
    g0 = class_roughness(road_class)
    check_positive("speed", speed)
    check_n_wheels(n_wheels)
    check_rear_delay(rear_delay, n_wheels)
    check_choice("tracks", tracks, TRACKS)
    if tracks == "correlated":
        if correlation is None:
            raise ValueError(
                "correlation=None is not allowed with tracks='correlated': give the "
                "correlation coefficient rho in [0, 1] (or a function of n, cycles/m)"
            )
        if not callable(correlation):
            check_value("correlation", correlation, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")
    elif correlation is not None:
        raise ValueError(
            f"correlation={correlation!r} is not allowed with tracks={tracks!r}: "
            "correlation is only used with tracks='correlated'"
        )
    _check_int("n_components", n_components, 1)
    check_positive("n_min", n_min)
    lo_f = concrete_float(n_min)
    check_value(
        "n_max",
        n_max,
        lambda v: np.isfinite(v) and (lo_f is None or v > lo_f),
        f"a finite number > n_min = {n_min!r}",
    )
    check_choice("spacing", spacing, SPACINGS)
    check_choice("jitter", jitter, (True, False))
    w = concrete_float(waviness)
    if w is None or isinstance(waviness, (str, bytes)) or not np.isfinite(w):
        raise ValueError(f"waviness={waviness!r} is not allowed: waviness must be a finite number")
    check_nonnegative("fade_in", fade_in)
    return g0, w


def iso8608(
    key,
    t,
    *,
    road_class="C",
    speed=20.0,
    n_wheels: int = 2,
    tracks: str = "identical",
    correlation: float | Callable | None = None,
    n_components: int = 256,
    n_min=ISO8608_N_MIN,
    n_max=ISO8608_N_MAX,
    spacing: str = "log",
    jitter: bool = True,
    waviness: float = 2.0,
    fade_in=0.5,
    rear_delay=None,
) -> jnp.ndarray:
    """A random ISO 8608 road, seen at constant ``speed`` at the times ``t``.

    See the module docstring for the synthesis. Deterministic for a given ``key``.

    Args:
        key: a ``jax.random`` key (or an int seed, turned into ``jax.random.key(seed)``).
        t: sample times, s, shape ``(n_samples,)`` (usually :func:`time_grid`); the road
            is sampled at ``x = speed * t``, m.
        road_class: ISO 8608 class letter ``"A"`` .. ``"H"`` (case-insensitive), or a
            number > 0 taken as ``G_d(n0)`` in m^3.
        speed: vehicle speed, m/s (> 0).
        n_wheels: 1 (quarter car, one track), 2 (wheel 0 left, wheel 1 right) or 4 (full
            car: front left, front right, rear left, rear right; see the module docstring).
        tracks: with two wheels, ``"identical"`` (the same track under both wheels),
            ``"independent"`` (independent tracks) or ``"correlated"``.
        correlation: for ``tracks="correlated"`` only (required there): ``rho`` in
            [0, 1], the correlation coefficient of the two tracks (their
            magnitude-squared coherence is ``rho**2``); or a function of the spatial
            frequency ``n`` (cycles/m, array) returning ``rho(n)``, clipped to [0, 1].
        n_components: number of sinusoids (bins) per track (>= 1).
        n_min: lowest spatial frequency, cycles/m (> 0; ISO 8608: 0.011).
        n_max: highest spatial frequency, cycles/m (> n_min; ISO 8608: 2.83). Keep
            ``speed * n_max`` below the grid's Nyquist frequency ``1 / dt``.
        spacing: ``"log"`` (bins equal in ``log n``, default: resolves the long waves
            that carry most of the variance) or ``"linear"`` (equal in ``n``).
        jitter: draw each frequency uniformly inside its bin (default; avoids the
            near-periodicity of a regular line spectrum, and gives the second track its
            own frequencies) instead of at the bin centre (geometric centre for log bins).
            With ``jitter=False`` both tracks share the bin-centre frequencies: their
            ensemble correlation is still ``rho``, but the coherence estimated from one
            long record is 1 line by line.
        waviness: the PSD exponent ``w`` (ISO 8608: 2).
        fade_in: duration of a raised-cosine fade-in of the heights over
            ``0 <= t <= fade_in``, s (>= 0; 0 for none), so that the vehicle, which
            starts at equilibrium on a level road, does not start with a jump in road
            height. It lowers the variance in the first ``fade_in`` seconds only.
        rear_delay: with 4 wheels (required there), the time the rear wheels reach a point
            of the road after the front ones, s (>= 0): wheelbase / speed.

    Returns:
        Road heights, m, shape ``(n_samples, n_wheels)``, dtype of ``t`` (floating).

    Raises:
        ValueError: naming the argument, its value and what is allowed.
    """
    t = as_time(t)
    dtype = t.dtype
    g0, w = _check_options(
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
        rear_delay=rear_delay,
    )
    return _synthesise(
        _as_key(key),
        t,
        jnp.asarray(g0, dtype),
        jnp.asarray(speed, dtype),
        jnp.asarray(0.0 if correlation is None or callable(correlation) else correlation, dtype),
        jnp.asarray(n_min, dtype),
        jnp.asarray(n_max, dtype),
        jnp.asarray(fade_in, dtype),
        jnp.asarray(0.0 if rear_delay is None else rear_delay, dtype),
        n_wheels=n_wheels,
        two_tracks=tracks != "identical",
        rho_fn=correlation if callable(correlation) else None,
        m=n_components,
        spacing=spacing,
        jitter=bool(jitter),
        w=w,
    )


def _bins(g0, n_min, n_max, m: int, spacing: str, waviness: float, dtype):
    """The ``m`` bins of the synthesis: ``(lower, upper, amplitudes)``, each ``(m,)``
    (cycles/m, cycles/m, m); shared with :mod:`suspjax.fast.roads`."""
    k = jnp.arange(m + 1, dtype=dtype) / m
    if spacing == "log":
        edges = n_min * (n_max / n_min) ** k
    else:
        edges = n_min + (n_max - n_min) * k
    lower, upper = edges[:-1], edges[1:]
    return lower, upper, jnp.sqrt(2.0 * _band_variance(g0, lower, upper, waviness))


def _draws(key, m: int, dtype, lower, upper, spacing: str, jitter: bool):
    """One independent synthesis from ``key``: (frequencies, phases), each ``(m,)``.

    The draws are float32 whatever ``dtype``, so float32 and float64 runs with one key give
    the same road (to float32 precision).
    """
    k_phase, k_offset = threefry.split(key)
    phases = 2.0 * jnp.pi * threefry.uniform(k_phase, (m,)).astype(dtype)
    if jitter:
        u = threefry.uniform(k_offset, (m,)).astype(dtype)
    else:
        u = jnp.full((m,), 0.5, dtype)
    if spacing == "log":
        return lower * (upper / lower) ** u, phases
    return lower + (upper - lower) * u, phases


@functools.partial(
    jax.jit, static_argnames=("n_wheels", "two_tracks", "rho_fn", "m", "spacing", "jitter", "w")
)
def _synthesise(
    key,
    t,
    g0,
    speed,
    rho,
    n_min,
    n_max,
    fade_in,
    rear_delay,
    *,
    n_wheels,
    two_tracks,
    rho_fn,
    m,
    spacing,
    jitter,
    w,
):
    """The synthesis behind :func:`iso8608`, on validated arguments (jitted, cached)."""
    dtype = t.dtype
    lower, upper, amplitudes = _bins(g0, n_min, n_max, m, spacing, w, dtype)

    def source(j):
        """One independent synthesis: (frequencies, phases), each shape (m,)."""
        return _draws(threefry.fold_in(key, j), m, dtype, lower, upper, spacing, jitter)

    freqs_1, phases_1 = source(0)
    if n_wheels > 1 and two_tracks:
        freqs_2, phases_2 = source(1)

    def tracks_at(tt):
        """The track(s) under one axle at the times ``tt``, faded in: a list of columns."""
        x = speed * tt
        left = _sum_of_cosines(x, freqs_1, amplitudes, phases_1)
        if n_wheels == 1:
            columns = [left]
        elif not two_tracks:
            columns = [left, left]
        elif rho_fn is not None:
            rho_1 = jnp.clip(jnp.asarray(rho_fn(freqs_1), dtype), 0.0, 1.0)
            rho_2 = jnp.clip(jnp.asarray(rho_fn(freqs_2), dtype), 0.0, 1.0)
            right = _sum_of_cosines(x, freqs_1, rho_1 * amplitudes, phases_1) + _sum_of_cosines(
                x, freqs_2, jnp.sqrt(1.0 - rho_2**2) * amplitudes, phases_2
            )
            columns = [left, right]
        else:  # a constant rho; "independent" is rho = 0 (right = z_2 exactly)
            z_2 = _sum_of_cosines(x, freqs_2, amplitudes, phases_2)
            columns = [left, rho * left + jnp.sqrt(1.0 - rho**2) * z_2]
        fade = smooth_unit_step(tt, 0.0, fade_in)
        return [c * fade for c in columns]

    columns = tracks_at(t)
    if n_wheels == 4:  # the rear axle runs in the front axle's tracks, rear_delay later
        columns += tracks_at(t - rear_delay)
    return jnp.stack(columns, axis=1)


def iso8608_batch(key, t, n_roads: int, **kwargs) -> jnp.ndarray:
    """``n_roads`` independent :func:`iso8608` roads: ``(n_roads, n_samples, n_wheels)``, m.

    The roads use the keys ``jax.random.split(key, n_roads)`` (vmapped), so road ``i``
    equals ``iso8608(jax.random.split(key, n_roads)[i], t, **kwargs)``.

    Args:
        key: a ``jax.random`` key (or an int seed).
        t: sample times, s, shape ``(n_samples,)``.
        n_roads: number of roads (>= 1).
        **kwargs: the keyword options of :func:`iso8608`.
    """
    _check_int("n_roads", n_roads, 1)
    keys = threefry.split(_as_key(key), n_roads)
    t = as_time(t)
    return jax.vmap(lambda k: iso8608(k, t, **kwargs))(keys)
