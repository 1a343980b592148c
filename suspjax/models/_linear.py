"""Linearisation in the thesis's relative state basis (SPEC §3.2), shared by the models."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def jacobians_at_equilibrium(rhs, n_q: int, n_u: int, n_r: int):
    """``(d rhs/dq, d rhs/du, d rhs/dr)`` of ``rhs(q, u, r)`` at ``q = u = r = 0``.

    Traced, not compiled on its own: each model jits its whole ``linearise`` once per
    model object (a closure over the vehicle parameters jitted here compiled again on
    every call: 0.15–0.25 s per linearisation, docs/PERFORMANCE.md attempt 73).
    """
    q, u, r = jnp.zeros((n_q,)), jnp.zeros((n_u,)), jnp.zeros((n_r,))
    return tuple(jax.jacfwd(rhs, argnums=i)(q, u, r) for i in range(3))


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
    a_q, b_q, e_q = jacobians_at_equilibrium(rhs, n_q, n_u, n_r)
    t_inv = jnp.linalg.inv(transform)
    a = transform @ a_q @ t_inv
    b = transform @ b_q
    residual = transform @ e_q - a @ road_map
    return a, b, road_map, residual
