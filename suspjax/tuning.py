"""The gradient tuner: optax loop, resampled training roads, checkpoints, resume, plateau stop.

One jitted step: sample a batch of training roads from ``fold_in(key, step)`` (so a
resumed run sees exactly the roads an uninterrupted one would), simulate the closed
loop over the batch (vmapped, ``jax.checkpoint`` per time step to keep reverse-mode
memory small), take ``value_and_grad`` of the mean cost, and apply the optax update.
A non-finite gradient skips the update (the parameters are never poisoned) and is
reported in the history. Checkpoints and ``history.csv`` are written atomically.
"""

from __future__ import annotations

import csv
import io
import pickle
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from suspjax import threefry
from suspjax.cost import CostSpec, batch_cost
from suspjax.io import write_atomic
from suspjax.parameterise import Tunable, split
from suspjax.rollout import simulate_batch
from suspjax.runtime import fast_compile_options

HISTORY_FIELDS = (
    "step",
    "cost",
    "ride",
    "handling",
    "travel",
    "effort",
    "travel_penalty",
    "force_penalty",
    "grad_norm",
    "skipped",
    "smoothed_cost",
    "wall_time",
)


class OptimiserSpec(NamedTuple):
    """Optimiser settings (from the config's ``tuning`` section)."""

    name: str = "adam"
    learning_rate: float = 0.05
    schedule: str = "constant"  # constant | cosine | exponential
    clip_norm: float = 1.0
    steps: int = 150
    patience: int = 40
    min_delta: float = 1e-3
    smoothing: float = 0.9


def make_optimiser(spec: OptimiserSpec) -> optax.GradientTransformation:
    """``optax.chain(clip_by_global_norm, <optimiser>(schedule))``."""
    if spec.schedule == "constant":
        lr = spec.learning_rate
    elif spec.schedule == "cosine":
        lr = optax.cosine_decay_schedule(spec.learning_rate, max(spec.steps, 1), alpha=0.05)
    elif spec.schedule == "exponential":
        lr = optax.exponential_decay(spec.learning_rate, max(spec.steps, 1), 0.1)
    else:
        raise ValueError(f"schedule {spec.schedule!r} is not one of constant, cosine, exponential")
    base = {"adam": optax.adam, "sgd": optax.sgd, "adamw": optax.adamw, "lion": optax.lion}[
        spec.name
    ](lr)
    return optax.chain(optax.clip_by_global_norm(spec.clip_norm), base)


class TuneResult(NamedTuple):
    """``raw``: the tuned unconstrained point; ``vehicle``/``params``: what it maps to;
    ``history``: one dict per step; ``stopped``: why the loop ended."""

    raw: dict
    vehicle: Any
    params: Any
    history: list[dict]
    stopped: str


def make_loss(model, controller, tunable: Tunable, vehicle, dt: float, cost: CostSpec) -> Callable:
    """``loss(free_raw, roads) -> (cost, terms)`` for a batch of roads (fixed part held)."""
    _, fixed = split(tunable.raw, tunable.free)
    static = model.static_tire_load(vehicle)

    def loss(free_raw, roads):
        vehicle_, params = tunable.to_params({**fixed, **free_raw}, vehicle)
        result = simulate_batch(model, vehicle_, controller, params, roads, dt, checkpoint=True)
        total, terms = batch_cost(result.outputs, static, dt, cost)
        # A diverged road makes the cost infinite, so the tuner skips that step even where
        # the (meaningless) cost and gradient happen to be finite.
        total = jnp.where(jnp.any(result.diverged), jnp.inf, total)
        return total, terms

    return loss


def make_step(
    loss: Callable,
    optimiser: optax.GradientTransformation,
    sample_roads: Callable,
    *,
    compiler_options: dict | str | None = None,
) -> Callable:
    """The jitted update ``(free_raw, opt_state, key, step) -> (free_raw, opt_state, info)``.

    Args:
        loss: from :func:`make_loss` (or :func:`suspjax.fast.make_loss`).
        optimiser: the optax transformation.
        sample_roads: ``key -> roads`` of the training batch (jit-able).
        compiler_options: XLA options for compiling the step: ``None`` (default) XLA's
            (or ``XLA_FLAGS``'s); ``"auto"`` those of
            :func:`suspjax.runtime.fast_compile_options` (on CPU a compile ≈ 1.3× faster for
            a step up to ≈ 4 % slower: the step is compiled once and run ≈ 150 times; what
            :func:`tune` asks for); or a dict as ``jax.jit``'s ``compiler_options``. Only a
            top-level caller may ask for options: ``jax.jit`` refuses them on a jit nested
            in another (a step called inside a user's jitted function needs ``None``).
    """
    if compiler_options == "auto":
        compiler_options = fast_compile_options()
    elif compiler_options is not None and not isinstance(compiler_options, dict):
        raise ValueError(
            f"compiler_options={compiler_options!r}: allowed are 'auto', None or a dict"
        )

    def step(free_raw, opt_state, key, index):
        roads = sample_roads(threefry.fold_in(key, index))
        (value, terms), grads = jax.value_and_grad(loss, has_aux=True)(free_raw, roads)
        grad_norm = optax.tree_utils.tree_norm(grads)
        finite = jnp.isfinite(grad_norm) & jnp.isfinite(value)
        grads = jax.tree_util.tree_map(lambda g: jnp.where(finite, g, 0.0), grads)
        updates, new_state = optimiser.update(grads, opt_state, free_raw)
        new_raw = optax.apply_updates(free_raw, updates)
        # A non-finite gradient leaves parameters and optimiser state untouched.
        keep = lambda new, old: jnp.where(finite, new, old)  # noqa: E731
        new_raw = jax.tree_util.tree_map(keep, new_raw, free_raw)
        new_state = jax.tree_util.tree_map(keep, new_state, opt_state)
        return (
            new_raw,
            new_state,
            {"cost": value, **terms, "grad_norm": grad_norm, "skipped": ~finite},
        )

    if compiler_options:
        return jax.jit(step, compiler_options=compiler_options)
    return jax.jit(step)


def _to_numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def _history_csv(history: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=HISTORY_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in history:
        writer.writerow({k: row[k] for k in HISTORY_FIELDS})
    return buffer.getvalue()


class _Progress:
    def __init__(self, label: str, total: int, stream=sys.stderr):
        self.label, self.total, self.stream = label, total, stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.start = time.perf_counter()

    def update(self, step: int, cost: float, best: float):
        done = step + 1
        elapsed = time.perf_counter() - self.start
        width = 24
        filled = int(width * done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        line = (
            f"{self.label:<16} [{bar}] {done:>4}/{self.total} cost {cost:.4f} "
            f"best {best:.4f} {elapsed:6.1f}s"
        )
        if self.tty:
            self.stream.write("\r" + line)
            self.stream.flush()
        elif done == 1 or done % 10 == 0 or done == self.total:
            self.stream.write(line + "\n")

    def close(self):
        if self.tty:
            self.stream.write("\n")


def tune(
    tunable: Tunable,
    loss: Callable,
    sample_roads: Callable,
    optimiser_spec: OptimiserSpec,
    *,
    key: jax.Array,
    vehicle: Any,
    out_dir: Path | None = None,
    label: str = "tune",
    checkpoint_every: int = 10,
    resume: bool = False,
    stop_after: int | None = None,
    compiler_options: dict | str | None = "auto",
) -> TuneResult:
    """Run the optimiser loop (see the module docstring).

    Args:
        tunable: the parameterisation (its ``free`` names are optimised).
        loss: from :func:`make_loss`.
        sample_roads: ``key -> roads`` of the training batch (jit-able).
        optimiser_spec: optimiser, schedule, clipping, steps and plateau settings.
        key: PRNG key of the training roads.
        vehicle: the vehicle parameters the tunable maps from.
        out_dir: where ``<label>.ckpt`` and ``<label>_history.csv`` go (None: nowhere).
        checkpoint_every: steps between checkpoints.
        resume: continue from ``<label>.ckpt`` if it exists.
        stop_after: stop (as if interrupted) after this many steps of this call, for tests.
        compiler_options: how the step is compiled (:func:`make_step`; here ``"auto"``:
            the loop calls the step at top level).
    """
    free_raw, fixed = split(tunable.raw, tunable.free)
    finished = None
    optimiser = make_optimiser(optimiser_spec)
    opt_state = optimiser.init(free_raw)
    history: list[dict] = []
    start = 0
    saved: dict = {}
    ckpt = out_dir / f"{label}.ckpt" if out_dir is not None else None
    if resume and ckpt is not None and ckpt.exists():
        saved = pickle.loads(ckpt.read_bytes())
        free_raw = jax.tree_util.tree_map(jnp.asarray, saved["free_raw"])
        opt_state = jax.tree_util.tree_map(jnp.asarray, saved["opt_state"])
        history, start = saved["history"], saved["step"]
        finished = saved.get("stopped")
    else:
        finished = None
    step_fn = make_step(loss, optimiser, sample_roads, compiler_options=compiler_options)
    # The best smoothed cost that counted as an improvement (not the history's minimum:
    # on a slow decline they differ, and the plateau test must resume where it was).
    best = saved.get("best", min((h["smoothed_cost"] for h in history), default=np.inf))
    since_best = 0 if not history else history[-1].get("since_best", 0)
    smoothed = history[-1]["smoothed_cost"] if history else None
    progress = _Progress(label, optimiser_spec.steps)
    stopped = "steps"
    t0 = time.perf_counter() - (history[-1]["wall_time"] if history else 0.0)

    # The last finished step as ONE tuple, replaced by a single assignment: a Ctrl-C can
    # land between any two statements, and the checkpoint it writes must not mix the
    # parameters of step k with the history of step k - 1 (a resume would redo step k).
    committed = (free_raw, opt_state, len(history), best, since_best, smoothed)

    def save(done: str | None = None):
        if ckpt is None:
            return
        raw_, opt_, n_done, best_, _, _ = committed
        payload = {
            "free_raw": _to_numpy(raw_),
            "opt_state": _to_numpy(opt_),
            "history": history[:n_done],
            "step": n_done,
            "stopped": done,
            "best": best_,
        }
        write_atomic(ckpt, pickle.dumps(payload))
        write_atomic(out_dir / f"{label}_history.csv", _history_csv(history[:n_done]))

    first = optimiser_spec.steps if finished else start
    stopped = finished or stopped
    try:
        for index in range(first, optimiser_spec.steps):
            if stop_after is not None and index - start >= stop_after:
                stopped = "stop_after"
                break
            new_raw, new_state, info = step_fn(free_raw, opt_state, key, index)
            info = {k: float(v) for k, v in info.items()}
            cost = info["cost"]
            a = optimiser_spec.smoothing
            new_smoothed = (
                cost
                if smoothed is None or not np.isfinite(smoothed)
                else (a * smoothed + (1 - a) * cost if np.isfinite(cost) else smoothed)
            )
            if new_smoothed < best * (1 - optimiser_spec.min_delta):
                new_best, new_since = new_smoothed, 0
            else:
                new_best, new_since = best, since_best + 1
            row = {
                "step": index,
                **info,
                "smoothed_cost": new_smoothed,
                "wall_time": time.perf_counter() - t0,
                "since_best": new_since,
            }
            if info["skipped"]:
                print(
                    f"\n{label}: step {index}: non-finite gradient, update skipped", file=sys.stderr
                )
            history.append(row)
            committed = (new_raw, new_state, len(history), new_best, new_since, new_smoothed)
            free_raw, opt_state, _, best, since_best, smoothed = committed
            progress.update(index, cost, best)
            if (index + 1) % checkpoint_every == 0:
                save()
            if since_best >= optimiser_spec.patience:
                stopped = "plateau"
                save(stopped)
                break
        else:
            if not finished:
                save("steps")
    except KeyboardInterrupt:
        save()
        progress.close()
        raise
    progress.close()
    if stopped == "stop_after":
        save()
    raw = {**fixed, **free_raw}
    vehicle_out, params = tunable.to_params(raw, vehicle)
    return TuneResult(raw, vehicle_out, params, history, stopped)
