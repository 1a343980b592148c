"""``sin`` and ``cos`` from plain arithmetic (Cody-Waite reduction and Taylor polynomials).

Why not ``jnp.sin``: inside the batched closed loop XLA:CPU duplicates a transcendental into
every fused kernel that consumes it (31 sines in one compiled step where 4 are needed, see
docs/PERFORMANCE.md), and ``lax.optimization_barrier`` does not stop it. Arithmetic is
duplicated too, but it is cheap. The result is accurate to a few ulp for any argument below
about 1e6 rad in float32 (1e9 in float64) and differentiable: ``d sin = cos dx``,
``d cos = −sin dx`` (a custom JVP — autodiff of the Horner chains tripled the gradient's
operations for no accuracy).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# pi/2 split in two parts (Cody-Waite): the first has few significant bits, so k * part1 is
# exact for moderate k and the reduced argument keeps its precision.
_HALF_PI_1 = 1.5703125
_HALF_PI_2 = math.pi / 2 - 1.5703125
_TWO_OVER_PI = 2.0 / math.pi


def _terms(dtype) -> int:
    # |r| <= pi/4: the first omitted Taylor term is below the dtype's epsilon.
    return 6 if jnp.finfo(dtype).bits <= 32 else 10


@jax.custom_jvp
def sincos(x):
    """``(sin x, cos x)`` elementwise, for a floating array ``x`` (rad)."""
    x = jnp.asarray(x)
    dtype = x.dtype
    k = jnp.round(x * _TWO_OVER_PI)
    r = (x - k * _HALF_PI_1) - k * _HALF_PI_2
    r2 = r * r
    n = _terms(dtype)
    # sin r = r (1 - r^2/3! + r^4/5! - ...), cos r = 1 - r^2/2! + r^4/4! - ... (Horner)
    s = jnp.ones_like(r)
    c = jnp.ones_like(r)
    for j in range(n - 1, 0, -1):
        s = 1.0 - r2 * s / ((2 * j) * (2 * j + 1))
        c = 1.0 - r2 * c / ((2 * j - 1) * (2 * j))
    s = r * s
    q = k.astype(jnp.int32) & 3
    swap = (q & 1) == 1
    sin_x = jnp.where(swap, c, s)
    cos_x = jnp.where(swap, s, c)
    sin_x = jnp.where(q >= 2, -sin_x, sin_x)
    cos_x = jnp.where((q == 1) | (q == 2), -cos_x, cos_x)
    return sin_x, cos_x


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)


@jax.custom_jvp
def with_derivative(x, sin_x, cos_x):
    """``(sin_x, cos_x)``, given as the sine and cosine of ``x``, with the derivative
    ``(cos_x dx, −sin_x dx)``. The batched core passes its fenced values (see
    :func:`suspjax.fast.simulate`): the backward pass then reads the materialised ``sin``/``cos``
    instead of recomputing the polynomials in its consumers (gradient −2 %,
    docs/PERFORMANCE.md, attempts 40, 50). The tangents of ``sin_x``, ``cos_x`` (which
    equal it) are not read, so reverse mode does not compute them; higher derivatives go
    through them and stay exact."""
    return sin_x, cos_x


@with_derivative.defjvp
def _with_derivative_jvp(primals, tangents):
    _, s, c = primals
    dx = tangents[0]
    return (s, c), (c * dx, -s * dx)
