"""Quarter-car model (2 DOF), paper 001 eqs. 1-2 and Table 1 (SPEC §3.1).

    m_s z_s'' = -k_s (z_s - z_u) - c_s (z_s' - z_u') + u
    m_u z_u'' =  k_s (z_s - z_u) + c_s (z_s' - z_u') - u - k_t (z_u - z_r)

State ``[z_s, z_u, z_s', z_u']`` (m, m, m/s, m/s), plus the actuator force (N) when
the first-order actuator lag is on.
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
class QuarterCarParams:
    """Quarter-car parameters (defaults: paper 001, Table 1).

    Attributes:
        sprung_mass: m_s, kg.
        unsprung_mass: m_u, kg.
        spring_stiffness: k_s, N/m.
        damping: c_s, N·s/m.
        tire_stiffness: k_t, N/m.
        force_limit: actuator limit u_max, N (used when the model's force limit is on).
        actuator_time_constant: first-order lag tau_a, s (used when the lag is on).
        liftoff_smoothing: width of the smoothed max(., 0) in the tire law, N.
    """

    sprung_mass: float = 240.0
    unsprung_mass: float = 36.0
    spring_stiffness: float = 16000.0
    damping: float = 980.0
    tire_stiffness: float = 160000.0
    force_limit: float = 500.0
    actuator_time_constant: float = 0.01
    liftoff_smoothing: float = 10.0


def quarter_car(
    *,
    tire_liftoff: bool = False,
    force_limit: str | None = None,
    actuator_lag: bool = False,
) -> Model:
    """Build the quarter-car model.

    Args:
        tire_liftoff: let the tire leave the ground (smoothed), off by default.
        force_limit: actuator limit mode, ``None``, ``"clip"`` or ``"smooth"``.
        actuator_lag: first-order lag between commanded and applied force.
    """
    n_q = 4
    n_state = n_q + (1 if actuator_lag else 0)

    def static_tire_load(p):
        return jnp.reshape((p.sprung_mass + p.unsprung_mass) * GRAVITY, (1,))

    def _rhs(p, q, force, road, liftoff):
        zs, zu, vs, vu = q[0], q[1], q[2], q[3]
        f_susp = -p.spring_stiffness * (zs - zu) - p.damping * (vs - vu) + force[0]
        f_tire = tire_force(
            p.tire_stiffness, zu - road[0], static_tire_load(p)[0], liftoff, p.liftoff_smoothing
        )
        acc_s = f_susp / p.sprung_mass
        acc_u = (-f_susp + f_tire) / p.unsprung_mass
        return jnp.stack([vs, vu, acc_s, acc_u]), f_tire

    applied_force, derivative = actuated(
        lambda p, q, force, road: _rhs(p, q, force, road, tire_liftoff),
        n_q,
        force_limit,
        actuator_lag,
    )

    def outputs(p, state, command, road):
        force = applied_force(p, state, command)
        q = state[:n_q]
        dq, f_tire = _rhs(p, q, force, road, tire_liftoff)
        one = lambda x: jnp.reshape(x, (1,))  # noqa: E731
        return {
            "body_displacement": one(q[0]),
            "body_velocity": one(q[2]),
            "body_acc": one(dq[2]),
            "wheel_displacement": one(q[1]),
            "susp_deflection": one(q[0] - q[1]),
            "susp_velocity": one(q[2] - q[3]),
            "tire_deflection": one(q[1] - road[0]),
            "tire_load": one(f_tire),
            "force": force,
            "road": road,
        }

    def observe(p, state, road, force):
        out = outputs(p, state, force, road)
        zero = jnp.zeros((1,), state.dtype)
        return {
            "susp_deflection": out["susp_deflection"],
            "susp_velocity": out["susp_velocity"],
            "body_displacement": out["body_displacement"],
            "body_velocity": out["body_velocity"],
            "body_acc": out["body_acc"],
            "wheel_velocity": jnp.reshape(state[3], (1,)),
            "tire_deflection": out["tire_deflection"],
            "roll": zero,
            "roll_rate": zero,
        }

    def linearise(p):
        def rhs(q, u, r):
            return _rhs(p, q, u, r, False)[0]

        transform = jnp.array(
            [
                [1.0, -1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        road_map = jnp.array([[0.0], [0.0], [-1.0], [0.0]])
        a, b, e, _ = relative_basis_linearisation(rhs, n_q, 1, 1, transform, road_map)
        return a, b, e

    names = ("z_s", "z_u", "v_s", "v_u") + (("force",) if actuator_lag else ())
    return Model(
        name="quarter_car",
        corner_names=("",),
        n_state=n_state,
        state_names=names,
        default_params=QuarterCarParams,
        derivative=derivative,
        observe=observe,
        outputs=outputs,
        # one program per model object: eager calls (check_time_step, LQR designs,
        # reports) compile once, not once per call; inlined under an outer trace
        linearise=jax.jit(linearise),
        static_tire_load=static_tire_load,
    )
