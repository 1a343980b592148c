"""Linearisation in the thesis's relative state basis (SPEC §3.2), shared by the models."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def relative_basis_linearisation(rhs, n_q, n_u, n_r, transform, road_map):
    """Linearise ``rhs(q, u, r)`` (physical state ``q``) into the relative basis.

    The relative state is ``x = T q + S r`` (``T = transform``, ``S = road_map``), so

        dx/dt = T A_q T^-1 x + T B_q u + (T E_q - T A_q T^-1 S) r + S dr/dt.

    The road-displacement term vanishes for these models (tire forces depend on
    ``z_u - z_r`` only), which leaves ``dx/dt = A x + B u + E dr/dt`` with ``E = S``.

    Returns:
        ``(A, B, E, residual)`` where ``residual`` is the road-displacement coefficient
        (zero up to round-off; returned so tests can check it).
    """
    q0 = jnp.zeros((n_q,))
    u0 = jnp.zeros((n_u,))
    r0 = jnp.zeros((n_r,))
    a_q = jax.jacfwd(rhs, argnums=0)(q0, u0, r0)
    b_q = jax.jacfwd(rhs, argnums=1)(q0, u0, r0)
    e_q = jax.jacfwd(rhs, argnums=2)(q0, u0, r0)
    t_inv = jnp.linalg.inv(transform)
    a = transform @ a_q @ t_inv
    b = transform @ b_q
    residual = transform @ e_q - a @ road_map
    return a, b, road_map, residual
