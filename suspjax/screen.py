"""A screen of starts: the tuner run from several starting points, the best one kept.

The gradient tuner finishes in the basin of the point it starts from. From the thesis
preset that is not the lowest-cost basin there is: FLCs whose deflection input has a middle
membership set a few centimetres wide ride better at a lower cost, and the tuner from the
preset widens that set instead (docs/TUNING.md, "The tuned FLC is not the best FLC there
is"; docs/PERFORMANCE.md, runs 34-37). A screen (``tuning.tune[].screen``) tunes several
starts on the same training roads and keeps the one whose training cost over its last
steps is lowest:

* :func:`narrowed_starts` — the seed itself and, for a fuzzy seed, the seed with each
  combination of ``sets`` of one input's membership sets narrowed to ``σ = sigma``
  (scaled-input units: metres of deflection at the thesis preset's scaling of 1). With the
  thesis preset, ``input: 0, sets: 2, sigma: 0.03``: the preset and its ten pairs of
  deflection sets at 3 cm.
* :func:`window_costs` — each start's mean training cost over the same last steps: every
  start trains on the same road stream (step ``k`` on the roads of ``fold_in(key, k)``), so
  over the same steps the starts are compared on the same roads.
* :func:`tune_starts` — every start tuned, the best kept, and the screen's record: what
  ``python -m suspjax.tune`` runs for a screened item. Where the loss has a stacked form
  (:func:`suspjax.fast.make_stacked_loss`) the starts are tuned together, one program per
  step (:func:`suspjax.tuning.tune_stacked`), else one after another
  (:func:`suspjax.tuning.tune`).

Each start is a raw point of one :class:`~suspjax.parameterise.Tunable`: a narrowed set is
the seed's width times ``exp(raw)`` with ``raw = log(sigma / seed width)``, the same
parameterisation a seed with that width would have (``σ_seed · exp(r)``), shifted. So the
starts can share one compiled step.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from suspjax.controllers import fuzzy
from suspjax.parameterise import Tunable


class StartError(ValueError):
    """A screen that does not fit its seed; ``key`` is the ``screen`` key at fault."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


class Start(NamedTuple):
    """One start of a screen.

    Attributes:
        label: ``"seed"``, or ``"sets_2_3"`` for the seed with sets 2 and 3 of the screened
            input narrowed (0-based, in the input's order: NL, NS, Z, PS, PL for the thesis
            preset).
        raw: the start's raw point (every group of the tunable).
        narrowed: the narrowed sets' indices (empty for the seed).
    """

    label: str
    raw: dict
    narrowed: tuple[int, ...]


def fuzzy_params_of(params: Any) -> fuzzy.FuzzyParams:
    """The :class:`~suspjax.controllers.fuzzy.FuzzyParams` of a fuzzy seed (its base where
    it has a road preview), or ``ValueError``."""
    base = getattr(params, "base", params)
    if not isinstance(base, fuzzy.FuzzyParams):
        raise ValueError(f"narrowed starts need a fuzzy seed, got {type(base).__name__}")
    return base


def narrowed_starts(
    tunable: Tunable, params: Any, *, input: int, sets: int, sigma: float
) -> list[Start]:
    """The seed and the seed with each combination of ``sets`` of input ``input``'s
    membership sets at ``σ = sigma`` (scaled-input units), as raw points of ``tunable``
    (:func:`suspjax.parameterise.fuzzy_tunable`'s, of the seed ``params``).

    Raises :class:`StartError` (a ``ValueError``; its ``key`` the ``screen`` key at fault)
    naming what is allowed when ``input`` or ``sets`` does not fit the seed, ``sigma`` is
    not positive, or the input has a set of width 0 (``0 · exp(raw)`` cannot be narrowed).
    """
    widths = fuzzy_params_of(params).widths
    if not 0 <= input < len(widths):
        raise StartError("input", f"input {input}: the seed has inputs 0 to {len(widths) - 1}")
    seed_widths = np.abs(np.asarray(widths[input], dtype=float))
    n_sets = len(seed_widths)
    if not 1 <= sets <= n_sets:
        raise StartError(
            "sets", f"sets {sets}: input {input} has {n_sets} sets (allowed: 1 to {n_sets})"
        )
    if not sigma > 0:
        raise StartError("sigma", f"sigma {sigma}: allowed: > 0")
    if not np.all(seed_widths > 0):
        zero = [int(j) for j in np.flatnonzero(~(seed_widths > 0))]
        raise StartError(
            "input",
            f"input {input}: its sets {zero} have width 0 in the seed, and a width "
            "σ_seed·exp(raw) of 0 cannot be narrowed; allowed: an input whose widths are > 0",
        )
    raw_widths = tunable.raw["widths"]
    starts = [Start("seed", tunable.raw, ())]
    for combo in itertools.combinations(range(n_sets), sets):
        row = raw_widths[input]
        for j in combo:
            # the raw width of a set at sigma in the seed's parameterisation σ_seed·exp(raw)
            row = row.at[j].set(jnp.log(sigma / seed_widths[j]).astype(row.dtype))
        new_widths = tuple(row if i == input else w for i, w in enumerate(raw_widths))
        label = "sets_" + "_".join(str(j) for j in combo)
        starts.append(Start(label, {**tunable.raw, "widths": new_widths}, combo))
    return starts


def window_costs(histories: list[list[dict]], rank_over: int) -> tuple[list[float], range]:
    """Each history's mean training cost over the same last ``rank_over`` steps.

    The window is the last ``rank_over`` steps of the longest history: suspjax.tune runs
    every start to its steps, with no plateau stop, so that is the screen's steps (unless
    every start stopped early), and each start is scored on the same roads. A start with a
    non-finite cost in the window scores ``inf``, and so does one whose history ends before
    the window's end (an L-BFGS start that stopped on a non-finite step): ranked last, it
    cannot move the others' window. (An L-BFGS start stopped with a finite last cost, a
    line search ending on a finite value with a non-finite gradient, ranks last too.)

    Returns:
        ``(costs, steps)``: one mean per history, and the window's step indices.
    """
    n = max(len(h) for h in histories)
    steps = range(max(n - rank_over, 0), n)
    costs = []
    for history in histories:
        if len(history) < n:
            costs.append(np.inf)
            continue
        values = np.asarray([history[k]["cost"] for k in steps], dtype=float)
        costs.append(
            float(values.mean()) if values.size and np.all(np.isfinite(values)) else np.inf
        )
    return costs, steps


def tune_starts(
    tunable: Tunable,
    starts: list[Start],
    build_loss: Callable[[Tunable], Callable],
    sample_roads: Callable,
    spec,
    *,
    rank_over: int,
    batch: int,
    label: str,
    build_stacked_loss: Callable[[Tunable], Callable | None] | None = None,
    **tune_options,
):
    """Tune every start on the same road stream with ``spec`` (an
    :class:`~suspjax.tuning.OptimiserSpec`; its steps each start's, its plateau test off)
    and keep the one :func:`window_costs` ranks lowest.

    Args:
        tunable: the seed's tunable; ``starts`` are raw points of it
            (:func:`narrowed_starts`).
        build_loss: ``tunable -> loss`` (:func:`suspjax.tuning.make_loss` or the batched
            core's). Where ``widths`` is free every start runs one loss and one compiled
            step; else each start's loss holds its own fixed widths, and compiles its own.
        sample_roads: ``key -> roads`` of the training batch.
        rank_over: how many last steps rank the starts.
        batch: training roads per step (for the simulations count).
        label: the tuned controller's name; start ``s`` checkpoints as ``<label>.<s>``
            (every start together as ``<label>.starts`` where they are stacked).
        build_stacked_loss: ``tunable -> loss of every start at once``
            (:func:`suspjax.fast.make_stacked_loss`), or ``None`` where the loss has no
            such form. With it, ``widths`` free and an optimiser other than ``lbfgs``, the
            starts are tuned together (:func:`suspjax.tuning.tune_stacked`: one program
            per step, the roads drawn once; each start's history and result are its own
            tune's, to rounding), else one after another (and so does a resumed screen
            whose starts were checkpointed one by one).
        **tune_options: :func:`suspjax.tuning.tune`'s ``key``, ``vehicle``, ``out_dir``,
            ``checkpoint_every``, ``resume``, ``stop_after``.

    Returns:
        ``(result, record, histories)``: the kept start's
        :class:`~suspjax.tuning.TuneResult`, the screen's record (screen.json: window,
        winner, training simulations, each start's ranked and last cost, null where not
        finite) and ``{"<label>.<start>": history}``; ``(None, None, None)`` where
        ``stop_after`` interrupted a start.
    """
    from suspjax.tuning import make_stepper, tune, tune_stacked

    # Every start runs all its steps (no plateau stop): the ranked window is then the same
    # last steps, on the same roads, for every start, and a start that begins far worse
    # (the narrowed ones, up to 31 on front_axle) is not ranked before it has come down.
    spec = spec._replace(patience=spec.steps)
    shared = "widths" in tunable.free
    stacked = None
    out_dir = tune_options.get("out_dir")
    # a screen checkpointed start by start (by suspjax before its starts were stacked, or
    # an item without a stacked loss) resumes start by start: nothing it ran is lost
    by_start = (
        tune_options.get("resume")
        and out_dir is not None
        and any((out_dir / f"{label}.{start.label}.ckpt").exists() for start in starts)
    )
    if shared and build_stacked_loss is not None and spec.name != "lbfgs" and not by_start:
        stacked = build_stacked_loss(tunable)
    if stacked is not None:
        results = tune_stacked(
            tunable,
            [start.raw for start in starts],
            stacked,
            sample_roads,
            spec,
            labels=[f"{label}.{start.label}" for start in starts],
            label=f"{label}.starts",
            **tune_options,
        )
        if results[0].stopped == "stop_after":
            return None, None, None
        return _ranked(starts, results, rank_over, batch, spec, label)
    loss = build_loss(tunable) if shared else None
    stepper = make_stepper(loss, spec, sample_roads, compiler_options="auto") if shared else None
    results = []
    for start in starts:
        start_tunable = tunable._replace(raw=start.raw)
        result = tune(
            start_tunable,
            loss if shared else build_loss(start_tunable),
            sample_roads,
            spec,
            label=f"{label}.{start.label}",
            stepper=stepper,
            **tune_options,
        )
        if result.stopped == "stop_after":
            return None, None, None
        results.append(result)
    return _ranked(starts, results, rank_over, batch, spec, label)


def _ranked(starts, results, rank_over: int, batch: int, spec, label: str):
    """:func:`tune_starts`'s ``(result, record, histories)`` from every start's result."""
    costs, window = window_costs([r.history for r in results], rank_over)
    best = int(np.argmin(costs))
    # one closed-loop run of the batch per evaluation (L-BFGS's line search makes several)
    evaluations = sum(row.get("evaluations", 1) for r in results for row in r.history)
    finite = lambda x: float(x) if np.isfinite(x) else None  # noqa: E731  (JSON: null)
    record = {
        "steps": spec.steps,
        "rank_over": rank_over,
        "window": [window.start, window.stop],
        "winner": starts[best].label,
        "simulations": int(evaluations) * batch,
        "starts": [
            {
                "label": start.label,
                "narrowed": list(start.narrowed),
                "window_cost": finite(cost),
                "final_cost": finite(r.history[-1]["cost"]) if r.history else None,
                "steps": len(r.history),
                "stopped": r.stopped,
            }
            for start, r, cost in zip(starts, results, costs, strict=True)
        ],
    }
    histories = {f"{label}.{s.label}": r.history for s, r in zip(starts, results, strict=True)}
    return results[best], record, histories


__all__ = [
    "Start",
    "StartError",
    "fuzzy_params_of",
    "narrowed_starts",
    "tune_starts",
    "window_costs",
]
