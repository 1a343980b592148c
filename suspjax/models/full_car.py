"""Full-car (7 DOF) model: heave, pitch, roll and four unsprung masses (SPEC §3.3).

The thesis's "future expansion", in the conventions of its front-axle model (SPEC §2-3).
Degrees of freedom: body heave ``z`` at the centre of gravity (m, up), pitch ``theta``
(rad, **positive nose up**: the front goes up, as in SAE J670), roll ``phi`` (rad,
positive when the left side goes up, SPEC §2) and the unsprung masses ``z_ui`` of the
corners ``i`` = front left, front right, rear left, rear right (in that order).

Corner ``i`` sits at ``x_i`` ahead of the CG (``x = l_f`` at the front axle, ``-l_r`` at
the rear) and ``y_i`` to the left (``+a`` on a left corner, ``-b`` on a right one, with the
axle's own half tracks). Each angle acts as in the front-axle model (sin/cos per angle):

    z_si = z + x_i sin(theta) + y_i sin(phi)

With the corner forces on the body ``F_i = -k_si (z_si - z_ui) - c_si (z_si' - z_ui') + u_i``:

    M z''          = sum_i F_i
    J_pitch theta'' = cos(theta) sum_i x_i F_i
    J_roll phi''    = cos(phi)   sum_i y_i F_i
    m_ui z_ui''     = -F_i - k_ti (z_ui - z_ri)

(the generalised forces of the corner forces for that kinematics; the kinetic energy is
``M z'^2 / 2 + J_pitch theta'^2 / 2 + J_roll phi'^2 / 2``, no products of inertia). The
small-angle linear model is the same with ``sin = identity``, ``cos = 1``. The four body
corners stay exactly coplanar (``z_si`` is affine in ``x_i, y_i``) in both.

State ``[z, theta, phi, z_u1..z_u4, z', theta', phi', z_u1'..z_u4']`` (m, rad, rad, m, then
m/s, rad/s), then the four applied forces (N) when the actuator lag is on.

The relative basis and LQR. :func:`Model.linearise` returns the thesis's per-corner basis
``x = [z_si - z_ui, z_si', z_ui - z_ri, z_ui']`` for each corner (16 states) for LQR. A
rigid body with four corners has two redundant directions in it: the corner velocities
obey ``sum_i w_i z_si' = 0`` (``w`` the "warp" weights, ``w ⊥ 1, x, y``), and
``sum_i w_i (x_{4i} + x_{4i+2}) = -sum_i w_i z_ri`` is the road's warp, which the vehicle
cannot change (an uncontrollable integrator of the road). The model's ``relative_basis``
spans the 14 directions its own motion reaches; :func:`suspjax.controllers.lqr.lqr_gain`
designs on that subspace (see docs/MODELS.md, "Full car").
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from suspjax._pytree import pytree_dataclass
from suspjax.models._linear import jacobians_at_equilibrium
from suspjax.models.base import (
    GRAVITY,
    Model,
    actuated,
    tire_force,
)

#: Corner order of every per-corner array (roads, forces, observations, metrics).
FULL_CAR_CORNERS: tuple[str, ...] = ("front_left", "front_right", "rear_left", "rear_right")


@pytree_dataclass
class FullCarParams:
    """Full-car parameters; every corner has its own (defaults: docs/MODELS.md, "Full car").

    Per corner, the front-axle thesis values (§6); the body: twice the thesis's front-axle
    mass and roll inertia, a mid-size car's wheelbase and a pitch inertia of dynamic
    index 1.

    Attributes:
        sprung_mass: body mass M, kg (2 x 575).
        pitch_inertia: body pitch moment of inertia about the CG, kg·m^2
            (``M l_f l_r`` = 1932: dynamic index ``J / (M l_f l_r)`` = 1).
        roll_inertia: body roll moment of inertia about the CG, kg·m^2 (2 x 531).
        front_axle_distance: l_f, CG to front axle along the car, m.
        rear_axle_distance: l_r, CG to rear axle, m (wheelbase ``l_f + l_r`` = 2.6 m).
        half_track_front_left, half_track_front_right: lateral distances from the CG to the
            front left / right suspensions, m (thesis a, b).
        half_track_rear_left, half_track_rear_right: the same at the rear, m.
        unsprung_mass_<corner>: m_ui, kg.
        spring_stiffness_<corner>: k_si, N/m.
        damping_<corner>: c_si, N·s/m.
        tire_stiffness_<corner>: k_ti, N/m.
        force_limit: actuator limit u_max per corner, N (when the force limit is on).
        actuator_time_constant: first-order lag tau_a, s (when the lag is on).
        liftoff_smoothing: width of the smoothed max(., 0) in the tire law, N.
    """

    sprung_mass: float = 1150.0
    pitch_inertia: float = 1932.0
    roll_inertia: float = 1062.0
    front_axle_distance: float = 1.2
    rear_axle_distance: float = 1.4
    half_track_front_left: float = 0.765
    half_track_front_right: float = 0.77
    half_track_rear_left: float = 0.765
    half_track_rear_right: float = 0.77
    unsprung_mass_front_left: float = 60.0
    unsprung_mass_front_right: float = 60.0
    unsprung_mass_rear_left: float = 60.0
    unsprung_mass_rear_right: float = 60.0
    spring_stiffness_front_left: float = 16812.0
    spring_stiffness_front_right: float = 16812.0
    spring_stiffness_rear_left: float = 16812.0
    spring_stiffness_rear_right: float = 16812.0
    damping_front_left: float = 1000.0
    damping_front_right: float = 1000.0
    damping_rear_left: float = 1000.0
    damping_rear_right: float = 1000.0
    tire_stiffness_front_left: float = 190000.0
    tire_stiffness_front_right: float = 190000.0
    tire_stiffness_rear_left: float = 190000.0
    tire_stiffness_rear_right: float = 190000.0
    force_limit: float = 3000.0
    actuator_time_constant: float = 0.01
    liftoff_smoothing: float = 10.0


def corner_values(p: FullCarParams, name: str) -> jnp.ndarray:
    """``name`` (e.g. ``"spring_stiffness"``) of the four corners, shape ``(4,)``."""
    return jnp.stack([jnp.asarray(getattr(p, f"{name}_{c}")) for c in FULL_CAR_CORNERS])


def corner_positions(p: FullCarParams) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(x, y)``, each shape ``(4,)``, m: corners ahead of / to the left of the CG."""
    lf, lr = jnp.asarray(p.front_axle_distance), jnp.asarray(p.rear_axle_distance)
    x = jnp.stack([lf, lf, -lr, -lr])
    y = jnp.stack(
        [
            jnp.asarray(p.half_track_front_left),
            -jnp.asarray(p.half_track_front_right),
            jnp.asarray(p.half_track_rear_left),
            -jnp.asarray(p.half_track_rear_right),
        ]
    )
    return x, y


def warp_weights(p: FullCarParams) -> jnp.ndarray:
    """Weights ``w`` (shape ``(4,)``, unit norm) with ``sum w = sum w x = sum w y = 0``.

    Every rigid-body motion leaves ``sum_i w_i z_si = 0``: ``w`` is the body's "warp"
    direction, the one corner-height pattern the 3 body DOF cannot produce. Computed as the
    signed 3x3 minors of ``[1; x; y]`` (the generalised cross product), so it is
    differentiable in the geometry.
    """
    x, y = corner_positions(p)
    rows = jnp.stack([jnp.ones_like(x), x, y])  # (3, 4)
    minors = []
    for j in range(4):
        keep = [k for k in range(4) if k != j]
        minors.append((-1.0) ** j * jnp.linalg.det(rows[:, keep]))
    w = jnp.stack(minors)
    return w / jnp.linalg.norm(w)


def full_car(
    *,
    linear: bool = False,
    tire_liftoff: bool = False,
    force_limit: str | None = None,
    actuator_lag: bool = False,
) -> Model:
    """Build the full-car model.

    Args:
        linear: small-angle model (``sin = identity``, ``cos = 1``); nonlinear by default.
        tire_liftoff: let the tires leave the ground (smoothed), off by default.
        force_limit: actuator limit mode, ``None``, ``"clip"`` or ``"smooth"``.
        actuator_lag: first-order lag between commanded and applied force.
    """
    n_q = 14
    n_state = n_q + (4 if actuator_lag else 0)

    def static_tire_load(p):
        """Lever rule: each axle carries ``M g`` times the other axle's distance over the
        wheelbase, split between its wheels by the opposite half track; plus ``m_ui g``."""
        lf, lr = p.front_axle_distance, p.rear_axle_distance
        body = p.sprung_mass * GRAVITY
        front, rear = body * lr / (lf + lr), body * lf / (lf + lr)
        a_f, b_f = p.half_track_front_left, p.half_track_front_right
        a_r, b_r = p.half_track_rear_left, p.half_track_rear_right
        sprung = jnp.stack(
            [
                front * b_f / (a_f + b_f),
                front * a_f / (a_f + b_f),
                rear * b_r / (a_r + b_r),
                rear * a_r / (a_r + b_r),
            ]
        )
        return sprung + corner_values(p, "unsprung_mass") * GRAVITY

    def _trig(angle, small_angle):
        if small_angle:
            return angle, jnp.ones_like(angle)
        return jnp.sin(angle), jnp.cos(angle)

    def _kinematics(p, q, small_angle):
        """Corner body displacements and velocities, each ``(4,)``, and the angles' trig."""
        x, y = corner_positions(p)
        s_th, c_th = _trig(q[1], small_angle)
        s_ph, c_ph = _trig(q[2], small_angle)
        z_s = q[0] + x * s_th + y * s_ph
        v_s = q[7] + x * c_th * q[8] + y * c_ph * q[9]
        return z_s, v_s, (s_th, c_th, s_ph, c_ph)

    def _rhs(p, q, force, road, small_angle, liftoff):
        x, y = corner_positions(p)
        z_s, v_s, (_, c_th, _, c_ph) = _kinematics(p, q, small_angle)
        z_u, v_u = q[3:7], q[10:14]
        f_susp = (
            -corner_values(p, "spring_stiffness") * (z_s - z_u)
            - corner_values(p, "damping") * (v_s - v_u)
            + force
        )
        f_tire = tire_force(
            corner_values(p, "tire_stiffness"),
            z_u - road,
            static_tire_load(p),
            liftoff,
            p.liftoff_smoothing,
        )
        acc_z = jnp.sum(f_susp) / p.sprung_mass
        acc_th = c_th * jnp.sum(x * f_susp) / p.pitch_inertia
        acc_ph = c_ph * jnp.sum(y * f_susp) / p.roll_inertia
        acc_u = (f_tire - f_susp) / corner_values(p, "unsprung_mass")
        dq = jnp.concatenate([q[7:14], jnp.stack([acc_z, acc_th, acc_ph]), acc_u])
        return dq, f_tire

    applied_force, derivative = actuated(
        lambda p, q, force, road: _rhs(p, q, force, road, linear, tire_liftoff),
        n_q,
        force_limit,
        actuator_lag,
    )

    def outputs(p, state, command, road):
        force = applied_force(p, state, command)
        q = state[:n_q]
        dq, f_tire = _rhs(p, q, force, road, linear, tire_liftoff)
        x, y = corner_positions(p)
        z_s, v_s, (s_th, c_th, s_ph, c_ph) = _kinematics(p, q, linear)
        z_u, v_u = q[3:7], q[10:14]
        acc_z, acc_th, acc_ph = dq[7], dq[8], dq[9]
        # Corner acceleration d/dt (z' + x cos(th) th' + y cos(ph) ph'); the squared-rate
        # terms are centripetal, absent in the small-angle model.
        if linear:
            acc_s = acc_z + x * acc_th + y * acc_ph
        else:
            acc_s = (
                acc_z
                + x * (c_th * acc_th - s_th * q[8] ** 2)
                + y * (c_ph * acc_ph - s_ph * q[9] ** 2)
            )
        return {
            "body_displacement": z_s,
            "body_velocity": v_s,
            "body_acc": acc_s,
            "wheel_displacement": z_u,
            "susp_deflection": z_s - z_u,
            "susp_velocity": v_s - v_u,
            "tire_deflection": z_u - road,
            "tire_load": f_tire,
            "force": force,
            "road": road,
            "heave": q[0],
            "heave_acc": acc_z,
            "pitch": q[1],
            "pitch_rate": q[8],
            "pitch_acc": acc_th,
            "roll": q[2],
            "roll_rate": q[9],
        }

    def observe(p, state, road, force):
        out = outputs(p, state, force, road)
        return {
            "susp_deflection": out["susp_deflection"],
            "susp_velocity": out["susp_velocity"],
            "body_displacement": out["body_displacement"],
            "body_velocity": out["body_velocity"],
            "body_acc": out["body_acc"],
            "wheel_velocity": state[10:14],
            "tire_deflection": out["tire_deflection"],
            "roll": jnp.broadcast_to(out["roll"], (4,)),
            "roll_rate": jnp.broadcast_to(out["roll_rate"], (4,)),
        }

    def _relative_maps(p):
        """``x = T q + S r``: the relative basis from the physical state and the road."""
        x, y = corner_positions(p)
        body = jnp.stack([jnp.ones_like(x), x, y], axis=1)  # (4, 3): heave, pitch, roll
        eye, zeros = jnp.eye(4, dtype=body.dtype), jnp.zeros
        per_corner = [  # rows (4, 14) of z_s - z_u, z_s', z_u, z_u' for the four corners
            jnp.concatenate([body, -eye, zeros((4, 7))], axis=1),
            jnp.concatenate([zeros((4, 7)), body, zeros((4, 4))], axis=1),
            jnp.concatenate([zeros((4, 3)), eye, zeros((4, 7))], axis=1),
            jnp.concatenate([zeros((4, 10)), eye], axis=1),
        ]
        transform = jnp.stack(per_corner, axis=1).reshape(16, n_q)
        road_rows = [zeros((4, 4)), zeros((4, 4)), -eye, zeros((4, 4))]
        road_map = jnp.stack(road_rows, axis=1).reshape(16, 4)
        return transform, road_map

    def linearise(p):
        """``(A, B, E)``, 16 relative states (4 per corner): ``dx/dt = A x + B u + E dz_r/dt``.

        Exact for every ``x = T q + S r`` (any vehicle state and road): the physical
        right-hand side depends on ``q`` and ``r`` only through ``x``, so it is ``G x`` with
        ``G [T S] = [A_q E_q]``, and ``A = T G``. ``[T S]`` has rank 15: its left null
        vector is the velocity warp ``y_v`` (``sum_i w_i z_si' = 0``), on which ``G`` is
        chosen 0 (the minimum-norm solution, ``[A_q E_q] [T S]^+``).
        """

        def rhs(q, u, r):
            return _rhs(p, q, u, r, True, False)[0]

        a_q, b_q, e_q = jacobians_at_equilibrium(rhs, n_q, 4, 4)
        transform, road_map = _relative_maps(p)
        stacked = jnp.concatenate([transform, road_map], axis=1)  # (16, 18), rank 15
        physical = jnp.concatenate([a_q, e_q], axis=1)  # (14, 18)
        # pinv([T S]) = [T S]^T (Gram + y_v y_v^T)^-1: the Gram matrix is singular along
        # y_v only, and [T S]^T y_v = 0, so adding y_v y_v^T changes nothing else.
        y_v = jnp.zeros((16,)).at[1::4].set(warp_weights(p))
        gram = stacked @ stacked.T + jnp.outer(y_v, y_v)
        g = jnp.linalg.solve(gram, stacked @ physical.T).T  # (14, 16)
        return transform @ g, transform @ b_q, road_map

    def relative_basis(p):
        """``T`` (16 x 14): the relative states the vehicle's own motion reaches (no road)."""
        return _relative_maps(p)[0]

    names = ("z", "theta", "phi") + tuple(f"z_u_{c}" for c in FULL_CAR_CORNERS)
    names += ("v_z", "v_theta", "v_phi") + tuple(f"v_u_{c}" for c in FULL_CAR_CORNERS)
    names += tuple(f"force_{c}" for c in FULL_CAR_CORNERS) if actuator_lag else ()
    return Model(
        name="full_car",
        corner_names=FULL_CAR_CORNERS,
        n_state=n_state,
        state_names=names,
        default_params=FullCarParams,
        derivative=derivative,
        observe=observe,
        outputs=outputs,
        # one program per model object: eager calls (check_time_step, LQR designs,
        # reports) compile once, not once per call; inlined under an outer trace
        linearise=jax.jit(linearise),
        static_tire_load=static_tire_load,
        relative_basis=jax.jit(relative_basis),  # as linearise
    )
