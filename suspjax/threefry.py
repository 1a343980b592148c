"""``jax.random``'s ``split``, ``fold_in`` and ``uniform`` for Threefry keys, bit for bit, with
the hash written out as straight-line integer arithmetic.

Why: on CPU JAX lowers each Threefry-2x32 hash as a rolled loop (five iterations of four
rounds, a ``while`` in the HLO), and XLA compiles every such loop on its own. A tuning
step drew through ten of them (the step's ``fold_in``, one ``split`` per batch, then per
track a ``fold_in``, a ``split`` and two ``uniform``). Unrolled, the same hash is a chain
of adds, rotates and xors that XLA fuses with what reads it (what JAX itself emits on
GPU): the 16-road sampler's XLA compile 1.46 → 0.64 s, the tuning step's ≈ 5 s compile
0.3–1.2 s shorter in fresh processes (docs/PERFORMANCE.md, attempt 102).

The results are those of ``jax.random`` with JAX's default implementation,
``threefry2x32``, and its ``jax_threefry_partitionable`` layout (JAX's default since
0.5); tests compare them bit for bit. For any other key implementation or layout, a batch
of keys, or an argument this module does not draw (a float64 ``uniform``, a negative size),
each function calls ``jax.random`` itself, so a caller never has to check which it got.
Keys are ``jax.random`` keys, typed (``jax.random.key``) or raw ``uint32 (2,)``
(``jax.random.PRNGKey``), and come back in the kind they were given.
"""

from __future__ import annotations

import functools
import math
import operator

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

_IMPL = "threefry2x32"
# Threefry-2x32's rotation constants and key-schedule parity (Salmon et al., "Parallel
# random numbers: as easy as 1, 2, 3", SC 2011; JAX's jax._src.random.threefry2x32).
_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)


def _is_typed(key) -> bool:
    return jnp.issubdtype(key.dtype, jax.dtypes.prng_key)


def supported(key) -> bool:
    """Whether this module computes the draws of ``key`` itself: one Threefry key (else each
    function calls ``jax.random``, which also says what is wrong with a key it refuses)."""
    dtype, shape = getattr(key, "dtype", None), getattr(key, "shape", None)
    if dtype is None or shape is None or not jax.config.jax_threefry_partitionable:
        return False
    if jnp.issubdtype(dtype, jax.dtypes.prng_key):
        return shape == () and str(jax.random.key_impl(key)) == _IMPL
    # a raw key, as jax.random reads it only by default: it may warn about or refuse raw
    # keys (jax_legacy_prng_key), or answer them with typed ones (jax_enable_custom_prng)
    return (
        dtype == jnp.uint32
        and shape == (2,)
        and str(jax.config.jax_default_prng_impl) == _IMPL
        and jax.config.jax_legacy_prng_key == "allow"
        and not jax.config.jax_enable_custom_prng
    )


def _rotate_left(x, r: int):
    return lax.bitwise_or(
        lax.shift_left(x, np.uint32(r)), lax.shift_right_logical(x, np.uint32(32 - r))
    )


# lax, not jax.numpy: each jax.numpy operator is a call of its own to trace, and the hash
# is 120 of them (the 16-road sampler traced in 0.48 s so, 0.19 s with lax, 0.09 s with
# jax.random's draws). jit(inline=True): a call with the same shapes reuses a trace.
@functools.partial(jax.jit, inline=True)
def hash_2x32(k1, k2, x1, x2):
    """The Threefry-2x32 block cipher (20 rounds) of counts ``(x1, x2)`` under key ``(k1, k2)``.

    All ``uint32``, each rank-0 or of one common shape; returns the two output words.
    """
    # lax's binary ops broadcast a rank-0 operand, so scalar keys need no broadcast
    ks = (k1, k2, lax.bitwise_xor(lax.bitwise_xor(k1, k2), _PARITY))
    x1, x2 = lax.add(x1, ks[0]), lax.add(x2, ks[1])
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x1 = lax.add(x1, x2)
            x2 = lax.bitwise_xor(_rotate_left(x2, r), x1)
        x1 = lax.add(x1, ks[(i + 1) % 3])
        x2 = lax.add(lax.add(x2, ks[(i + 2) % 3]), np.uint32(i + 1))
    return x1, x2


def _data(key):
    data = jax.random.key_data(key) if _is_typed(key) else key
    return data[..., 0], data[..., 1]


def _like(key, k1, k2):
    data = jnp.stack([k1, k2], axis=-1)
    return jax.random.wrap_key_data(data, impl=_IMPL) if _is_typed(key) else data


def _shape(shape) -> tuple[int, ...] | None:
    """``shape`` as a tuple of sizes if this module draws it (``None``: ``jax.random`` does)."""
    try:
        dims = tuple(operator.index(d) for d in (shape if np.ndim(shape) else (shape,)))
    except TypeError:
        return None
    if any(d < 0 for d in dims) or math.prod(dims) >= 2**32:
        return None
    return dims


def _counts(shape):
    """The low words of a 64-bit iota of ``shape`` (its high words are 0 below 2**32 draws)."""
    return jnp.arange(math.prod(shape), dtype=jnp.uint32).reshape(shape)


def split(key, num: int | tuple[int, ...] = 2):
    """``jax.random.split(key, num)``."""
    shape = _shape(num)
    if not supported(key) or shape is None:
        return jax.random.split(key, num)
    k1, k2 = _data(key)
    b1, b2 = hash_2x32(k1, k2, jnp.uint32(0), _counts(shape))
    return _like(key, b1, b2)


def fold_in(key, data):
    """``jax.random.fold_in(key, data)``."""
    if not supported(key) or np.ndim(data):
        return jax.random.fold_in(key, data)
    k1, k2 = _data(key)
    # jax.random folds the 64-bit seed (0, data) in as the count pair of one block
    word = jnp.asarray(data, dtype=jnp.uint32)
    b1, b2 = hash_2x32(k1, k2, jnp.uint32(0), word)
    return _like(key, b1, b2)


def uniform(key, shape=(), dtype=jnp.float32):
    """``jax.random.uniform(key, shape, dtype)`` on ``[0, 1)``; drawn here in float32 only.

    Unlike ``jax.random.uniform``, whose default dtype follows ``jax_enable_x64``, the
    default is float32.
    """
    dims = _shape(shape)
    if not supported(key) or dims is None or jnp.dtype(dtype) != jnp.float32:
        return jax.random.uniform(key, shape, dtype)
    k1, k2 = _data(key)
    b1, b2 = hash_2x32(k1, k2, jnp.uint32(0), _counts(dims))
    bits = b1 ^ b2
    # 23 random mantissa bits under the exponent of 1.0: a float in [1, 2), less 1 (exact,
    # and never -0.0, so jax.random's max with minval = 0 and its scaling by 1 change nothing)
    one = np.array(1.0, np.float32).view(np.uint32)
    return lax.bitcast_convert_type((bits >> np.uint32(9)) | one, jnp.float32) - np.float32(1.0)
