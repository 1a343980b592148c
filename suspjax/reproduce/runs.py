"""Running the reproduce configs, and the numbers derived from a run for the JSON."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

#: Where the reproduce configs live (the repository's ``configs/reproduce``).
CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs" / "reproduce"
#: Band of the settling time (as suspjax.metrics.SETTLING_BAND), fraction of the step height.
BAND = 0.02
#: Window at the end of a run over which the residual motion is measured, s.
RESIDUAL_WINDOW = 0.5
#: Start of the "tail" of a step response: this long after the road stops changing, s.
TAIL_DELAY = 0.5


class Run(NamedTuple):
    """One config run through the library."""

    stem: str
    cfg: dict
    model: Any
    vehicle: Any
    scenarios: list
    controllers: list
    evaluation: Any


def config_paths(names: list[str] | None = None, folder: Path = CONFIG_DIR) -> list[Path]:
    """The reproduce configs, sorted; ``names`` (stems or paths) selects some of them."""
    if not names:
        return sorted(folder.glob("*.yaml"))
    paths = []
    for name in names:
        path = Path(name)
        if path.suffix != ".yaml":
            path = folder / f"{name}.yaml"
        paths.append(path)
    return paths


def run_config(stem: str, cfg: dict) -> Run:
    """Build and evaluate one validated config (every controller on every scenario)."""
    from suspjax.evaluate import evaluate_config

    return Run(stem, cfg, *evaluate_config(cfg))


def _last_change_onset(road: np.ndarray, tol: float) -> int:
    """First sample of the last stretch over which the road changes (its last step's onset)."""
    changing = np.any(np.abs(np.diff(road, axis=0)) > tol, axis=1)
    idx = np.flatnonzero(changing)
    if idx.size == 0:
        return 0
    k = idx[-1]
    while k > 0 and changing[k - 1]:
        k -= 1
    return int(k + 1)


def _time_to_last_exit(outside: np.ndarray, start: int, dt: float) -> float:
    """From sample ``start`` to the last sample ``outside`` the band, s (0 if never outside)."""
    if not outside.any():
        return 0.0
    return max(int(np.flatnonzero(outside)[-1]) - start, 0) * dt


def derived_metrics(run: Run) -> dict:
    """Step-response numbers computed here from the simulated signals of each scenario's
    first road: scenario -> controller -> name -> number (per corner, suffixed like the
    library's metrics). Only step-like scenarios. With ``h`` the largest |road height|:

    * ``settling_after_last_step``: from the onset of the road's last change (the second
      step of a double step) to the last sample outside ``±2 % h`` of the final road
      height (as ``settling_time``, which counts from the first onset);
    * ``settled``: 1 if the displacement is inside that band at the end of the run, else 0;
    * ``run_after_onset``: the run's length after the first onset, s (``settling_time``
      equals it when the response has not settled);
    * ``settling_time_defl``: as ``settling_time`` but for the suspension deflection
      ``z_s − z_u`` (reference 0) — the thesis's "relative sprung mass displacement"
      read as relative to the wheel;
    * ``residual_pct``: the largest |z_s − final road height| over the last 0.5 s, % of h;
    * ``rms_body_acc_tail``: RMS body acceleration from 0.5 s after the road stops changing;
    * ``max_body_acc``, ``min_body_acc`` (m/s²), ``max_susp_deflection``,
      ``min_susp_deflection`` (m): signed extremes;
    * ``max_force``, ``min_force``, ``final_force`` (N, signed), ``final_susp_deflection``
      (m), ``final_body_error`` (m, z_s − final road height, at the end of the run);
    * ``max_diff_vs_flc`` (m) and ``max_diff_vs_flc_pct`` (% of h): the largest gap between
      this controller's sprung-mass displacement and that of the controller named ``flc``
      in the same config (when there is one).
    """
    dt = run.cfg["simulation"]["dt"]
    samples = run.evaluation.samples
    out: dict = {}
    for scenario in run.scenarios:
        if not scenario.step_like or not samples[scenario.name]:
            continue
        per: dict = {}
        by_ctrl = samples[scenario.name]
        reference_flc = by_ctrl.get("flc")
        for name, sig in by_ctrl.items():
            road = np.asarray(sig["road"], np.float64)
            n = road.shape[0]
            h = float(np.max(np.abs(road)))
            tol = 1e-6 * h
            band = BAND * h
            moved = np.any(np.abs(road - road[0:1]) > tol, axis=1)
            onset = int(np.argmax(moved))
            last_onset = _last_change_onset(road, tol)
            arrived = n - 1 - int(np.argmax(np.any(np.abs(road - road[-1:]) > tol, axis=1)[::-1]))
            tail_start = min(arrived + int(round(TAIL_DELAY / dt)), n - 1)
            n_window = max(int(round(RESIDUAL_WINDOW / dt)), 1)
            row: dict[str, float] = {}
            for j, corner in enumerate(run.model.corner_names):
                z = np.asarray(sig["body_displacement"], np.float64)[:, j]
                defl = np.asarray(sig["susp_deflection"], np.float64)[:, j]
                acc = np.asarray(sig["body_acc"], np.float64)[:, j]
                force = np.asarray(sig["force"], np.float64)[:, j]
                ref = road[-1, j]
                outside = np.abs(z - ref) > band
                values = {
                    "settling_after_last_step": _time_to_last_exit(outside, last_onset, dt),
                    "settled": float(not outside[-1]),
                    "run_after_onset": (n - 1 - onset) * dt,
                    "settling_time_defl": _time_to_last_exit(np.abs(defl) > band, onset, dt),
                    "residual_pct": 100.0 * float(np.max(np.abs(z[-n_window:] - ref))) / h,
                    "rms_body_acc_tail": float(np.sqrt(np.mean(acc[tail_start:] ** 2))),
                    "max_body_acc": float(np.max(acc)),
                    "min_body_acc": float(np.min(acc)),
                    "max_susp_deflection": float(np.max(defl)),
                    "min_susp_deflection": float(np.min(defl)),
                    "max_force": float(np.max(force)),
                    "min_force": float(np.min(force)),
                    "final_force": float(force[-1]),
                    "final_susp_deflection": float(defl[-1]),
                    "final_body_error": float(z[-1] - ref),
                }
                if reference_flc is not None and name != "flc":
                    z_ref = np.asarray(reference_flc["body_displacement"], np.float64)[:, j]
                    gap = float(np.max(np.abs(z - z_ref)))
                    values["max_diff_vs_flc"] = gap
                    values["max_diff_vs_flc_pct"] = 100.0 * gap / h
                for key, value in values.items():
                    row[f"{key}_{corner}" if corner else key] = float(value)
            per[name] = row
        out[scenario.name] = per
    return out


def controller_facts(run: Run) -> dict:
    """Facts about the configured controllers: controller -> name -> number.

    LQR: ``max_abs_gain`` (largest |K| entry, N/m or N·s/m), ``max_real_eig`` (largest real
    part of the closed-loop eigenvalues on the linear model, 1/s; < 0 is stable) and
    ``max_eig_shift`` (largest distance of a closed-loop eigenvalue from the nearest
    passive one, 1/s). Fuzzy (thesis FLC): ``added_stiffness`` and ``added_damping`` (the
    control surface's slope at zero, N/m and N·s/m). Passive: ``max_real_eig``.
    """
    import jax.numpy as jnp

    from suspjax.controllers import local_stiffness_damping
    from suspjax.controllers.lqr import closed_loop_eigenvalues

    a, _, _ = run.model.linearise(run.vehicle)
    open_eigs = np.linalg.eigvals(np.asarray(a, np.float64))
    facts: dict = {}
    for built in run.controllers:
        kind = built.spec["type"]
        if kind == "lqr":
            gain = np.asarray(built.params.gain, np.float64)
            eigs = np.asarray(closed_loop_eigenvalues(run.model, run.vehicle, jnp.asarray(gain)))
            shift = max(float(np.min(np.abs(open_eigs - e))) for e in eigs)
            facts[built.name] = {
                "max_abs_gain": float(np.max(np.abs(gain))),
                "max_real_eig": float(np.max(eigs.real)),
                "max_eig_shift": shift,
            }
        elif kind == "fuzzy":
            k_add, c_add = local_stiffness_damping(built.params)
            facts[built.name] = {"added_stiffness": float(k_add), "added_damping": float(c_add)}
        elif kind == "passive":
            facts[built.name] = {"max_real_eig": float(np.max(open_eigs.real))}
    return facts


def summarise(run: Run, path: Path | None = None) -> dict:
    """The JSON entry of one run: setup, metrics, derived numbers, facts.

    ``file`` is ``path`` relative to the repository when it lies inside it, so the JSON does
    not depend on where the checkout is.
    """
    sim = run.cfg["simulation"]
    return {
        "file": _display_path(path) if path is not None else None,
        "model": run.cfg["model"]["type"],
        "linear": run.cfg["model"]["linear"],
        "dt": sim["dt"],
        "duration": sim["duration"],
        "dtype": sim["dtype"],
        "scenarios": {s["name"]: s["road"] for s in run.cfg["scenarios"]},
        "controllers": {c["name"]: c for c in run.cfg["controllers"]},
        "metrics": run.evaluation.metrics,
        "derived": derived_metrics(run),
        "facts": controller_facts(run),
        "divergences": [d.message() for d in run.evaluation.divergences],
    }


def _display_path(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(CONFIG_DIR.parents[1]))
    except ValueError:
        return str(path)
