"""Front-axle (roll-plane, 4 DOF) model, thesis chapter 4 and §6 parameters (SPEC §3.2).

Degrees of freedom: body heave ``z`` at the centre of gravity, body roll ``phi``
(positive when the left side goes up), left/right unsprung masses ``z_ul, z_ur``.
Corners: ``z_sl = z + a sin(phi)``, ``z_sr = z - b sin(phi)``. With the corner forces
on the body ``F_i = -k_si (z_si - z_ui) - c_si (z_si' - z_ui') + u_i``:

    M_s z''      = F_l + F_r
    J phi''      = (a F_l - b F_r) cos(phi)
    m_ui z_ui''  = -F_i - k_ti (z_ui - z_ri)

The small-angle linear model is the same with ``sin(phi) = phi``, ``cos(phi) = 1``.
State ``[z, phi, z_ul, z_ur, z', phi', z_ul', z_ur']`` (m, rad, m, m, m/s, rad/s, m/s,
m/s), then ``[u_l, u_r]`` (N) when the actuator lag is on.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from suspjax._pytree import pytree_dataclass
from suspjax.models._linear import relative_basis_linearisation
from suspjax.models.base import (
    GRAVITY,
    Model,
    actuated,
    tire_force,
)


@pytree_dataclass
class FrontAxleParams:
    """Front-axle parameters (defaults: thesis §6; left and right separate).

    Attributes:
        sprung_mass: body mass carried by the axle, M_s, kg.
        roll_inertia: body roll moment of inertia J, kg·m^2 (the thesis's "kg/m" is garbled).
        unsprung_mass_left, unsprung_mass_right: m_ul, m_ur, kg.
        spring_stiffness_left, spring_stiffness_right: k_sl, k_sr, N/m.
        damping_left, damping_right: c_sl, c_sr, N·s/m (the thesis prints "N/m").
        tire_stiffness_left, tire_stiffness_right: k_tl, k_tr, N/m.
        half_track_left: a, lateral distance from the CG to the left suspension, m.
        half_track_right: b, lateral distance from the CG to the right suspension, m.
        force_limit: actuator limit u_max per corner, N (when the force limit is on).
        actuator_time_constant: first-order lag tau_a, s (when the lag is on).
        liftoff_smoothing: width of the smoothed max(., 0) in the tire law, N.
    """

    sprung_mass: float = 575.0
    roll_inertia: float = 531.0
    unsprung_mass_left: float = 60.0
    unsprung_mass_right: float = 60.0
    spring_stiffness_left: float = 16812.0
    spring_stiffness_right: float = 16812.0
    damping_left: float = 1000.0
    damping_right: float = 1000.0
    tire_stiffness_left: float = 190000.0
    tire_stiffness_right: float = 190000.0
    half_track_left: float = 0.765
    half_track_right: float = 0.77
    force_limit: float = 3000.0
    actuator_time_constant: float = 0.01
    liftoff_smoothing: float = 10.0


def front_axle(
    *,
    linear: bool = False,
    tire_liftoff: bool = False,
    force_limit: str | None = None,
    actuator_lag: bool = False,
) -> Model:
    """Build the front-axle model.

    Args:
        linear: small-angle model (``sin phi = phi``, ``cos phi = 1``); nonlinear by default.
        tire_liftoff: let the tires leave the ground (smoothed), off by default.
        force_limit: actuator limit mode, ``None``, ``"clip"`` or ``"smooth"``.
        actuator_lag: first-order lag between commanded and applied force.
    """
    n_q = 8
    n_state = n_q + (2 if actuator_lag else 0)

    def static_tire_load(p):
        track = p.half_track_left + p.half_track_right
        body = p.sprung_mass * GRAVITY
        return jnp.stack(
            [
                body * p.half_track_right / track + p.unsprung_mass_left * GRAVITY,
                body * p.half_track_left / track + p.unsprung_mass_right * GRAVITY,
            ]
        )

    def _kinematics(p, q, small_angle):
        z, phi, zul, zur, vz, vphi, vul, vur = (q[i] for i in range(8))
        if small_angle:
            s, c = phi, jnp.ones_like(phi)
        else:
            s, c = jnp.sin(phi), jnp.cos(phi)
        a, b = p.half_track_left, p.half_track_right
        zsl, zsr = z + a * s, z - b * s
        vsl, vsr = vz + a * c * vphi, vz - b * c * vphi
        return (zsl, zsr, vsl, vsr, zul, zur, vul, vur, s, c)

    def _rhs(p, q, force, road, small_angle, liftoff):
        zsl, zsr, vsl, vsr, zul, zur, vul, vur, s, c = _kinematics(p, q, small_angle)
        a, b = p.half_track_left, p.half_track_right
        f_l = -p.spring_stiffness_left * (zsl - zul) - p.damping_left * (vsl - vul) + force[0]
        f_r = -p.spring_stiffness_right * (zsr - zur) - p.damping_right * (vsr - vur) + force[1]
        static = static_tire_load(p)
        ft_l = tire_force(
            p.tire_stiffness_left, zul - road[0], static[0], liftoff, p.liftoff_smoothing
        )
        ft_r = tire_force(
            p.tire_stiffness_right, zur - road[1], static[1], liftoff, p.liftoff_smoothing
        )
        acc_z = (f_l + f_r) / p.sprung_mass
        acc_phi = (a * f_l - b * f_r) * c / p.roll_inertia
        acc_ul = (-f_l + ft_l) / p.unsprung_mass_left
        acc_ur = (-f_r + ft_r) / p.unsprung_mass_right
        dq = jnp.stack([q[4], q[5], q[6], q[7], acc_z, acc_phi, acc_ul, acc_ur])
        return dq, jnp.stack([ft_l, ft_r])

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
        zsl, zsr, vsl, vsr, zul, zur, vul, vur, s, c = _kinematics(p, q, linear)
        a, b = p.half_track_left, p.half_track_right
        vphi, acc_z, acc_phi = q[5], dq[4], dq[5]
        # Corner acceleration: d/dt (z' +- a cos(phi) phi'); the phi'^2 term is the
        # centripetal part, absent in the small-angle model.
        if linear:
            acc_l, acc_r = acc_z + a * acc_phi, acc_z - b * acc_phi
        else:
            acc_l = acc_z + a * (c * acc_phi - s * vphi**2)
            acc_r = acc_z - b * (c * acc_phi - s * vphi**2)
        return {
            "body_displacement": jnp.stack([zsl, zsr]),
            "body_velocity": jnp.stack([vsl, vsr]),
            "body_acc": jnp.stack([acc_l, acc_r]),
            "wheel_displacement": jnp.stack([zul, zur]),
            "susp_deflection": jnp.stack([zsl - zul, zsr - zur]),
            "susp_velocity": jnp.stack([vsl - vul, vsr - vur]),
            "tire_deflection": jnp.stack([zul - road[0], zur - road[1]]),
            "tire_load": f_tire,
            "force": force,
            "road": road,
            "heave": q[0],
            "heave_acc": acc_z,
            "roll": q[1],
            "roll_rate": vphi,
        }

    def observe(p, state, road, force):
        out = outputs(p, state, force, road)
        return {
            "susp_deflection": out["susp_deflection"],
            "susp_velocity": out["susp_velocity"],
            "body_displacement": out["body_displacement"],
            "body_velocity": out["body_velocity"],
            "body_acc": out["body_acc"],
            "wheel_velocity": jnp.stack([state[6], state[7]]),
            "tire_deflection": out["tire_deflection"],
            "roll": jnp.broadcast_to(out["roll"], (2,)),
            "roll_rate": jnp.broadcast_to(out["roll_rate"], (2,)),
        }

    def linearise(p):
        def rhs(q, u, r):
            return _rhs(p, q, u, r, True, False)[0]

        a, b = p.half_track_left, p.half_track_right
        # x = [zsl-zul, zsl', zul-zrl, zul', zsr-zur, zsr', zur-zrr, zur'] = T q + S r
        transform = jnp.array(
            [
                [1.0, a, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, 1.0, a, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                [1.0, -b, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, 1.0, -b, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            ]
        )
        road_map = jnp.zeros((8, 2)).at[2, 0].set(-1.0).at[6, 1].set(-1.0)
        a_mat, b_mat, e_mat, _ = relative_basis_linearisation(rhs, n_q, 2, 2, transform, road_map)
        return a_mat, b_mat, e_mat

    names = ("z", "phi", "z_ul", "z_ur", "v_z", "v_phi", "v_ul", "v_ur")
    names += ("force_left", "force_right") if actuator_lag else ()
    return Model(
        name="front_axle",
        corner_names=("left", "right"),
        n_state=n_state,
        state_names=names,
        default_params=FrontAxleParams,
        derivative=derivative,
        observe=observe,
        outputs=outputs,
        # one program per model object: eager calls (check_time_step, LQR designs,
        # reports) compile once, not once per call; inlined under an outer trace
        linearise=jax.jit(linearise),
        static_tire_load=static_tire_load,
    )
