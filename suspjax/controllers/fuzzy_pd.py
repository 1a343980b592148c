"""Fuzzy proportional-derivative controller (paper 001, SPEC §5.3).

    u = K_P(|e|) e + K_D(|ė|) ė,      e = z_r − z_s       (paper eqs. 3–4)

clipped at ``± force_limit`` (the paper saturates at 500 N). ``u`` is in the SPEC
convention, which is also the paper's (eqs. 1–2): positive pushes the body up and the
wheel down. The quarter car keeps its passive spring and damper; this force is added.

The error from the observations
===============================

The harness observes ``body_displacement = z_s``, ``susp_deflection = z_s − z_u`` and
``tire_deflection = z_u − z_r`` (full-state feedback: it needs the road). So

    z_r = z_s − (z_s − z_u) − (z_u − z_r),
    e = z_r − z_s = −(susp_deflection + tire_deflection).

The road velocity is not observed, so ``ė`` is the **backward difference** of ``e`` over
the controller's sample time ``dt`` (a digital PD; the controller keeps the previous
``e`` in its state, and ``ė = 0`` on the first sample). ``dt`` must equal the
simulation step: the simulator calls the controller once per step.

The gain units (SISO Mamdani)
=============================

Each gain comes from one single-input single-output Mamdani unit. Its input is
``a = clip(|e| · PSF, 0, 1)`` (resp. ``|ė| · DSF``): inputs beyond 1 saturate in B.
Input sets on ``[0, 1]``: S (shoulder, 1 at 0, 0 from 0.5), M (triangle 0, 0.5, 1),
B (0 up to 0.5, 1 at 1). Output sets on ``[K_min, K_max]``: SG, MG, BG, the same shapes.
Rules S → SG, M → MG, B → BG; min implication (clipping), max aggregation, centroid
computed on a fixed grid of ``n_grid`` points (default 101). The gain is piecewise smooth
in the input (differentiable almost everywhere) and affine in ``K_min``, ``K_max``.

With these half-triangle edge sets the centroid never reaches the ends of the output
range (as in MATLAB's Mamdani FIS): the centroid of SG alone is a sixth of the way in, so
the gain spans ``K_min + c₀ (K_max − K_min)`` (``a = 0``) to ``K_max − c₀ (K_max − K_min)``
(``a ≥ 1``) with ``c₀ = 1/6`` (0.1633 on the 101-point grid).

Defaults (:class:`FuzzyPDParams`)
=================================

The paper gives neither scaling factors nor gain ranges. The defaults are chosen so
that its qualitative result holds on :func:`suspjax.models.quarter_car` (paper Table 1)
for the obstacle (h = 0.035 m met at t = 1 s at 72 km/h, a raised-cosine ramp over
0.5 m = 25 ms), with ``dt = 1e-3``:

* ``psf = 1/0.035`` (|e| = h is "big"), ``dsf = 1.0`` (|ė| = 1 m/s is "big");
* ``K_P ∈ [0, 12 000] N/m`` (acts between 1.96 and 10.04 kN/m),
  ``K_D ∈ [2 000, 6 000] N·s/m`` (acts between 2.65 and 5.35 kN·s/m);
* ``force_limit = 500 N``.

Measured (float64, 3 s run): passive overshoot of the body over h ≈ 56.5 % (and still
outside the 2 % band 2 s after the obstacle), fuzzy PD ≈ 0.6 %, inside the 2 % band
0.37 s after reaching h; the force saturates at +500 N on the ramp and at −500 N just
after it, and returns to 0 as the body settles; RMS body acceleration 0.80 vs 0.86 m/s²
passive. (Scenario: ``tests/test_fuzzy_pd.py``.) Larger ``K_D`` (e.g. [3 000, 9 000])
removes the last overshoot but settles more slowly. After the ramp ``ż_r = 0`` and the D term
is ``−K_D ż_s``, a skyhook damper: that is what removes the overshoot; the P term pulls
the body towards the road height and vanishes when it settles on h.
"""

from __future__ import annotations

import jax.numpy as jnp

from suspjax._pytree import pytree_dataclass
from suspjax.controllers.base import Controller

IMPLICATIONS = ("min", "product")


@pytree_dataclass
class FuzzyPDParams:
    """Fuzzy PD parameters (all tunable leaves).

    Attributes:
        psf: proportional scaling factor, 1/m: ``|e| · psf`` is the P unit's input on [0, 1].
        dsf: derivative scaling factor, s/m: ``|ė| · dsf`` is the D unit's input.
        kp_min, kp_max: output universe of the proportional gain ``K_P``, N/m.
        kd_min, kd_max: output universe of the derivative gain ``K_D``, N·s/m.
        force_limit: ``|u| ≤ force_limit``, N (the paper's 500 N).
    """

    psf: float = 1.0 / 0.035
    dsf: float = 1.0
    kp_min: float = 0.0
    kp_max: float = 12000.0
    kd_min: float = 2000.0
    kd_max: float = 6000.0
    force_limit: float = 500.0


def _tri_sets(a):
    """The S/M/B (or SG/MG/BG) memberships of ``a`` in [0, 1], each the shape of ``a``."""
    small = jnp.maximum(0.0, 1.0 - 2.0 * a)
    medium = jnp.maximum(0.0, 1.0 - jnp.abs(2.0 * a - 1.0))
    big = jnp.maximum(0.0, 2.0 * a - 1.0)
    return small, medium, big


def mamdani_gain(a, k_min, k_max, *, n_grid: int = 101, implication: str = "min"):
    """The SISO Mamdani unit: normalised input ``a`` (clipped to [0, 1]) → gain in
    ``[k_min, k_max]``. ``a`` may have any shape; the gain has the same shape."""
    if implication not in IMPLICATIONS:
        raise ValueError(f"implication={implication!r} is not one of {IMPLICATIONS}")
    a = jnp.clip(jnp.asarray(a), 0.0, 1.0)
    s = jnp.linspace(0.0, 1.0, n_grid, dtype=a.dtype)  # normalised output grid
    fire = _tri_sets(a[..., None])  # each (..., 1)
    shape = (1,) * a.ndim + (n_grid,)
    out_sets = [jnp.reshape(m, shape) for m in _tri_sets(s)]
    if implication == "min":
        clipped = [jnp.minimum(w, m) for w, m in zip(fire, out_sets, strict=True)]
    else:
        clipped = [w * m for w, m in zip(fire, out_sets, strict=True)]
    agg = jnp.maximum(jnp.maximum(clipped[0], clipped[1]), clipped[2])
    # For any a in [0, 1] some rule fires at >= 0.5 and its set is 1 on a grid point,
    # so the area is positive and the centroid well defined.
    centroid = jnp.sum(agg * jnp.reshape(s, shape), axis=-1) / jnp.sum(agg, axis=-1)
    return k_min + centroid * (k_max - k_min)


def fuzzy_pd_gains(params: FuzzyPDParams, e, e_dot, *, n_grid: int = 101, implication="min"):
    """``(K_P, K_D)`` for error ``e`` (m) and its rate ``ė`` (m/s), any matching shapes."""
    e, e_dot = jnp.asarray(e), jnp.asarray(e_dot)
    kp = mamdani_gain(
        jnp.abs(e) * params.psf,
        params.kp_min,
        params.kp_max,
        n_grid=n_grid,
        implication=implication,
    )
    kd = mamdani_gain(
        jnp.abs(e_dot) * params.dsf,
        params.kd_min,
        params.kd_max,
        n_grid=n_grid,
        implication=implication,
    )
    return kp, kd


def fuzzy_pd_force(params: FuzzyPDParams, e, e_dot, *, n_grid: int = 101, implication="min"):
    """``clip(K_P(e) e + K_D(ė) ė, ±force_limit)``, N, SPEC convention."""
    kp, kd = fuzzy_pd_gains(params, e, e_dot, n_grid=n_grid, implication=implication)
    u = kp * e + kd * e_dot
    return jnp.clip(u, -params.force_limit, params.force_limit)


def tracking_error(observation):
    """``e = z_r − z_s = −(susp_deflection + tire_deflection)``, m, per corner."""
    return -(jnp.asarray(observation["susp_deflection"]) + observation["tire_deflection"])


def fuzzy_pd(
    *, dt: float = 1.0e-3, n_corners: int = 1, n_grid: int = 101, implication: str = "min"
) -> Controller:
    """The fuzzy PD controller, one per corner; params :class:`FuzzyPDParams`.

    Args:
        dt: the controller's sample time, s (= the simulation step): ``ė`` is the backward
            difference of ``e`` over it.
        n_corners: the model's number of corners (the state holds one previous ``e`` each).
        n_grid: output grid points of the centroid.
        implication: ``"min"`` (Mamdani clipping, default) or ``"product"``.

    State: ``(previous e (n_corners,), has_previous)``; ``ė = 0`` on the first sample.
    """
    if implication not in IMPLICATIONS:
        raise ValueError(f"implication={implication!r} is not one of {IMPLICATIONS}")
    if dt <= 0:
        raise ValueError(f"dt must be positive, got {dt}")
    n_corners = int(n_corners)

    def init(params):
        dtype = jnp.result_type(params.psf, float)
        return (jnp.zeros((n_corners,), dtype), jnp.asarray(False))

    def apply(params, observation, state):
        e_prev, has_prev = state
        e = tracking_error(observation)
        if e.shape != e_prev.shape:
            raise ValueError(
                f"fuzzy_pd was built for n_corners={n_corners} but the observation has "
                f"shape {e.shape}"
            )
        e_dot = jnp.where(has_prev, (e - e_prev.astype(e.dtype)) / dt, jnp.zeros_like(e))
        force = fuzzy_pd_force(params, e, e_dot, n_grid=n_grid, implication=implication)
        return force, (e.astype(e_prev.dtype), jnp.asarray(True))

    return Controller(init, apply)
