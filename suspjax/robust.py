"""Robust tuning: tune against a distribution of vehicles, score on held-out ones.

A :class:`VehicleDistribution` spreads some vehicle quantities by relative half-ranges:
each drawn vehicle multiplies the nominal value by a factor uniform in ``[1 − h, 1 + h]``
(uniform, so every draw is inside the stated range). Quantities map to model fields by
name, so they work on any model: ``sprung_mass`` → ``sprung_mass`` (and, with
``scale_inertia``, every ``*_inertia`` field by the same factor: the same radius of
gyration), ``damping`` → ``damping`` or ``damping_left``/``damping_right``, and so on.
By default one draw per quantity serves every corner (a different damper batch, a
different tyre); with ``independent_sides`` each corner gets its own.

Training: :func:`vehicle_sampler` pairs the tuner's road batch of step ``k`` with one
vehicle per road, drawn from ``fold_in(fold_in(key, k), VEHICLE_STREAM)``, so a resumed run
sees exactly the vehicles an uninterrupted one would; :func:`make_robust_loss` simulates
each road on its own vehicle (``simulate_batch(..., batch_vehicles=True)``, vmapped) and
scores each with its own static tire load. The controller's parameters are computed from
the nominal vehicle (an LQR is designed on the nominal model: the controller does not know
which vehicle it drives); tuned passive rates scale every drawn vehicle's rates.

Evaluation: :func:`held_out_costs` drives every held-out vehicle (drawn from a seed the
training never uses) over the same held-out roads and returns per-vehicle costs;
:func:`summarise` gives their mean and worst case. Cost references stay the nominal
passive vehicle's, so costs are comparable across vehicles and with the nominal runs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax import threefry
from suspjax.cost import CostSpec, cost_terms, raw_terms
from suspjax.parameterise import Tunable, split
from suspjax.rollout import simulate_batch

#: The quantities a distribution may spread, in draw order (the order fixes the keys).
QUANTITIES = ("sprung_mass", "unsprung_mass", "spring_stiffness", "damping", "tire_stiffness")
#: ``fold_in`` tag of the vehicle draws under a step's key (far above any road index).
VEHICLE_STREAM = 0x7E41C1E
#: ``fold_in`` tag of the held-out vehicles under ``PRNGKey(held_out_seed)``.
HELD_OUT_STREAM = 0x4E1D0


class VehicleDistribution(NamedTuple):
    """Relative half-ranges ``h`` (factor uniform in ``[1 − h, 1 + h]``, ``0 <= h < 1``).

    Attributes:
        sprung_mass, unsprung_mass, spring_stiffness, damping, tire_stiffness: half-ranges.
        independent_sides: one draw per field (corner) instead of one per quantity.
        scale_inertia: scale every ``*_inertia`` field by the sprung-mass factor.
    """

    sprung_mass: float = 0.0
    unsprung_mass: float = 0.0
    spring_stiffness: float = 0.0
    damping: float = 0.0
    tire_stiffness: float = 0.0
    independent_sides: bool = False
    scale_inertia: bool = True

    @classmethod
    def from_config(cls, section: dict) -> VehicleDistribution:
        """From the validated ``tuning.vehicle_distribution`` section."""
        return cls(**{k: section[k] for k in cls._fields})

    def spread(self) -> dict[str, float]:
        """The quantities with a non-zero half-range."""
        return {q: float(getattr(self, q)) for q in QUANTITIES if getattr(self, q) > 0}

    def describe(self) -> str:
        parts = [f"{q} ±{100 * h:g} %" for q, h in self.spread().items()]
        sides = "each corner drawn separately" if self.independent_sides else "one draw per axle"
        return ", ".join(parts) + f" (uniform; {sides})"


def quantity_fields(vehicle: Any, quantity: str) -> list[str]:
    """The fields of ``vehicle`` a quantity spreads (``damping`` → ``damping_left``, …)."""
    names = [f.name for f in dataclasses.fields(vehicle)]
    found = [n for n in names if n == quantity or n.startswith(quantity + "_")]
    if not found:
        raise ValueError(
            f"the vehicle {type(vehicle).__name__} has no field for {quantity!r}; "
            f"its fields: {', '.join(names)}"
        )
    return found


def draw_factors(
    key: jax.Array, dist: VehicleDistribution, vehicle: Any, n: int
) -> dict[str, jnp.ndarray]:
    """``n`` vehicles' multiplicative factors, ``{field: (n,)}``, deterministic per ``key``.

    Quantity ``q`` uses the key ``fold_in(key, QUANTITIES.index(q))``, so adding a spread
    to one quantity does not change the draws of the others.
    """
    dtype = jnp.result_type(float)
    factors: dict[str, jnp.ndarray] = {}
    for index, quantity in enumerate(QUANTITIES):
        h = float(getattr(dist, quantity))
        if h <= 0:
            continue
        if not h < 1:
            raise ValueError(f"half-range of {quantity} must be in [0, 1), got {h!r}")
        fields = quantity_fields(vehicle, quantity)
        width = len(fields) if dist.independent_sides else 1
        u = threefry.uniform(threefry.fold_in(key, index), (n, width), dtype)
        draw = 1.0 + h * (2.0 * u - 1.0)
        for j, name in enumerate(fields):
            factors[name] = draw[:, j if dist.independent_sides else 0]
        if quantity == "sprung_mass" and dist.scale_inertia:
            names = [f.name for f in dataclasses.fields(vehicle)]
            for name in names:
                if name.endswith("_inertia"):
                    factors[name] = draw[:, 0]
    return factors


def perturb(vehicle: Any, factors: dict[str, jnp.ndarray]) -> Any:
    """A batch of vehicles (every field with the leading axis ``n``): ``vehicle`` with each
    field in ``factors`` multiplied by its factor, the rest repeated."""
    n = next(iter(factors.values())).shape[0]
    changes = {}
    for f in dataclasses.fields(vehicle):
        value = jnp.asarray(getattr(vehicle, f.name))
        if f.name in factors:
            changes[f.name] = value * factors[f.name].astype(value.dtype)
        else:
            changes[f.name] = jnp.broadcast_to(value, (n,) + value.shape)
    return dataclasses.replace(vehicle, **changes)


def vehicle_sampler(
    sample_roads: Callable, dist: VehicleDistribution, vehicle: Any, n: int
) -> Callable:
    """``key -> (roads, factors)``: the tuner's roads of that key (unchanged) and one vehicle
    per road from ``fold_in(key, VEHICLE_STREAM)``."""

    def sample(key):
        factors = draw_factors(threefry.fold_in(key, VEHICLE_STREAM), dist, vehicle, n)
        return sample_roads(key), factors

    return sample


def _scores(model, controller, params, plants, roads, dt, cost, checkpoint):
    """Per-road cost terms (each road on its own vehicle), its raw ride, and divergence."""
    result = simulate_batch(
        model, plants, controller, params, roads, dt, batch_vehicles=True, checkpoint=checkpoint
    )
    static = jax.vmap(model.static_tire_load)(plants)
    terms = jax.vmap(lambda o, s: cost_terms(o, s, dt, cost))(result.outputs, static)
    ride = jax.vmap(lambda o, s: raw_terms(o, s, dt, cost.skip)["ride"])(result.outputs, static)
    return terms, ride, result.diverged


def make_robust_loss(
    model, controller, tunable: Tunable, vehicle, dt: float, cost: CostSpec
) -> Callable:
    """``loss(free_raw, (roads, factors)) -> (cost, terms)``: like
    :func:`suspjax.tuning.make_loss`, with road ``i`` driven by vehicle ``i``."""
    _, fixed = split(tunable.raw, tunable.free)

    def loss(free_raw, batch):
        roads, factors = batch
        vehicle_, params = tunable.to_params({**fixed, **free_raw}, vehicle)
        plants = perturb(vehicle_, factors)
        terms, _, diverged = _scores(model, controller, params, plants, roads, dt, cost, True)
        means = {k: jnp.mean(v) for k, v in terms.items()}
        total = jnp.where(jnp.any(diverged), jnp.inf, means.pop("total"))
        return total, means

    return loss


def held_out_factors(
    seed: int, dist: VehicleDistribution, vehicle: Any, n: int
) -> dict[str, jnp.ndarray]:
    """The ``n`` held-out vehicles of ``seed`` (a stream the training draws never use)."""
    key = jax.random.fold_in(jax.random.PRNGKey(seed), HELD_OUT_STREAM)
    return draw_factors(key, dist, vehicle, n)


def held_out_costs(
    model, controller, params, vehicle, factors, roads, dt: float, cost: CostSpec
) -> dict[str, np.ndarray]:
    """Every vehicle over every road: per-vehicle means over the roads.

    Returns ``{"cost": (n,), "ride": (n,), "diverged": (n,)}``: the tuning cost, the raw
    Wk-weighted RMS body acceleration (m/s²) and whether any road diverged (its cost is
    then ``inf``). Vehicles run one after another (``lax.map``), roads vmapped, so memory
    holds one vehicle's roads.
    """
    plants = perturb(vehicle, factors)
    n_roads = roads.shape[0]

    def one(plant):
        repeated = jax.tree_util.tree_map(
            lambda x: jnp.broadcast_to(x, (n_roads,) + x.shape), plant
        )
        terms, ride, diverged = _scores(model, controller, params, repeated, roads, dt, cost, False)
        bad = jnp.any(diverged)
        return jnp.where(bad, jnp.inf, jnp.mean(terms["total"])), jnp.mean(ride), bad

    costs, ride, diverged = jax.jit(lambda p: jax.lax.map(one, p))(plants)
    return {
        "cost": np.asarray(costs, np.float64),
        "ride": np.asarray(ride, np.float64),
        "diverged": np.asarray(diverged),
    }


def summarise(per_vehicle: dict[str, np.ndarray]) -> dict[str, float]:
    """Mean and worst case (max) across vehicles of the cost and the ride.

    ``worst_vehicle`` is the index of the worst-cost vehicle (the first, on ties).
    """
    cost, ride = per_vehicle["cost"], per_vehicle["ride"]
    return {
        "cost_mean": float(np.mean(cost)),
        "cost_worst": float(np.max(cost)),
        "cost_std": float(np.std(cost)),
        "rms_body_acc_wk_mean": float(np.mean(ride)),
        "rms_body_acc_wk_worst": float(np.max(ride)),
        "worst_vehicle": float(np.argmax(cost)),
        "n_vehicles": float(cost.shape[0]),
        "diverged_vehicles": float(np.sum(per_vehicle["diverged"])),
    }


def _describe_vehicle(factors: dict[str, np.ndarray], index: int) -> list[str]:
    """``["sprung_mass ×0.859", "damping ×0.949", …]``: one entry per quantity when its
    fields share the draw, else one per field; inertias (which follow the mass) left out."""
    out, done = [], set()
    for name in factors:
        if name in done or name.endswith("_inertia"):
            continue
        quantity = next((q for q in QUANTITIES if name == q or name.startswith(q + "_")), name)
        group = [k for k in factors if k == quantity or k.startswith(quantity + "_")]
        values = [float(np.asarray(factors[k])[index]) for k in group]
        done.update(group)
        if len(set(values)) == 1:
            out.append(f"{quantity} ×{values[0]:.3f}")
        else:
            out += [f"{k} ×{v:.3f}" for k, v in zip(group, values, strict=True)]
    return out


def report_lines(
    held_out: dict[str, dict[str, float]],
    dist: VehicleDistribution,
    factors: dict[str, np.ndarray],
    scenario: str,
    robust_names: set[str],
) -> list[str]:
    """The report.md section of the held-out vehicles (numbers from ``metrics.json``)."""
    n = int(next(iter(held_out.values()))["n_vehicles"])
    lines = [
        "## Held-out vehicles",
        "",
        f"{n} vehicles drawn from {dist.describe()}, from a seed the training never used, "
        f"each driven over every road of `{scenario}`; the cost of a vehicle is its mean over "
        "the roads, normalised by the nominal passive references. Robust-tuned controllers "
        "(trained on a fresh vehicle per road) are marked *robust*.",
        "",
        "| controller | tuned on | mean cost | worst cost | std | mean Wk RMS acc [m/s²] | "
        "worst Wk RMS acc [m/s²] | worst vehicle |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, row in held_out.items():
        worst = int(row["worst_vehicle"])
        desc = ", ".join(_describe_vehicle(factors, worst))
        tuned_on = "robust" if name in robust_names else "–"
        lines.append(
            f"| {name} | {tuned_on} | {row['cost_mean']:.4g} | {row['cost_worst']:.4g} | "
            f"{row['cost_std']:.3g} | {row['rms_body_acc_wk_mean']:.4g} | "
            f"{row['rms_body_acc_wk_worst']:.4g} | {desc} |"
        )
    return lines + [""]


def held_out_section(
    cfg: dict,
    model,
    vehicle,
    controllers,
    scenarios,
    dt: float,
    cost: CostSpec,
    tuned_info,
    metrics,
) -> tuple[dict, list[str]]:
    """What ``python -m suspjax.tune`` adds for ``tuning.vehicle_distribution.held_out``.

    Returns ``(metrics, report lines)``: ``metrics`` with a ``"held_out_vehicles"`` entry per
    scored controller (:func:`summarise`; fault cases are left out) and the report section;
    ``(metrics, [])`` unchanged when ``held_out`` is 0.
    """
    section = cfg["tuning"]["vehicle_distribution"]
    n = section["held_out"]
    if n == 0:
        return metrics, []
    dist = VehicleDistribution.from_config(section)
    by_name = {s.name: s for s in scenarios}
    scenario = section["held_out_scenario"] or next(
        s["name"] for s in cfg["scenarios"] if s["road"]["type"] == "iso8608"
    )
    roads = by_name[scenario].roads
    factors = held_out_factors(section["held_out_seed"], dist, vehicle, n)
    rows = {}
    for built in controllers:
        if built.spec.get("fault", "none") != "none":
            continue
        own = vehicle if built.vehicle is None else built.vehicle
        per_vehicle = held_out_costs(
            model, built.controller, built.params, own, factors, roads, dt, cost
        )
        rows[built.name] = summarise(per_vehicle)
    merged = {
        name: {**per, "held_out_vehicles": rows[name]} if name in rows else per
        for name, per in metrics.items()
    }
    robust_names = {k for k, v in tuned_info.items() if v.get("robust")}
    factors_np = {k: np.asarray(v) for k, v in factors.items()}
    return merged, report_lines(rows, dist, factors_np, scenario, robust_names)


__all__ = [
    "QUANTITIES",
    "VehicleDistribution",
    "draw_factors",
    "held_out_costs",
    "held_out_section",
    "held_out_factors",
    "make_robust_loss",
    "perturb",
    "quantity_fields",
    "report_lines",
    "summarise",
    "vehicle_sampler",
]
