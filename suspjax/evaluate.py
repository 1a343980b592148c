"""Score configured controllers on configured scenarios: the core of ``simulate``.

Every controller runs on every scenario's roads in ONE batched, jit-compiled call
(all scenarios' roads stacked along the batch axis), and is scored by the same
metrics (:mod:`suspjax.metrics`). Results are plain Python numbers, ready for JSON.

The call is compiled once per controller *object*: entries that share their pure functions
(:func:`suspjax.build.build_controller` gives config entries built alike one object; a
tuned controller keeps its seed's) reuse the compiled program with their own parameters —
the tune job's 13 entries of ``configs/front_axle.yaml`` compile 7 simulations instead of
13, ``simulate``'s 10 compile 7 (docs/PERFORMANCE.md, attempt 70).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from suspjax import metrics as metric_lib
from suspjax.build import BuiltController, Scenario, build_all
from suspjax.cost import CostSpec, cost_terms
from suspjax.models import Model
from suspjax.rollout import simulate_batch

#: Metrics that only mean something on step-like roads.
STEP_METRICS = ("settling_time", "overshoot")


def _base_name(name: str) -> str:
    # Longest suffix first: "_front_left" also ends with "_left".
    for suffix in ("_front_left", "_front_right", "_rear_left", "_rear_right", "_left", "_right"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def _overshoot_not_applicable(model: Model, road) -> set[str]:
    """Overshoot keys of corners whose final road height is inside the settling band
    (e.g. the unstepped side of a one-sided step, or any bump): omitted, not reported as 0."""
    road = np.asarray(road)
    band = metric_lib.SETTLING_BAND * np.max(np.abs(road))
    return {
        f"overshoot_{c}" if c else "overshoot"
        for c, final in zip(model.corner_names, road[-1], strict=True)
        if abs(final) <= band
    }


class Divergence(NamedTuple):
    """Where a run went non-finite (or beyond the divergence threshold)."""

    controller: str
    scenario: str
    road: int
    time: float
    #: The last healthy sample of the state-like signals, name -> per-corner values
    #: (see :data:`DIVERGENCE_SIGNALS`).
    last_sample: dict

    @property
    def body_displacement(self) -> list[float]:
        """Body corner displacements just before the divergence, m."""
        return self.last_sample["body_displacement"]

    def message(self) -> str:
        def values(xs):
            return "[" + ", ".join(f"{x:.3g}" for x in xs) + "]"

        state = ", ".join(
            f"{name} {values(self.last_sample[name])} {DIVERGENCE_SIGNALS[name]}"
            for name in DIVERGENCE_SIGNALS
            if name in self.last_sample
        )
        return (
            f"controller {self.controller!r} diverged on scenario {self.scenario!r} "
            f"(road {self.road}) at t = {self.time:.4f} s; state just before: {state}"
        )


#: Signals a divergence report shows (per corner), with their units.
DIVERGENCE_SIGNALS = {
    "body_displacement": "m",
    "body_velocity": "m/s",
    "wheel_displacement": "m",
    "susp_deflection": "m",
    "force": "N",
}


class Evaluation(NamedTuple):
    """``metrics``: controller -> scenario -> metric -> number (mean over the scenario's
    roads); ``samples``: scenario -> controller -> outputs of the scenario's first road;
    ``time``: sample times; ``divergences``: every diverged run."""

    metrics: dict[str, dict[str, dict[str, float]]]
    samples: dict[str, dict[str, dict[str, np.ndarray]]]
    time: np.ndarray
    divergences: list[Divergence]


def _runner(model: Model, controller, dt: float, travel_limit: float, skip: float, cost):
    def run(vehicle, params, roads):
        result = simulate_batch(model, vehicle, controller, params, roads, dt)
        scores = metric_lib.metrics_batch(
            result,
            model=model,
            vehicle=vehicle,
            dt=dt,
            travel_limit=travel_limit,
            step_like=True,
            skip=skip,
        )
        if cost is not None:
            static = model.static_tire_load(vehicle)
            terms = jax.vmap(lambda o: cost_terms(o, static, dt, cost))(result.outputs)
            scores = {**scores, "cost": terms["total"]}
        return result, scores

    return jax.jit(run)


def evaluate(
    model: Model,
    vehicle: Any,
    controllers: list[BuiltController],
    scenarios: list[Scenario],
    dt: float,
    *,
    travel_limit: float = 0.1,
    skip: float = 0.0,
    cost: CostSpec | None = None,
) -> Evaluation:
    """Simulate and score every controller on every scenario (see the module docstring).

    With ``cost`` each scenario also gets the tuning cost (:mod:`suspjax.cost`) under
    ``"cost"``, so tuned and seed controllers are compared on the objective itself.
    """
    roads = jnp.concatenate([s.roads for s in scenarios], axis=0)
    bounds = np.cumsum([0] + [s.roads.shape[0] for s in scenarios])
    metrics: dict = {}
    samples: dict = {s.name: {} for s in scenarios}
    divergences: list[Divergence] = []
    time = None
    # One jitted run per controller object: controllers that share their pure functions
    # (suspjax.build.construction: the seed and tuned FLC, every LQR) share its compile.
    # (Keyed by identity: a controller need not be hashable; the list keeps each alive.)
    runners: dict = {}
    for built in controllers:
        run = runners.get(id(built.controller))
        if run is None:
            run = runners[id(built.controller)] = _runner(
                model, built.controller, dt, travel_limit, skip, cost
            )
        own_vehicle = vehicle if built.vehicle is None else built.vehicle
        result, scores = run(own_vehicle, built.params, roads)
        time = np.asarray(result.time[0])
        diverged = np.asarray(result.diverged)
        steps = np.asarray(result.divergence_step)
        per_scenario = {}
        for k, scenario in enumerate(scenarios):
            lo, hi = bounds[k], bounds[k + 1]
            bad = np.flatnonzero(diverged[lo:hi])
            if bad.size:
                i = int(bad[0]) + lo
                step = int(steps[i])
                last = max(step - 1, 0)
                sample = {
                    name: [float(x) for x in np.asarray(result.outputs[name][i, last])]
                    for name in DIVERGENCE_SIGNALS
                    if name in result.outputs
                }
                div = Divergence(built.name, scenario.name, i - lo, step * dt, sample)
                divergences.append(div)
                per_scenario[scenario.name] = {
                    "diverged": True,
                    "divergence_time": step * dt,
                    "diverged_roads": int(bad.size),
                }
                continue
            names = [n for n in scores if scenario.step_like or _base_name(n) not in STEP_METRICS]
            if scenario.step_like:
                names = [n for n in names if n not in _overshoot_not_applicable(model, roads[lo])]
            per_scenario[scenario.name] = {
                n: float(np.mean(np.asarray(scores[n])[lo:hi])) for n in names
            }
            samples[scenario.name][built.name] = jax.tree_util.tree_map(
                lambda x, lo=lo: np.asarray(x[lo]), result.outputs
            )
        metrics[built.name] = per_scenario
    return Evaluation(metrics, samples, time, divergences)


class ConfigEvaluation(NamedTuple):
    """A validated config built by :func:`~suspjax.build.build_all` and its evaluation."""

    model: Model
    vehicle: Any
    scenarios: list[Scenario]
    controllers: list[BuiltController]
    evaluation: Evaluation


def evaluate_config(cfg: dict) -> ConfigEvaluation:
    """Build a validated config and :func:`evaluate` every controller on every scenario,
    with the config's ``simulation`` settings (``dt``, ``travel_limit``, ``metrics_skip``)."""
    model, vehicle, scenarios, controllers = build_all(cfg)
    sim = cfg["simulation"]
    evaluation = evaluate(
        model,
        vehicle,
        controllers,
        scenarios,
        sim["dt"],
        travel_limit=sim["travel_limit"],
        skip=sim["metrics_skip"],
    )
    return ConfigEvaluation(model, vehicle, scenarios, controllers, evaluation)


def metrics_table(metrics: dict, columns: tuple[str, ...]) -> str:
    """A fixed-width text table: one row per (scenario, controller), selected metrics."""
    widths = [max(len(c) + 2, 12) for c in columns]
    head = f"{'scenario':<18} {'controller':<22}" + "".join(
        f"{c:>{w}}" for c, w in zip(columns, widths, strict=True)
    )
    lines = [head, "-" * len(head)]
    scenarios = list(next(iter(metrics.values())))
    for scenario in scenarios:
        for name, per in metrics.items():
            row = per[scenario]
            if row.get("diverged"):
                cells = f"  DIVERGED at t = {row['divergence_time']:.3f} s"
            else:
                cells = "".join(
                    f"{row[c]:>{w}.4g}" if c in row else f"{'-':>{w}}"
                    for c, w in zip(columns, widths, strict=True)
                )
            lines.append(f"{scenario:<18} {name:<22}" + cells)
    return "\n".join(lines)
