"""A differentiable continuous-time algebraic Riccati solver in JAX (SPEC §5.4).

:func:`solve_care` solves

    Aᵀ X + X A − (X B + N) R⁻¹ (X B + N)ᵀ + Q = 0

for the stabilising solution ``X`` (``A − B K`` Hurwitz with ``K = R⁻¹ (Bᵀ X + Nᵀ)``).
It is pure JAX (``jit``/``vmap``-able, no host callbacks, no data-dependent Python
control flow) and differentiable with respect to every argument by implicit
differentiation: the tangent ``dX`` of the solution solves the Lyapunov equation of
the closed loop,

    A_clᵀ dX + dX A_cl = −(dQ + dAᵀ X + X dA − X dB K − Kᵀ dBᵀ X − dN K − Kᵀ dNᵀ + Kᵀ dR K),

so no derivative ever runs through the iterations of the forward solve. The rule is a
``jax.custom_jvp``, so forward mode, reverse mode (JAX transposes the linear solve)
and higher derivatives all work.

The forward solve, in float64, agrees with ``scipy.linalg.solve_continuous_are`` to
about 1e-14 relative on the suspjax models (1e-9 is what the tests demand):

1. the cross term is removed (``A ← A − B R⁻¹ Nᵀ``, ``Q ← Q − N R⁻¹ Nᵀ``);
2. the state is rescaled by a diagonal matrix of powers of two that balances the
   Hamiltonian (Osborne's iteration, made symplectic), because the models' ``A`` are badly
   scaled (entries from ~1 to ~4e3 in SI units) and their weights even more so;
3. the matrix sign function of the Hamiltonian (Newton iteration with determinant
   scaling, at most ``max_sign_iterations`` steps) gives the stable invariant subspace and
   ``X`` by a least-squares solve;
4. a fixed number of Newton (Kleinman) steps in defect-correction form polish ``X``.

Lyapunov equations are solved as Kronecker-product linear systems (``n² × n²``),
which is direct and cheap for the state sizes here (``n ≤ ~16``; memory grows as ``n⁴``).

``Q`` and ``R`` are used through their symmetric parts, so the derivative with respect
to an off-diagonal entry is the derivative of the symmetrised problem.

The public solvers are ``jax.jit``-compiled (like ``jax.scipy.linalg``'s): called eagerly
they compile once per shape and dtype; inside a caller's ``jit`` they are inlined.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

__all__ = ["care_residual", "solve_care", "solve_continuous_lyapunov"]

_BALANCE_SWEEPS = 8


def _float_dtype(*arrays):
    dtype = jnp.result_type(*arrays)
    if not jnp.issubdtype(dtype, jnp.inexact):
        dtype = jnp.result_type(float)
    return dtype


def _sym(m):
    return 0.5 * (m + m.T)


def _osborne_scaling(magnitude):
    """Diagonal ``s`` (powers of two) that balances ``S⁻¹ M S`` for ``M = magnitude ≥ 0``.

    Sequential Osborne sweeps in 1-norm: index ``i`` is rescaled so that its off-diagonal
    row and column sums of the scaled matrix agree,
    ``s_i ← sqrt(Σ_j M_ij s_j / Σ_j M_ji / s_j)``. Rows or columns that are zero are left alone.
    The result only conditions the computation (it is a similarity), so it carries no
    gradient.
    """
    magnitude = jax.lax.stop_gradient(magnitude)
    m = magnitude.shape[0]
    off = magnitude * (1.0 - jnp.eye(m, dtype=magnitude.dtype))
    tiny = jnp.finfo(magnitude.dtype).tiny

    def body(k, log_s):
        i = k % m
        s = jnp.exp2(log_s)
        row = jnp.dot(off[i], s)
        col = jnp.dot(off[:, i], 1.0 / s)
        ok = (row > tiny) & (col > tiny)
        new = 0.5 * (jnp.log2(jnp.where(ok, row, 1.0)) - jnp.log2(jnp.where(ok, col, 1.0)))
        return log_s.at[i].set(jnp.where(ok, new, log_s[i]))

    log_s = jax.lax.fori_loop(0, _BALANCE_SWEEPS * m, body, jnp.zeros((m,), magnitude.dtype))
    return jnp.exp2(jnp.round(log_s))


def _lyapunov_kron(a, q):
    n = a.shape[0]
    eye = jnp.eye(n, dtype=a.dtype)
    op = jnp.kron(a, eye) + jnp.kron(eye, a)
    return jnp.linalg.solve(op, q.reshape(n * n)).reshape(n, n)


@jax.jit
def solve_continuous_lyapunov(a, q):
    """Solve ``A X + X Aᵀ = Q`` (the convention of ``scipy.linalg.solve_continuous_lyapunov``).

    Args:
        a: shape ``(n, n)``; the equation has a unique solution when no two eigenvalues of
            ``A`` sum to zero (e.g. ``A`` Hurwitz).
        q: shape ``(n, n)``.

    Returns:
        ``X``, shape ``(n, n)`` (symmetric when ``Q`` is). Differentiable (through the
        linear solve). ``A`` is balanced by a diagonal similarity first.
    """
    dtype = _float_dtype(a, q)
    a = jnp.asarray(a, dtype)
    q = jnp.asarray(q, dtype)
    d = _osborne_scaling(jnp.abs(a))
    # X = D X~ D with A~ = D⁻¹ A D:  A~ X~ + X~ A~ᵀ = D⁻¹ Q D⁻¹.
    a_bal = a * d[None, :] / d[:, None]
    q_bal = q / (d[:, None] * d[None, :])
    x_bal = _lyapunov_kron(a_bal, q_bal)
    return x_bal * (d[:, None] * d[None, :])


def care_residual(a, b, q, r, x, n=None):
    """``Aᵀ X + X A − (X B + N) R⁻¹ (X B + N)ᵀ + Q`` (zero at a solution)."""
    xb_n = x @ b if n is None else x @ b + n
    return a.T @ x + x @ a - xb_n @ jnp.linalg.solve(r, xb_n.T) + q


def _sign_function(z, max_iterations):
    """Matrix sign function by the scaled Newton iteration ``Z ← (Z/c + c Z⁻¹) / 2``.

    ``c = |det Z|^(1/m)`` (Byers' determinant scaling) until the iteration has nearly
    converged, then ``c = 1`` for the final quadratically convergent steps.
    """
    m = z.shape[0]
    eps = jnp.finfo(z.dtype).eps
    tol = 10.0 * m * eps

    def cond(carry):
        k, _, change = carry
        return (k < max_iterations) & (change > tol)

    def body(carry):
        k, z, change = carry
        z_inv = jnp.linalg.inv(z)
        _, logabsdet = jnp.linalg.slogdet(z)
        scale = jnp.where(change > 1e-2, jnp.exp(-logabsdet / m), 1.0)
        z_new = 0.5 * (scale * z + z_inv / scale)
        change = jnp.sum(jnp.abs(z_new - z)) / jnp.maximum(jnp.sum(jnp.abs(z_new)), eps)
        return k + 1, z_new, change

    init = (jnp.asarray(0), z, jnp.asarray(jnp.inf, z.dtype))
    _, z, _ = jax.lax.while_loop(cond, body, init)
    return z


def _care_forward(a, b, q, r, n_cross, max_sign_iterations, newton_steps):
    nx = a.shape[0]
    # Remove the cross term: u = v − R⁻¹ Nᵀ x turns it into a standard problem.
    r_inv_bt = jnp.linalg.solve(r, b.T)
    r_inv_nt = jnp.linalg.solve(r, n_cross.T)
    a0 = a - b @ r_inv_nt
    q0 = _sym(q - n_cross @ r_inv_nt)
    g0 = _sym(b @ r_inv_bt)

    # Symplectic diagonal scaling x = D x~:  A~ = D⁻¹ A D, G~ = D⁻¹ G D⁻¹, Q~ = D Q D, X~ = D X D.
    hamiltonian = jnp.block([[a0, -g0], [-q0, -a0.T]])
    s = _osborne_scaling(jnp.abs(hamiltonian))
    d = jnp.exp2(jnp.round(0.5 * (jnp.log2(s[:nx]) - jnp.log2(s[nx:]))))
    a1 = a0 * d[None, :] / d[:, None]
    g1 = g0 / (d[:, None] * d[None, :])
    q1 = q0 * (d[:, None] * d[None, :])

    w = _sign_function(jnp.block([[a1, -g1], [-q1, -a1.T]]), max_sign_iterations)
    eye = jnp.eye(nx, dtype=a.dtype)
    # (W + I) [I; X] = 0 on the stable invariant subspace [I; X].
    lhs = jnp.concatenate([w[:nx, nx:], w[nx:, nx:] + eye], axis=0)
    rhs = -jnp.concatenate([w[:nx, :nx] + eye, w[nx:, :nx]], axis=0)
    x1 = _sym(jnp.linalg.lstsq(lhs, rhs)[0])

    def newton(_, x):
        # Defect correction: A_clᵀ Δ + Δ A_cl = −Res(X), A_cl = A − G X.
        res = _sym(a1.T @ x + x @ a1 - x @ g1 @ x + q1)
        a_cl = a1 - g1 @ x
        return _sym(x + solve_continuous_lyapunov(a_cl.T, -res))

    x1 = jax.lax.fori_loop(0, newton_steps, newton, x1)
    return x1 / (d[:, None] * d[None, :])


@functools.partial(jax.custom_jvp, nondiff_argnums=(5, 6))
def _care(a, b, q, r, n_cross, max_sign_iterations, newton_steps):
    return _care_forward(a, b, q, r, n_cross, max_sign_iterations, newton_steps)


@_care.defjvp
def _care_jvp(max_sign_iterations, newton_steps, primals, tangents):
    a, b, q, r, n_cross = primals
    da, db, dq, dr, dn = tangents
    x = _care(a, b, q, r, n_cross, max_sign_iterations, newton_steps)
    k = jnp.linalg.solve(r, b.T @ x + n_cross.T)
    a_cl = a - b @ k
    xdb_k = x @ db @ k
    dn_k = dn @ k
    m = dq + da.T @ x + x @ da - xdb_k - xdb_k.T - dn_k - dn_k.T + k.T @ dr @ k
    dx = solve_continuous_lyapunov(a_cl.T, -m)
    return x, _sym(dx)


@functools.partial(jax.jit, static_argnames=("max_sign_iterations", "newton_steps"))
def solve_care(a, b, q, r, n=None, *, max_sign_iterations: int = 100, newton_steps: int = 3):
    """Stabilising solution of the continuous-time algebraic Riccati equation.

    Solves ``Aᵀ X + X A − (X B + N) R⁻¹ (X B + N)ᵀ + Q = 0`` (``scipy``'s
    ``solve_continuous_are(a, b, q, r, s=N)``); the optimal gain of ``u = −K x`` for the
    cost ``∫ xᵀ Q x + 2 xᵀ N u + uᵀ R u dt`` is then ``K = R⁻¹ (Bᵀ X + Nᵀ)``.

    Args:
        a: state matrix, shape ``(n, n)``.
        b: input matrix, shape ``(n, m)``.
        q: state weight, shape ``(n, n)``, symmetric (its symmetric part is used).
        r: input weight, shape ``(m, m)``, symmetric positive definite (symmetric part used).
        n: optional cross weight, shape ``(n, m)``; ``[[Q, N], [Nᵀ, R]]`` should be positive
            semidefinite.
        max_sign_iterations: cap on the sign-function iterations (it usually stops after
            10-20 on its own).
        newton_steps: fixed number of Newton refinement steps after the sign function.

    Returns:
        ``X``, shape ``(n, n)``, symmetric. Differentiable with respect to ``a, b, q, r, n``.
        Needs ``(A, B)`` stabilisable and no Hamiltonian eigenvalue on the imaginary axis;
        otherwise the result is meaningless (check it with :func:`care_residual`).
    """
    dtype = _float_dtype(a, b, q, r) if n is None else _float_dtype(a, b, q, r, n)
    a = jnp.asarray(a, dtype)
    b = jnp.asarray(b, dtype)
    q = _sym(jnp.asarray(q, dtype))
    r = _sym(jnp.asarray(r, dtype))
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"a must be square, got shape {a.shape}")
    nx, nu = b.shape
    if a.shape[0] != nx or q.shape != (nx, nx) or r.shape != (nu, nu):
        raise ValueError(f"inconsistent shapes: a {a.shape}, b {b.shape}, q {q.shape}, r {r.shape}")
    n_cross = jnp.zeros((nx, nu), dtype) if n is None else jnp.asarray(n, dtype)
    if n_cross.shape != (nx, nu):
        raise ValueError(f"n must have shape {(nx, nu)}, got {n_cross.shape}")
    return _care(a, b, q, r, n_cross, max_sign_iterations, newton_steps)
