"""Linear quadratic regulator: full-state feedback designed on the linear model (SPEC §5.4).

The design state is the thesis's relative basis (§4.2, :meth:`Model.linearise`), per
corner ``[susp_deflection, body_velocity, tire_deflection, wheel_velocity]``
(``z_s − z_u``, ``ż_s``, ``z_u − z_r``, ``ż_u``; m, m/s, m, m/s), corner 0's block first,
then corner 1's: ``x`` has ``4 n_corners`` entries. The control law is ``u = −K x`` with
``K`` of shape ``(n_corners, 4 n_corners)`` in the SPEC's sign (``u`` pushes the sprung
mass up, SPEC §2); ``K`` has units N/m and N·s/m.

This is the *idealised* full-state LQR the thesis uses: the tire deflection ``z_u − z_r``
needs the road height under the wheel, which no on-board sensor measures, so the
controller reads the harness's ``"tire_deflection"`` observation (available in
simulation only). A realisable LQR needs an observer; that is not this module.

Weights (all return :class:`LQRWeights`, to unpack into :func:`lqr_gain`):

* :func:`thesis_weights` — ``Q = 2 I``, ``R = I`` (thesis §6.3). In SI units this is
  almost passive: the resulting gains are of order 1e-3 N/m and N·s/m.
* :func:`physical_weights` — a quadratic cost on body acceleration, suspension travel,
  tire deflection and force, each normalised by an "acceptable RMS" scale.
* any ``Q``, ``R`` (``N``) a user sets.

:func:`thesis_printed_gain` is the gain printed in the thesis, as a fixed preset.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax.controllers.base import Controller
from suspjax.controllers.riccati import solve_care
from suspjax.models.base import Model

__all__ = [
    "LQR_STATE_KEYS",
    "THESIS_PRINTED_GAIN_ROW",
    "LQRParams",
    "LQRWeights",
    "closed_loop_eigenvalues",
    "lqr_gain",
    "lqr_state",
    "physical_weights",
    "state_feedback",
    "thesis_printed_gain",
    "thesis_weights",
]

#: The per-corner design state, in order (observation keys, see ``OBSERVATION_KEYS``).
LQR_STATE_KEYS: tuple[str, ...] = (
    "susp_deflection",
    "body_velocity",
    "tire_deflection",
    "wheel_velocity",
)

#: The gain row printed in the thesis (§6.3), thesis sign, state ``x1 … x8`` (left, right).
THESIS_PRINTED_GAIN_ROW: tuple[float, ...] = (
    0.0049,
    0.0200,
    -0.1137,
    -0.0096,
    0.0042,
    0.0200,
    -0.1141,
    -0.0096,
)

_N_STATE_PER_CORNER = len(LQR_STATE_KEYS)


class LQRParams(NamedTuple):
    """Full-state feedback gain.

    Attributes:
        gain: ``K``, shape ``(n_corners, 4 n_corners)``, N/m and N·s/m, SPEC sign:
            the force is ``u = −K x`` with ``x`` from :func:`lqr_state`.
    """

    gain: jnp.ndarray


class LQRWeights(NamedTuple):
    """Weights of the cost ``∫ xᵀ Q x + 2 xᵀ N u + uᵀ R u dt``.

    Attributes:
        Q: state weight, shape ``(4 n_corners, 4 n_corners)``.
        R: force weight, shape ``(n_corners, n_corners)``, 1/N².
        N: cross weight, shape ``(4 n_corners, n_corners)``, or ``None``.
    """

    Q: jnp.ndarray
    R: jnp.ndarray
    N: jnp.ndarray | None = None


def lqr_state(observation) -> jnp.ndarray:
    """The design state ``x``, shape ``(4 n_corners,)``, from an observation.

    Per corner ``[susp_deflection, body_velocity, tire_deflection, wheel_velocity]``,
    corner 0 first (the thesis's ``x1 … x8`` on the front axle).
    """
    per_corner = jnp.stack([observation[key] for key in LQR_STATE_KEYS], axis=-1)
    return per_corner.reshape(-1)


def state_feedback() -> Controller:
    """Full-state feedback ``u = −K x`` (SPEC sign); params are :class:`LQRParams`.

    Uses the ``"tire_deflection"`` observation, i.e. the road height: this is the
    idealised full-state LQR of the thesis, not a realisable sensor set-up.
    """

    def init(params):
        del params
        return ()

    def apply(params, observation, state):
        x = lqr_state(observation)
        gain = jnp.asarray(params.gain, x.dtype)
        return -(gain @ x), state

    return Controller(init, apply)


def lqr_gain(model: Model, vehicle: Any, Q, R, N=None) -> jnp.ndarray:
    """Optimal gain ``K = R⁻¹ (Bᵀ X + Nᵀ)`` on ``model.linearise(vehicle)``.

    Args:
        model: the vehicle model (its small-angle, no-lag, no-lift-off linearisation is used).
        vehicle: the model's parameter pytree.
        Q: shape ``(4 n_corners, 4 n_corners)``, symmetric positive semidefinite.
        R: shape ``(n_corners, n_corners)``, symmetric positive definite, 1/N².
        N: optional cross weight, shape ``(4 n_corners, n_corners)``.

    On a model with a ``relative_basis`` ``W`` (the full car, whose 16 relative states have
    2 redundant "warp" directions, see :mod:`suspjax.models.full_car`) the Riccati equation
    is solved on the subspace ``x = W ξ`` (``Wᵀ Q W``, ``Wᵀ N``) and ``K = K_ξ W⁺``: the
    optimum for every state the vehicle can be in on a level road, with no feedback of
    the road's warp (an uncontrollable integrator of the road).

    Returns:
        ``K``, shape ``(n_corners, 4 n_corners)``, SPEC sign (``u = −K x``). Differentiable
        with respect to ``Q``, ``R``, ``N`` and the vehicle parameters (implicit
        differentiation of the Riccati equation, see :mod:`suspjax.controllers.riccati`).
    """
    nx, nu = _N_STATE_PER_CORNER * model.n_corners, model.n_corners
    q, r = jnp.asarray(Q), jnp.asarray(R)
    dtype = jnp.result_type(q, r)
    if not jnp.issubdtype(dtype, jnp.inexact):
        dtype = jnp.result_type(float)
    # A zero cross weight is the design without one: every design is the same program.
    n = jnp.asarray(np.zeros((nx, nu), dtype) if N is None else N)
    for name, value, shape in (("Q", q, (nx, nx)), ("R", r, (nu, nu)), ("N", n, (nx, nu))):
        if value.shape != shape:
            raise ValueError(
                f"{name} must have shape {shape} on the {model.name} model, got {value.shape}"
            )
    a, b, _ = model.linearise(vehicle)
    relative = getattr(model, "relative_basis", None)
    return _gain(a, b, q, r, n, None if relative is None else relative(vehicle))


@jax.jit
def _gain(a, b, q, r, n, w):
    # Arrays only (the model's part, its linearisation, is compiled per model object), so
    # one program per shape serves every model object and weight set of a process: ≈ 20
    # small programs eagerly, docs/PERFORMANCE.md attempt 73. Inlined under an outer trace
    # (the LQR tuning loss).
    left = None
    if w is not None:
        # Design on the subspace the vehicle's own motion reaches, x = W xi (xi = L x):
        # the directions outside it (the full car's warp) are uncontrollable and get no
        # feedback, K = K_xi L.
        w, left = _left_inverse(w)
        a, b, q, n = left @ a @ w, left @ b, w.T @ q @ w, w.T @ n
    x = solve_care(a, b, q, r, n)
    r = 0.5 * (r + r.T).astype(x.dtype)
    gain = jnp.linalg.solve(r, b.T @ x + jnp.asarray(n, x.dtype).T)
    return gain if left is None else gain @ left


def _design_basis(model: Model, vehicle: Any):
    """``(W, L)`` with ``L W = I`` and ``L`` zero outside ``range(W)`` (``L = W⁺``), or
    ``None`` when the relative basis is a minimal state (``model.relative_basis`` is None)."""
    if getattr(model, "relative_basis", None) is None:
        return None
    return _left_inverse(model.relative_basis(vehicle))


def _left_inverse(w):
    w = jnp.asarray(w)
    return w, jnp.linalg.solve(w.T @ w, w.T)


def closed_loop_eigenvalues(model: Model, vehicle: Any, K) -> jnp.ndarray:
    """Eigenvalues of ``A − B K`` on the linear model, shape ``(4 n_corners,)``, complex, 1/s.

    The loop is stable when every real part is negative. (``jnp.linalg.eigvals`` runs on
    the CPU backend.) On a model with a ``relative_basis`` (the full car) they are those of
    the loop on that subspace, shape ``(n,)`` (14 on the full car): the two warp directions
    outside it are not states of the vehicle.
    """
    a, b, _ = model.linearise(vehicle)
    basis = _design_basis(model, vehicle)
    if basis is not None:
        w, left = basis
        a, b = left @ a @ w, left @ b
        K = jnp.asarray(K, a.dtype) @ w
    return jnp.linalg.eigvals(a - b @ jnp.asarray(K, a.dtype))


def thesis_weights(model: Model) -> LQRWeights:
    """The thesis's weights (§6.3): ``Q = 2 I`` (``4 n_corners``), ``R = I`` (``n_corners``).

    In SI units these weights make the force almost free of purpose: on the front axle
    the resulting gains are at most ~6e-3 N/m (tire deflection) and ~1.2e-3 N·s/m (body
    velocity), so the closed loop is the passive suspension to within ~1e-5 in its
    eigenvalues (a 5 cm bump commands forces of order a millinewton).
    """
    n = model.n_corners
    return LQRWeights(2.0 * jnp.eye(_N_STATE_PER_CORNER * n), jnp.eye(n), None)


def _per_corner(scale, n, name):
    scale = jnp.asarray(scale)
    if scale.ndim > 1 or (scale.ndim == 1 and scale.shape != (n,)):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {scale.shape}")
    return jnp.broadcast_to(scale, (n,))


def physical_weights(
    model: Model,
    vehicle: Any,
    *,
    body_acc: Any = 1.0,
    susp_travel: Any = 0.03,
    tire_deflection: Any = 0.006,
    force: Any = 1000.0,
) -> LQRWeights:
    """Weights from a cost on physical outputs, each scaled by an "acceptable RMS".

    The cost is, summed over corners ``i``,

        J = ∫ (a_i / body_acc_i)² + (s_i / susp_travel_i)² + (t_i / tire_deflection_i)²
              + (u_i / force_i)² dt

    with ``a_i = z̈_si`` the body corner acceleration (m/s²), ``s_i = z_si − z_ui`` the
    suspension travel (m), ``t_i = z_ui − z_ri`` the tire deflection (m) and ``u_i`` the
    actuator force (N). The outputs are ``y = C x + D u``; body acceleration depends on the
    force, so with ``W = diag(1/scale²)``

        Q = Cᵀ W C,   N = Cᵀ W D,   R = Dᵀ W D + diag(1 / force²)

    where the acceleration rows of ``C``, ``D`` are the body-velocity rows of the linear
    model's ``A``, ``B``. Only ratios of the scales matter (scaling all of them by the same
    factor leaves the gain unchanged); think of them as the RMS values you would accept,
    on equal terms, on a given road. Each scale is a scalar or one value per corner;
    ``None`` drops that term (``body_acc`` and ``force`` cannot both be ``None``).
    The weights are differentiable with respect to the scales and the vehicle parameters.

    Defaults (1 m/s², 3 cm, 6 mm — about a third of the static tire deflection — and
    1 kN): with white road velocity (an ISO 8608 road; independent left and right tracks
    on the front axle), the stationary RMS body acceleration is about 32 % below passive on
    the quarter car at equal suspension travel (tire deflection +21 %), and about 19 %
    below passive on the front axle with 20 % less travel and about the same (+1 %) tire
    deflection. Gains are of order 1-7 kN/m on the deflections and 1-2 kN·s/m on the body
    velocity (a skyhook-like term); the body mode's damping ratio rises from about 0.22 to
    0.65. On a 5 cm raised-cosine step the peak force is below 1 kN.
    """
    if body_acc is None and force is None:
        raise ValueError("body_acc and force cannot both be None: the force weight R would be 0")
    a, b, _ = model.linearise(vehicle)
    return _physical_weights(a, b, body_acc, susp_travel, tire_deflection, force)


@jax.jit
def _physical_weights(a, b, body_acc, susp_travel, tire_deflection, force):
    # one program per shape, whichever model object (``None`` scales are its structure)
    n = b.shape[1]
    nx = _N_STATE_PER_CORNER * n
    dtype = a.dtype
    q = jnp.zeros((nx, nx), dtype)
    cross = jnp.zeros((nx, n), dtype)
    r = jnp.zeros((n, n), dtype)
    eye = jnp.eye(nx, dtype=dtype)
    if body_acc is not None:
        w = 1.0 / _per_corner(body_acc, n, "body_acc").astype(dtype) ** 2
        rows = [_N_STATE_PER_CORNER * i + 1 for i in range(n)]
        c_acc, d_acc = a[jnp.array(rows)], b[jnp.array(rows)]
        q = q + c_acc.T @ (w[:, None] * c_acc)
        cross = cross + c_acc.T @ (w[:, None] * d_acc)
        r = r + d_acc.T @ (w[:, None] * d_acc)
    for scale, offset, name in (
        (susp_travel, 0, "susp_travel"),
        (tire_deflection, 2, "tire_deflection"),
    ):
        if scale is None:
            continue
        w = 1.0 / _per_corner(scale, n, name).astype(dtype) ** 2
        select = eye[jnp.array([_N_STATE_PER_CORNER * i + offset for i in range(n)])]
        q = q + select.T @ (w[:, None] * select)
    if force is not None:
        r = r + jnp.diag(1.0 / _per_corner(force, n, "force").astype(dtype) ** 2)
    return LQRWeights(q, r, cross if body_acc is not None else None)


def thesis_printed_gain(*, convention: str = "thesis") -> jnp.ndarray:
    """The thesis's printed LQR gain as a fixed front-axle preset, shape ``(2, 8)``, SPEC sign.

    The thesis (§6.3) prints one row,
    ``K = [0.0049 0.0200 −0.1137 −0.0096 0.0042 0.0200 −0.1141 −0.0096]`` (state ``x1 … x8``,
    left block then right), with ``R = [1]``: one row for two actuators. It cannot be
    derived from the printed model (``Q = 2 I``, ``R = I`` on SPEC §3.2 gives gains 10-80 times
    smaller and a 2-row ``K``; one input driving both actuators does not reproduce it
    either), and the text says that "many different values of gain matrix were tried".
    Caveat: this is a fixed gain, not an optimum of any stated cost, and it is tiny — at most
    0.11 N per metre of tire deflection and 0.02 N·s/m on body velocity, against a
    1000 N·s/m, 16.8 kN/m passive suspension. Either sign below keeps the loop stable; its
    eigenvalues move less than 2e-4 1/s from passive. It is, for practical purposes, passive.

    Both actuators receive the same row.

    Args:
        convention: how to read the printed row's sign.

            * ``"thesis"`` (default, literal): the thesis applies ``u_thesis = −K x`` and a
              thesis force acts *downward* on the sprung mass (SPEC §2), so here
              ``u = −u_thesis = +K x``: the returned gain is ``−[K; K]`` (``u = −gain x``).
            * ``"spec"``: the row read as if it were already in the SPEC's (up-positive)
              sign: the returned gain is ``+[K; K]``. Offered because the printed row's
              sign pattern ``(+, +, −, −)`` is that of an LQR designed in the up-positive sign
              on this model, so the thesis's Simulink model may have used that sign.

    Returns:
        The gain for :class:`LQRParams`, shape ``(2, 8)``.
    """
    row = jnp.asarray(THESIS_PRINTED_GAIN_ROW)
    if convention == "thesis":
        sign = -1.0
    elif convention == "spec":
        sign = 1.0
    else:
        raise ValueError(f"convention={convention!r} is not one of ('thesis', 'spec')")
    return sign * jnp.stack([row, row])
