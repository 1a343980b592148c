"""Vehicle models written over batches: the state is a tuple of ``(B,)`` arrays.

The same equations as :mod:`suspjax.models` (SPEC §3; the tests check them against each
other), written so that every operation is elementwise on arrays of shape ``(B,)`` (one
entry per road): no small inner axes, no stacks, concatenates or reductions inside the
time step. That is what lets XLA compile the closed-loop step into a few wide loops
(docs/PERFORMANCE.md explains why the per-road form under ``vmap`` levels off).

A :class:`FastModel` has the same static facts as :class:`suspjax.models.Model` and
takes the same parameter pytrees (:class:`~suspjax.models.FrontAxleParams`,
:class:`~suspjax.models.QuarterCarParams`); each parameter may be a scalar or an array
of shape ``(B,)`` (one vehicle per road). Forces, roads and per-corner signals are tuples
over the corners (left, right on the front axle).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from suspjax.fast.trig import sincos, with_derivative
from suspjax.models.base import GRAVITY, check_force_limit
from suspjax.models.front_axle import FrontAxleParams
from suspjax.models.quarter_car import QuarterCarParams

TRIG_MODES = ("increment", "poly", "xla")


class StageValues(NamedTuple):
    """What reverse mode needs of one RK4 stage of the front axle besides cotangents: the
    values its right-hand side multiplies a state-dependent quantity by (``sin φ``,
    ``cos φ``, the roll rate ``v_φ``, the roll moment, N m; ``moment`` ``None``: computed).
    Stored per stage by the forward of a wide ``checkpoint="adjoint"`` gradient with
    :func:`front_axle`'s ``store_stages`` (docs/PERFORMANCE.md, attempt 86)."""

    sin: Any
    cos: Any
    roll_rate: Any
    moment: Any


@jax.custom_jvp
def replace_value(computed, saved):
    """``saved`` in value, ``computed``'s tangent: a stored value standing in for one the
    adjoint's re-run of a step would compute. Where only the tangent of ``computed`` is
    read, XLA drops the arithmetic of its value."""
    return saved


@replace_value.defjvp
def _replace_value_jvp(primals, tangents):
    return primals[1], tangents[0]


class FastModel(NamedTuple):
    """A batched vehicle model (see the module docstring).

    Attributes:
        name: ``"front_axle"`` or ``"quarter_car"``.
        corner_names: as :attr:`suspjax.models.Model.corner_names`.
        state_names: names of the state tuple's entries (as the per-road model's).
        default_params: ``() -> params`` with the seed document's values.
        derivative: ``(params, state, command, road, fence, aux) -> d state/dt`` (tuples);
            ``fence`` (or ``None``) marks values to compute once (see
            :func:`suspjax.fast.core.simulate`), ``aux`` is what ``prepare`` returned.
        signals: ``(params, state, command, road, fence, aux) -> dict``: the per-corner outputs of
            :meth:`suspjax.models.Model.outputs` as tuples over the corners, and the
            whole-body ones (``heave``, ``roll``, ``roll_rate`` ...) as arrays.
        static_tire_load: ``params -> tuple`` of the static tire load per corner, N.
        prepare: ``(params, state, fence) -> aux``, once per step before the RK4 stages
            (the front axle's ``sin``/``cos`` of the step's roll angle), or ``None``.
        step: ``(params, state, command, roads, dt, one) -> new state``, one RK4 step with a
            hand-derived adjoint (``roads``: the road at ``t``, ``t + dt/2``, ``t + dt``;
            ``one``: the runtime 1 of the fences, or ``None``), or ``None`` (the core then
            uses :func:`rk4` and autodiff).
        stage_values: ``(params, state, command, road, fence, aux) -> (d state/dt,
            StageValues)``, or ``None``: where given, the adjoint (``checkpoint="adjoint"``)
            of a batch of at most :data:`~suspjax.fast.controllers.STACK_BELOW` roads
            stores each RK4 stage's :class:`StageValues` in the forward and its re-run
            passes them back as ``derivative``'s and ``signals``' ``aux``, so the stages
            are not recomputed; wider batches too where ``store_wide_stages``.
        store_wide_stages: also store them for batches wider than ``STACK_BELOW`` roads
            (``front_axle(store_stages=True)``: 16 floats per road and step).
    """

    name: str
    corner_names: tuple[str, ...]
    state_names: tuple[str, ...]
    default_params: Callable[[], Any]
    derivative: Callable
    signals: Callable
    static_tire_load: Callable
    prepare: Callable
    step: Callable | None = None
    stage_values: Callable | None = None
    store_wide_stages: bool = False

    @property
    def n_corners(self) -> int:
        return len(self.corner_names)

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    def initial_state(self, batch: int, dtype) -> tuple:
        """Static equilibrium: a tuple of ``n_state`` zero arrays of shape ``(batch,)``."""
        return tuple(jnp.zeros((batch,), dtype) for _ in self.state_names)


def _limit(command, limit, mode):
    if mode is None:
        return command
    if mode == "clip":
        return jnp.clip(command, -limit, limit)
    width = 0.02 * limit
    return (
        -limit
        + width * jax.nn.softplus((command + limit) / width)
        - width * jax.nn.softplus((command - limit) / width)
    )


def _tire(k_t, deflection, static, liftoff, width):
    dynamic = -k_t * deflection
    if not liftoff:
        return dynamic
    return width * jax.nn.softplus((static + dynamic) / width) - static


def _check_options(force_limit, trig):
    check_force_limit(force_limit)
    if trig not in TRIG_MODES:
        raise ValueError(f"trig={trig!r} is not one of {TRIG_MODES}")


def front_axle(
    *,
    linear: bool = False,
    tire_liftoff: bool = False,
    force_limit: str | None = None,
    actuator_lag: bool = False,
    trig: str = "poly",
    adjoint: bool = False,
    store_stages: bool | str = "auto",
) -> FastModel:
    """The batched front axle (SPEC §3.2), the options of :func:`suspjax.front_axle`.

    Args:
        linear, tire_liftoff, force_limit, actuator_lag: as :func:`suspjax.front_axle`.
        trig: how ``sin φ``, ``cos φ`` are computed (docs/PERFORMANCE.md measures each):
            ``"poly"`` (default) — from arithmetic at every RK4 stage
            (:func:`suspjax.fast.trig.sincos`, a few ulp from ``jnp.sin``);
            ``"increment"`` — :func:`~suspjax.fast.trig.sincos` once per step, and at the
            stages the angle-addition formula with a Taylor series in the stage's small
            increment ``δ = φ_stage − φ_step`` (terms to ``δ⁷``: exact to float64 rounding
            for ``|δ| < 0.1`` rad, i.e. roll rates below 100 rad/s at ``dt = 1e-3``; fewer
            flops, but measured slower); ``"xla"`` — ``jnp.sin``/``jnp.cos``.
        adjoint: give the model a ``step`` whose reverse mode is the hand-derived adjoint of
            RK4 over the plant (docs/PERFORMANCE.md, attempt 34) instead of autodiff; only
            for the default options (nonlinear, no lift-off, limit or lag, ``trig="poly"``
            or ``"xla"``) and with the vehicle's parameters held fixed (not tuned).
        store_stages: the gradient's forward stores each RK4 stage's ``sin φ``, ``cos φ``,
            ``v_φ`` and roll moment (16 floats per road and step), and the backward reads
            them instead of recomputing the four stages; ``checkpoint="adjoint"`` only
            (elsewhere nothing changes), the same options as ``adjoint``, tuned vehicles
            included; exact. ``True``: at every batch (64 KiB per step at 1 024 roads;
            docs/PERFORMANCE.md, attempt 86: the 1 024-road tuning gradient ≈ 15 % faster
            with :func:`suspjax.runtime.retain_freed_memory`, ≈ 4 % without it).
            ``"auto"`` (default): at batches of at most
            :data:`~suspjax.fast.controllers.STACK_BELOW` roads, where it costs ≤ 4 KiB
            per step (attempt 101: the 16- and 64-road tuning gradients ≈ 6 % and ≈ 10 %
            faster), and only where the options allow it. ``False``: never.
    """
    _check_options(force_limit, trig)
    if not (store_stages is True or store_stages is False or store_stages == "auto"):
        raise ValueError(f"store_stages={store_stages!r} is not one of True, False, 'auto'")
    general = linear or tire_liftoff or force_limit or actuator_lag or trig == "increment"
    for name, on in (("adjoint", adjoint), ("store_stages", store_stages is True)):
        if on and general:
            raise ValueError(
                f"{name}=True supports only the default front axle (linear=False, "
                "tire_liftoff=False, force_limit=None, actuator_lag=False, trig 'poly' or "
                "'xla')"
            )
    if adjoint and store_stages is True:
        raise ValueError("adjoint=True and store_stages=True exclude each other: pick one")
    # "auto": where the options allow it (the hand-derived adjoint has no stages to store)
    stored = store_stages is True or (store_stages == "auto" and not general and not adjoint)

    def static_tire_load(p):
        track = p.half_track_left + p.half_track_right
        body = p.sprung_mass * GRAVITY
        return (
            body * p.half_track_right / track + p.unsprung_mass_left * GRAVITY,
            body * p.half_track_left / track + p.unsprung_mass_right * GRAVITY,
        )

    def trig_of(phi):
        if linear:
            return phi, None
        if trig == "xla":
            return jnp.sin(phi), jnp.cos(phi)
        return sincos(phi)  # "poly", and "increment" at the step's start

    def prepare(p, state, fence=None):
        """sin/cos of the step's initial roll angle, shared by the RK4 stages."""
        if linear or trig != "increment":
            return None
        s, c = trig_of(state[1])
        if fence is not None:
            s, c = fence((s, c))
        return state[1], s, c

    def stage_trig(phi, aux):
        if aux is None:
            return trig_of(phi)
        # sin/cos(phi0 + delta) from the step's sin/cos(phi0) and a series in the small
        # stage increment delta (|delta| <= dt |roll rate|: 1e-2 rad at 10 rad/s, dt = 1e-3).
        phi0, s0, c0 = aux
        d = phi - phi0
        d2 = d * d
        sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
        cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
        return s0 * cd + c0 * sd, c0 * cd - s0 * sd

    def applied(p, state, command):
        if actuator_lag:
            return state[8], state[9]
        return tuple(_limit(u, p.force_limit, force_limit) for u in command)

    def rhs(p, state, force, road, fence, aux=None):
        z, phi, zul, zur, vz, vphi, vul, vur = state[:8]
        a, b = p.half_track_left, p.half_track_right
        stored = isinstance(aux, StageValues)
        vphi_m = vphi  # v_φ where it multiplies cos φ
        if stored:  # the adjoint's re-run: the stage's stored values (store_stages)
            s, c = with_derivative(phi, aux.sin, aux.cos)
            vphi_m = replace_value(vphi, aux.roll_rate)
        elif fence is not None and aux is None and not linear:
            # the fenced values, and a derivative that reads them (not the polynomials)
            s, c = with_derivative(phi, *fence(trig_of(phi)))
        else:
            s, c = stage_trig(phi, aux)
            if fence is not None and c is not None:
                s, c = fence((s, c))
        cv = vphi if c is None else c * vphi_m
        zsl, zsr = z + a * s, z - b * s
        vsl, vsr = vz + a * cv, vz - b * cv
        f_l = -p.spring_stiffness_left * (zsl - zul) - p.damping_left * (vsl - vul) + force[0]
        f_r = -p.spring_stiffness_right * (zsr - zur) - p.damping_right * (vsr - vur) + force[1]
        if fence is not None:
            f_l, f_r = fence((f_l, f_r))
        static = static_tire_load(p) if tire_liftoff else (None, None)
        ft_l = _tire(
            p.tire_stiffness_left, zul - road[0], static[0], tire_liftoff, p.liftoff_smoothing
        )
        ft_r = _tire(
            p.tire_stiffness_right, zur - road[1], static[1], tire_liftoff, p.liftoff_smoothing
        )
        moment = a * f_l - b * f_r
        moment_m = moment
        if stored and aux.moment is not None:
            moment_m = replace_value(moment, aux.moment)
        acc_z = (f_l + f_r) / p.sprung_mass
        acc_phi = (moment if c is None else moment_m * c) / p.roll_inertia
        acc_ul = (ft_l - f_l) / p.unsprung_mass_left
        acc_ur = (ft_r - f_r) / p.unsprung_mass_right
        d = (vz, vphi, vul, vur, acc_z, acc_phi, acc_ul, acc_ur)
        kin = (zsl, zsr, vsl, vsr, s, c, moment)
        return d, (ft_l, ft_r), kin

    def derivative(p, state, command, road, fence=None, aux=None):
        force = applied(p, state, command)
        d, _, _ = rhs(p, state, force, road, fence, aux)
        if actuator_lag:
            targets = tuple(_limit(u, p.force_limit, force_limit) for u in command)
            tau = p.actuator_time_constant
            d = d + tuple((t - f) / tau for t, f in zip(targets, force, strict=True))
        return d

    def stage_values(p, state, command, road, fence=None, aux=None):
        force = applied(p, state, command)
        d, _, kin = rhs(p, state, force, road, fence, aux)
        return d, StageValues(kin[4], kin[5], state[5], kin[6])

    def signals(p, state, command, road, fence=None, aux=None):
        force = applied(p, state, command)
        d, tire_load, (zsl, zsr, vsl, vsr, s, c, _) = rhs(p, state, force, road, fence, aux)
        a, b = p.half_track_left, p.half_track_right
        _, _, zul, zur, _, vphi, vul, vur = state[:8]
        acc_z, acc_phi = d[4], d[5]
        if linear:
            acc_l, acc_r = acc_z + a * acc_phi, acc_z - b * acc_phi
        else:
            rot = c * acc_phi - s * vphi * vphi
            acc_l, acc_r = acc_z + a * rot, acc_z - b * rot
        return {
            "body_displacement": (zsl, zsr),
            "body_velocity": (vsl, vsr),
            "body_acc": (acc_l, acc_r),
            "wheel_displacement": (zul, zur),
            "wheel_velocity": (vul, vur),
            "susp_deflection": (zsl - zul, zsr - zur),
            "susp_velocity": (vsl - vul, vsr - vur),
            "tire_deflection": (zul - road[0], zur - road[1]),
            "tire_load": tire_load,
            "force": force,
            "road": tuple(road),
            "heave": state[0],
            "heave_acc": acc_z,
            "roll": state[1],
            "roll_rate": vphi,
        }

    names = ("z", "phi", "z_ul", "z_ur", "v_z", "v_phi", "v_ul", "v_ur")
    names += ("force_left", "force_right") if actuator_lag else ()
    return FastModel(
        "front_axle",
        ("left", "right"),
        names,
        FrontAxleParams,
        derivative,
        signals,
        static_tire_load,
        prepare,
        _adjoint_step(rhs) if adjoint else None,
        stage_values if stored else None,
        store_stages is True,
    )


def _fencer(one):
    if one is None:
        return None
    return lambda values: tuple(v / one for v in values)


def _adjoint_step(rhs):
    """One RK4 step of the front axle whose VJP is written by hand (attempt 34).

    The stage's right-hand side is linear in the state, force and road except through
    ``sin φ``, ``cos φ``: per stage the adjoint needs only ``s``, ``c``, ``v_φ`` and the roll
    moment (saved by the forward rule), and the stage cotangents are fenced like the forward.
    The vehicle's parameters are treated as constants: a perturbed (tuned) vehicle is refused.
    """

    def run(one, p, state, command, roads, dt, keep):
        fence = _fencer(one)
        half = 0.5 * dt
        saved = []

        def f(s, r):
            d, _, kin = rhs(p, s, command, r, fence)
            if keep:
                saved.append((kin[4], kin[5], s[5], kin[6]))
            return d if fence is None else fence(d)

        def shift(k, h):
            return tuple(x + h * kx for x, kx in zip(state, k, strict=True))

        k1 = f(state, roads[0])
        k2 = f(shift(k1, half), roads[1])
        k3 = f(shift(k2, half), roads[1])
        k4 = f(shift(k3, dt), roads[2])
        sixth = dt / 6.0
        new = tuple(
            x + sixth * (a + 2.0 * b + 2.0 * c + d)
            for x, a, b, c, d in zip(state, k1, k2, k3, k4, strict=True)
        )
        return new, saved

    def stage_vjp(p, res, g):
        """Cotangents of (state, force, road) of one stage from that of its derivative ``g``."""
        s, c, vphi, moment = res
        a, b = p.half_track_left, p.half_track_right
        g_acc_z = g[4] / p.sprung_mass
        g_acc_phi = g[5] / p.roll_inertia
        g_moment = g_acc_phi * c
        g_ul, g_ur = g[6] / p.unsprung_mass_left, g[7] / p.unsprung_mass_right
        g_fl = g_acc_z + a * g_moment - g_ul
        g_fr = g_acc_z - b * g_moment - g_ur
        # f = -k (zs - zu) - c (vs - vu) + u; ft = -kt (zu - r)
        g_zsl, g_zsr = -p.spring_stiffness_left * g_fl, -p.spring_stiffness_right * g_fr
        g_vsl, g_vsr = -p.damping_left * g_fl, -p.damping_right * g_fr
        g_s = a * g_zsl - b * g_zsr
        g_cv = a * g_vsl - b * g_vsr
        g_c = g_acc_phi * moment + vphi * g_cv
        g_state = (
            g_zsl + g_zsr,
            c * g_s - s * g_c,
            -g_zsl - p.tire_stiffness_left * g_ul,
            -g_zsr - p.tire_stiffness_right * g_ur,
            g_vsl + g_vsr + g[0],
            c * g_cv + g[1],
            -g_vsl + g[2],
            -g_vsr + g[3],
        )
        g_road = (p.tire_stiffness_left * g_ul, p.tire_stiffness_right * g_ur)
        return g_state, (g_fl, g_fr), g_road

    @partial(jax.custom_vjp, nondiff_argnums=(5,))
    def step(one, p, state, command, roads, dt):
        return run(one, p, state, command, roads, dt, keep=False)[0]

    def fwd(one, p, state, command, roads, dt):
        for leaf in jax.tree_util.tree_leaves(p):
            if leaf.perturbed:
                raise ValueError(
                    "front_axle(adjoint=True) holds the vehicle's parameters fixed; "
                    "tune them with adjoint=False"
                )
        value = lambda x: jax.tree_util.tree_map(lambda v: v.value, x)  # noqa: E731
        one, p, state, command, roads = map(value, (one, p, state, command, roads))
        new, saved = run(one, p, state, command, roads, dt, keep=True)
        return new, (one, p, saved)

    def bwd(dt, res, g):
        one, p, saved = res
        like = saved[0][0]
        g = tuple(
            jnp.zeros_like(like) if isinstance(x, jax.custom_derivatives.SymbolicZero) else x
            for x in g
        )
        fence = _fencer(one) or (lambda values: tuple(values))
        half, sixth = 0.5 * dt, dt / 6.0
        weights = (sixth, 2.0 * sixth, 2.0 * sixth, sixth)
        g_state = list(g)
        g_force = [0.0, 0.0]
        g_roads = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]
        feed = None  # the cotangent the next-later stage sends to this stage's derivative
        for i, shift_h, road_i in ((3, dt, 2), (2, half, 1), (1, half, 1), (0, 0.0, 0)):
            g_k = tuple(weights[i] * x for x in g)
            if feed is not None:
                g_k = tuple(k + x for k, x in zip(g_k, feed, strict=True))
            gs, gf, gr = stage_vjp(p, saved[i], g_k)
            gs = fence(gs)
            g_state = [x + y for x, y in zip(g_state, gs, strict=True)]
            g_force = [x + y for x, y in zip(g_force, gf, strict=True)]
            g_roads[road_i] = [x + y for x, y in zip(g_roads[road_i], gr, strict=True)]
            feed = tuple(shift_h * x for x in gs)
        zeros = lambda x: jax.tree_util.tree_map(jnp.zeros_like, x)  # noqa: E731
        g_roads = tuple(tuple(jnp.broadcast_to(x, like.shape) for x in r) for r in g_roads)
        return (
            None if one is None else jnp.zeros_like(one),
            zeros(p),
            tuple(g_state),
            tuple(g_force),
            g_roads,
        )

    step.defvjp(fwd, bwd, symbolic_zeros=True)
    return step


def quarter_car(
    *, tire_liftoff: bool = False, force_limit: str | None = None, actuator_lag: bool = False
) -> FastModel:
    """The batched quarter car (SPEC §3.1), the options of :func:`suspjax.quarter_car`."""
    _check_options(force_limit, "poly")

    def static_tire_load(p):
        return ((p.sprung_mass + p.unsprung_mass) * GRAVITY,)

    def applied(p, state, command):
        if actuator_lag:
            return (state[4],)
        return (_limit(command[0], p.force_limit, force_limit),)

    def rhs(p, state, force, road):
        zs, zu, vs, vu = state[:4]
        f_susp = -p.spring_stiffness * (zs - zu) - p.damping * (vs - vu) + force[0]
        static = static_tire_load(p)[0] if tire_liftoff else None
        f_tire = _tire(p.tire_stiffness, zu - road[0], static, tire_liftoff, p.liftoff_smoothing)
        return (vs, vu, f_susp / p.sprung_mass, (f_tire - f_susp) / p.unsprung_mass), f_tire

    def derivative(p, state, command, road, fence=None, aux=None):
        force = applied(p, state, command)
        d, _ = rhs(p, state, force, road)
        if actuator_lag:
            target = _limit(command[0], p.force_limit, force_limit)
            d = d + ((target - force[0]) / p.actuator_time_constant,)
        return d

    def signals(p, state, command, road, fence=None, aux=None):
        force = applied(p, state, command)
        d, f_tire = rhs(p, state, force, road)
        zs, zu, vs, vu = state[:4]
        return {
            "body_displacement": (zs,),
            "body_velocity": (vs,),
            "body_acc": (d[2],),
            "wheel_displacement": (zu,),
            "wheel_velocity": (vu,),
            "susp_deflection": (zs - zu,),
            "susp_velocity": (vs - vu,),
            "tire_deflection": (zu - road[0],),
            "tire_load": (f_tire,),
            "force": force,
            "road": tuple(road),
        }

    names = ("z_s", "z_u", "v_s", "v_u") + (("force",) if actuator_lag else ())
    return FastModel(
        "quarter_car",
        ("",),
        names,
        QuarterCarParams,
        derivative,
        signals,
        static_tire_load,
        lambda p, state, fence=None: None,
    )


def rk4(derivative, state, dt, road0, road_half, road1, *, fence=None, ct_fence=None):
    """One classic RK4 step on a tuple state (the same arithmetic as suspjax.rollout.rk4_step).

    ``fence`` (``tuple -> tuple``, identity in value) is applied to each stage's derivative
    (see :func:`suspjax.fast.core.simulate`); ``ct_fence`` (identity, fences cotangents only)
    to each stage's input state, so reverse mode computes each stage's cotangent once.
    """
    half = 0.5 * dt

    def shift(s, k, h):
        out = tuple(x + h * kx for x, kx in zip(s, k, strict=True))
        return out if ct_fence is None else ct_fence(out)

    def f(s, r):
        d = derivative(s, r)
        return d if fence is None else fence(d)

    k1 = f(state, road0)
    k2 = f(shift(state, k1, half), road_half)
    k3 = f(shift(state, k2, half), road_half)
    k4 = f(shift(state, k3, dt), road1)
    sixth = dt / 6.0
    return tuple(
        x + sixth * (a + 2.0 * b + 2.0 * c + d)
        for x, a, b, c, d in zip(state, k1, k2, k3, k4, strict=True)
    )
