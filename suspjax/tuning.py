"""The gradient tuner: optax loop, training roads, checkpoints, resume, plateau stop.

One jitted step: sample a batch of training roads from ``fold_in(key, step)`` (so a
resumed run sees exactly the roads an uninterrupted one would), simulate the closed
loop over the batch (vmapped, ``jax.checkpoint`` per time step to keep reverse-mode
memory small), take ``value_and_grad`` of the mean cost, and apply the optax update.
A non-finite gradient skips the update (the parameters are never poisoned) and is
reported in the history. Checkpoints and ``history.csv`` are written atomically.

``lbfgs`` (:func:`make_lbfgs_step`) is the exception to the fresh roads: L-BFGS builds its
curvature estimate from gradient differences and its zoom line search compares costs, both
of which assume one objective, so it minimises the cost on one fixed batch
(``fold_in(key, warmup_steps)``: a sample-average approximation, after any adam warm-up
steps, :func:`make_stepper`) and each step costs one value-and-gradient evaluation per
line-search trial (the ``evaluations`` column).
"""

from __future__ import annotations

import csv
import functools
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
from suspjax.cost import TERMS, CostSpec, batch_cost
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
    "evaluations",
    "smoothed_cost",
    "wall_time",
)


#: The optimisers of :class:`OptimiserSpec` (``lbfgs``: on one fixed batch of roads).
OPTIMISERS = ("adam", "adamw", "sgd", "lion", "lbfgs")


class OptimiserSpec(NamedTuple):
    """Optimiser settings (from the config's ``tuning`` section).

    ``smoothing`` is the plateau test's exponential smoothing of the step costs (None: 0.9
    for the optimisers on fresh roads, whose step costs are noisy; 0 for ``lbfgs``, whose
    cost on its fixed batch is exact). ``memory_size``: L-BFGS's curvature pairs.
    ``warmup_steps`` (``lbfgs`` only): that many adam steps on fresh roads first, at
    ``learning_rate`` (constant) with ``clip_norm``; L-BFGS's own steps use neither (its
    line search sets each step's length) and no ``schedule``.
    """

    name: str = "adam"
    learning_rate: float = 0.05
    schedule: str = "constant"  # constant | cosine | exponential
    clip_norm: float = 1.0
    steps: int = 150
    patience: int = 40
    min_delta: float = 1e-3
    smoothing: float | None = None
    memory_size: int = 10
    warmup_steps: int = 0

    @property
    def plateau_smoothing(self) -> float:
        if self.smoothing is not None:
            return self.smoothing
        return 0.0 if self.name == "lbfgs" else 0.9


def _check_positive(name: str, value, schedule_allowed: bool = False) -> None:
    """Refuse, by name, a setting that optax would only fail on inside a trace (None, a
    string) or turn into NaN or frozen steps (0, negative, NaN). A scalar array passes;
    ``schedule_allowed``: so does an optax schedule (a callable of the step)."""
    if schedule_allowed and callable(value):
        return
    try:  # (a string or a bool would convert: neither is a rate)
        number = None if isinstance(value, str | bytes | bool | np.bool_) else float(value)
    except (TypeError, ValueError):
        number = None
    finite_needed = name == "learning_rate"
    if number is None or not number > 0 or (finite_needed and not np.isfinite(number)):
        allowed = "a finite number > 0" if finite_needed else "a number > 0"
        raise ValueError(f"{name}={value!r}: allowed is {allowed}")


def make_optimiser(spec: OptimiserSpec) -> optax.GradientTransformation:
    """``optax.chain(clip_by_global_norm, <optimiser>(schedule))``; for ``lbfgs``,
    ``optax.lbfgs`` (zoom line search, ``spec.memory_size`` pairs) alone."""
    if spec.name not in OPTIMISERS:
        raise ValueError(f"optimiser {spec.name!r} is not one of {', '.join(OPTIMISERS)}")
    if spec.warmup_steps and spec.name != "lbfgs":
        raise ValueError(f"warmup_steps={spec.warmup_steps}: only lbfgs has a warm-up; use 0")
    _check_positive("learning_rate", spec.learning_rate, schedule_allowed=True)
    _check_positive("clip_norm", spec.clip_norm)  # (inf: no clipping)
    if spec.name == "lbfgs":
        if spec.schedule != "constant":
            raise ValueError(
                f"schedule {spec.schedule!r}: lbfgs takes none (its line search sets each "
                "step's length); use 'constant'"
            )
        return optax.lbfgs(memory_size=spec.memory_size)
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


def _jit_step(step: Callable, compiler_options: dict | str | None) -> Callable:
    if compiler_options == "auto":
        compiler_options = fast_compile_options()
    elif compiler_options is not None and not isinstance(compiler_options, dict):
        raise ValueError(
            f"compiler_options={compiler_options!r}: allowed are 'auto', None or a dict"
        )
    if compiler_options:
        return jax.jit(step, compiler_options=compiler_options)
    return jax.jit(step)


def init_state(optimiser: optax.GradientTransformation, free_raw) -> Any:
    """``optimiser.init(free_raw)`` with every leaf strongly typed: ``optax.lbfgs``'s holds
    weak-typed scalars, the step's outputs do not, and a step fed both would compile twice."""
    state = optimiser.init(free_raw)
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), state)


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

    def step(free_raw, opt_state, key, index):
        roads = sample_roads(threefry.fold_in(key, index))
        (value, terms), grads = jax.value_and_grad(loss, has_aux=True)(free_raw, roads)
        new_raw, new_state, grad_norm, finite = _guarded_update(
            optimiser, grads, value, opt_state, free_raw
        )
        info = {"cost": value, **terms, "grad_norm": grad_norm, "skipped": ~finite}
        return new_raw, new_state, {**info, "evaluations": jnp.ones((), jnp.int32)}

    return _jit_step(step, compiler_options)


def _guarded_update(optimiser, grads, value, opt_state, free_raw):
    """``optimiser``'s update of one point: ``(new_raw, new_state, grad_norm, finite)``. A
    non-finite cost or gradient leaves parameters and optimiser state untouched."""
    grad_norm = optax.tree_utils.tree_norm(grads)
    finite = jnp.isfinite(grad_norm) & jnp.isfinite(value)
    grads = jax.tree_util.tree_map(lambda g: jnp.where(finite, g, 0.0), grads)
    updates, new_state = optimiser.update(grads, opt_state, free_raw)
    new_raw = optax.apply_updates(free_raw, updates)
    keep = lambda new, old: jnp.where(finite, new, old)  # noqa: E731
    new_raw = jax.tree_util.tree_map(keep, new_raw, free_raw)
    new_state = jax.tree_util.tree_map(keep, new_state, opt_state)
    return new_raw, new_state, grad_norm, finite


def make_stacked_step(
    loss: Callable,
    optimiser: optax.GradientTransformation,
    sample_roads: Callable,
    *,
    compiler_options: dict | str | None = None,
) -> Callable:
    """:func:`make_step` for ``S`` points at once, on the same roads: the jitted update
    ``(free_stacked, opt_state, key, step) -> (free_stacked, opt_state, info)``, every leaf
    with a leading axis of ``S`` points and each ``info`` value ``(S,)``.

    ``loss`` is ``(free_stacked, roads) -> (costs (S,), terms {term: (S,)})``
    (:func:`suspjax.fast.make_stacked_loss`). One draw of the roads and one gradient serve
    every point (the gradient of the sum of the costs: point ``s``'s gradient is its own
    cost's); the optimiser's update is vmapped over the points, so each has its own state
    and its own clip by global norm, and a point with a non-finite cost or gradient skips
    its update alone. Point ``s`` follows :func:`make_step` from its own start, to
    rounding."""

    def step(free_stacked, opt_state, key, index):
        roads = sample_roads(threefry.fold_in(key, index))

        def total(free):
            costs, terms = loss(free, roads)
            return jnp.sum(costs), (costs, terms)

        (_, (values, terms)), grads = jax.value_and_grad(total, has_aux=True)(free_stacked)
        # make_step's update, point by point
        update = functools.partial(_guarded_update, optimiser)
        new_raw, new_state, grad_norm, finite = jax.vmap(update)(
            grads, values, opt_state, free_stacked
        )
        info = {"cost": values, **terms, "grad_norm": grad_norm, "skipped": ~finite}
        return new_raw, new_state, {**info, "evaluations": jnp.ones_like(values, jnp.int32)}

    return _jit_step(step, compiler_options)


def make_lbfgs_step(
    loss: Callable,
    optimiser: optax.GradientTransformation,
    sample_roads: Callable,
    *,
    roads_index: int = 0,
    compiler_options: dict | str | None = None,
) -> Callable:
    """:func:`make_step` for ``optax.lbfgs`` (same signature and outputs): every step
    minimises the cost on one fixed batch, ``sample_roads(fold_in(key, roads_index))``
    (``index`` does not choose the roads), and reuses the value and gradient the previous step's
    line search ended with (``optax.value_and_grad_from_state``; only the first step
    evaluates them anew). A non-finite cost or gradient at the step's start runs no line
    search, and a line search that ends on a non-finite point is not taken: either way the
    parameters and state stay as they were (``skipped``), and since the batch is fixed the
    next step would do the same again, so :func:`tune` stops there (``"non_finite"``).

    ``info["evaluations"]``: the value-and-gradient evaluations of the closed loop over the
    batch this step ran (the line search's trials, plus the fresh start's). The cost terms
    are NaN: the line search keeps the total cost only, and a forward pass for them would
    cost a simulation of the batch per step.
    """

    def step(free_raw, opt_state, key, index):
        del index  # one objective: the roads never change
        roads = sample_roads(threefry.fold_in(key, roads_index))

        def like_raw(p):
            # optax's line search works in the default float type (float64 where x64 is
            # on): its trial points go back to the parameters' own dtype, as the loss wants
            return jax.tree_util.tree_map(lambda x, ref: x.astype(ref.dtype), p, free_raw)

        def value_fn(p):
            return loss(like_raw(p), roads)[0]

        fresh = ~jnp.isfinite(optax.tree.get(opt_state, "value"))
        value, grads = optax.value_and_grad_from_state(value_fn)(free_raw, state=opt_state)
        grad_norm = optax.tree_utils.tree_norm(grads)
        finite = jnp.isfinite(grad_norm) & jnp.isfinite(value)

        def update(operands):
            raw, state, g = operands
            updates, new_state = optimiser.update(
                g, state, raw, value=value, grad=g, value_fn=value_fn
            )
            new_state = jax.tree_util.tree_map(
                lambda new, old: new.astype(old.dtype), new_state, state
            )
            return like_raw(optax.apply_updates(raw, updates)), new_state

        def hold(operands):
            return operands[:2]

        # A non-finite start runs no line search (its 20 trials would all be NaN)...
        new_raw, new_state = jax.lax.cond(finite, update, hold, (free_raw, opt_state, grads))
        # ... and a line search that ended on a non-finite point (optax's safe step takes
        # its last trial when none decreased enough) is not taken either.
        accepted = finite & jnp.isfinite(optax.tree.get(new_state, "value"))
        keep = lambda new, old: jnp.where(accepted, new, old)  # noqa: E731
        trials = jnp.where(finite, optax.tree.get(new_state, "num_linesearch_steps"), 0)
        new_raw = jax.tree_util.tree_map(keep, new_raw, free_raw)
        new_state = jax.tree_util.tree_map(keep, new_state, opt_state)
        evaluations = trials + fresh
        terms = {name: jnp.full((), jnp.nan, jnp.result_type(value)) for name in TERMS}
        return (
            new_raw,
            new_state,
            {
                "cost": value,
                **terms,
                "grad_norm": grad_norm,
                "skipped": ~accepted,
                "evaluations": evaluations.astype(jnp.int32),
            },
        )

    return _jit_step(step, compiler_options)


class Stepper(NamedTuple):
    """What :func:`tune` runs: ``init(free_raw) -> state`` and ``step(free_raw, state, key,
    index) -> (free_raw, state, info)`` (``index`` a Python int where there is a warm-up)."""

    init: Callable
    step: Callable


def make_stepper(
    loss: Callable,
    spec: OptimiserSpec,
    sample_roads: Callable,
    *,
    compiler_options: dict | str | None = None,
) -> Stepper:
    """The step of ``spec``'s optimiser: :func:`make_step` over :func:`make_optimiser`, or
    :func:`make_lbfgs_step` for ``lbfgs``. With ``spec.warmup_steps`` = W the first W steps
    are adam's (:func:`make_step`: fresh roads from ``fold_in(key, index)``, constant
    ``learning_rate``, ``clip_norm``), the rest L-BFGS's on the fixed batch
    ``fold_in(key, W)`` (roads no warm-up step saw), started afresh from where the warm-up
    ended; the state holds both optimisers' (a tuple) and the step picks its phase by
    ``index``: two compiled steps."""
    optimiser = make_optimiser(spec)
    options = {"compiler_options": compiler_options}
    if spec.name != "lbfgs":
        step = make_step(loss, optimiser, sample_roads, **options)
        return Stepper(lambda raw: init_state(optimiser, raw), step)
    warmup = spec.warmup_steps
    lbfgs = make_lbfgs_step(loss, optimiser, sample_roads, roads_index=warmup, **options)
    if not warmup:
        return Stepper(lambda raw: init_state(optimiser, raw), lbfgs)
    adam = make_optimiser(spec._replace(name="adam", schedule="constant", warmup_steps=0))
    first = make_step(loss, adam, sample_roads, **options)

    def init(raw):
        # (L-BFGS's state is built at the seed: its first update keeps no curvature pair
        # and its first evaluation is fresh, so where it starts from does not matter)
        return (init_state(adam, raw), init_state(optimiser, raw))

    def step(free_raw, state, key, index):
        adam_state, lbfgs_state = state
        if index < warmup:
            free_raw, adam_state, info = first(free_raw, adam_state, key, index)
        else:
            free_raw, lbfgs_state, info = lbfgs(free_raw, lbfgs_state, key, index)
        return free_raw, (adam_state, lbfgs_state), info

    return Stepper(init, step)


def _to_numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def _history_csv(history: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=HISTORY_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in history:
        # (a checkpoint from before the evaluations column has none)
        writer.writerow({k: row.get(k, "") for k in HISTORY_FIELDS})
    return buffer.getvalue()


def _history_row(spec: OptimiserSpec, index: int, info: dict, smoothed, best, since_best, wall):
    """Step ``index``'s history row (``info``: the step's floats) and the plateau test's
    ``(row, best, since_best, smoothed)`` after it."""
    cost = info["cost"]
    a = spec.plateau_smoothing
    new_smoothed = (
        cost
        if smoothed is None or not np.isfinite(smoothed)
        else (a * smoothed + (1 - a) * cost if np.isfinite(cost) else smoothed)
    )
    if index < spec.warmup_steps:  # the plateau test starts with L-BFGS's first cost
        new_best, new_since = np.inf, 0
    elif new_smoothed < best * (1 - spec.min_delta):
        new_best, new_since = new_smoothed, 0
    else:
        new_best, new_since = best, since_best + 1
    row = {
        "step": index,
        **info,
        "smoothed_cost": new_smoothed,
        "wall_time": wall,
        "since_best": new_since,
    }
    return row, new_best, new_since, new_smoothed


def _read_checkpoint(ckpt: Path | None, resume: bool, key: str) -> dict:
    """The payload of ``ckpt`` with its parameters and optimiser state as JAX arrays, or
    ``{}`` where there is nothing to resume; ``key``: the histories' key it must have
    (:func:`_write_checkpoint`)."""
    if not (resume and ckpt is not None and ckpt.exists()):
        return {}
    saved = pickle.loads(ckpt.read_bytes())
    if key not in saved:
        raise ValueError(f"{ckpt}: not a checkpoint of this loop (no {key!r}); remove it")
    arrays = {k: jax.tree_util.tree_map(jnp.asarray, saved[k]) for k in ("free_raw", "opt_state")}
    return {**saved, **arrays}


def _write_checkpoint(
    out_dir: Path | None, ckpt_name: str, committed, done, histories: dict, key: str
) -> None:
    """``out_dir/ckpt_name``: ``committed``'s parameters, optimiser state and plateau test,
    and the histories to its step, under ``key``: ``"history"`` (one, :func:`tune`) or
    ``"histories"`` (a list, :func:`tune_stacked`); beside it each ``<name>_history.csv``.
    Both written atomically."""
    if out_dir is None:
        return
    raw, opt_state, n_done, best, _, _ = committed
    kept = {name: history[:n_done] for name, history in histories.items()}
    payload = {
        "free_raw": _to_numpy(raw),
        "opt_state": _to_numpy(opt_state),
        key: list(kept.values()) if key == "histories" else next(iter(kept.values())),
        "step": n_done,
        "stopped": done,
        "best": best,
    }
    write_atomic(out_dir / ckpt_name, pickle.dumps(payload))
    for name, history in kept.items():
        write_atomic(out_dir / f"{name}_history.csv", _history_csv(history))


def _run_steps(spec, first: int, start: int, stop_after, finished, do_step, save, progress) -> str:
    """The optimiser loop of :func:`tune` and :func:`tune_stacked`: ``do_step(index)`` for
    each step from ``first`` (it returns why the loop must stop, or ``None``), a checkpoint
    (``save(stopped)``) at a stop, at the end and on Ctrl-C; returns why the loop ended."""
    stopped = finished or "steps"
    try:
        for index in range(first, spec.steps):
            if stop_after is not None and index - start >= stop_after:
                stopped = "stop_after"
                break
            reason = do_step(index)
            if reason is not None:
                stopped = reason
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
    return stopped


class _Progress:
    def __init__(self, label: str, total: int, stream=None):
        # sys.stderr when the run starts, not at import: contextlib.redirect_stderr works
        stream = sys.stderr if stream is None else stream
        self.label, self.total, self.stream = label, total, stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.start = time.perf_counter()

    def update(self, step: int, cost: float, best: float):
        done = step + 1
        elapsed = time.perf_counter() - self.start
        width = 24
        filled = int(width * done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        shown = f"{best:.4f}" if np.isfinite(best) else "  –   "  # (none yet: a warm-up)
        line = (
            f"{self.label:<16} [{bar}] {done:>4}/{self.total} cost {cost:.4f} "
            f"best {shown} {elapsed:6.1f}s"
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
    stepper: Stepper | None = None,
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
        stepper: a :func:`make_stepper` of this ``loss``, ``sample_roads`` and
            ``optimiser_spec`` to run instead of building one (``compiler_options`` then
            unused): several starts of one tunable (:mod:`suspjax.screen`) share its
            compiled step. The loss holds the tunable's fixed part, so a start may differ
            from the tunable's raw point only in its free groups.
    """
    free_raw, fixed = split(tunable.raw, tunable.free)
    if stepper is None:
        stepper = make_stepper(
            loss, optimiser_spec, sample_roads, compiler_options=compiler_options
        )
    opt_state = stepper.init(free_raw)
    ckpt = out_dir / f"{label}.ckpt" if out_dir is not None else None
    saved = _read_checkpoint(ckpt, resume, "history")
    if saved:
        free_raw, opt_state = saved["free_raw"], saved["opt_state"]
    history: list[dict] = saved.get("history", [])
    start, finished = saved.get("step", 0), saved.get("stopped")
    step_fn = stepper.step
    warmup = optimiser_spec.warmup_steps  # (0 but for lbfgs: make_optimiser refuses it)
    # The best smoothed cost that counted as an improvement (not the history's minimum:
    # on a slow decline they differ, and the plateau test must resume where it was).
    best = saved.get("best", min((h["smoothed_cost"] for h in history), default=np.inf))
    since_best = 0 if not history else history[-1].get("since_best", 0)
    smoothed = history[-1]["smoothed_cost"] if history else None
    progress = _Progress(label, optimiser_spec.steps)
    t0 = time.perf_counter() - (history[-1]["wall_time"] if history else 0.0)

    # The last finished step as ONE tuple, replaced by a single assignment: a Ctrl-C can
    # land between any two statements, and the checkpoint it writes must not mix the
    # parameters of step k with the history of step k - 1 (a resume would redo step k).
    committed = (free_raw, opt_state, len(history), best, since_best, smoothed)

    def save(done: str | None = None):
        _write_checkpoint(out_dir, f"{label}.ckpt", committed, done, {label: history}, "history")

    def do_step(index):
        nonlocal committed, free_raw, opt_state, best, since_best, smoothed
        new_raw, new_state, info = step_fn(free_raw, opt_state, key, index)
        info = {k: float(v) for k, v in info.items()}
        row, new_best, new_since, new_smoothed = _history_row(
            optimiser_spec, index, info, smoothed, best, since_best, time.perf_counter() - t0
        )
        if info["skipped"]:
            print(f"\n{label}: step {index}: non-finite gradient, update skipped", file=sys.stderr)
        history.append(row)
        committed = (new_raw, new_state, len(history), new_best, new_since, new_smoothed)
        free_raw, opt_state, _, best, since_best, smoothed = committed
        progress.update(index, info["cost"], best)
        if (index + 1) % checkpoint_every == 0:
            save()
        if info["skipped"] and optimiser_spec.name == "lbfgs" and index >= warmup:
            return "non_finite"  # one fixed batch: the next step would skip again
        if since_best >= optimiser_spec.patience:
            return "plateau"
        return None

    first = optimiser_spec.steps if finished else start
    stopped = _run_steps(
        optimiser_spec, first, start, stop_after, finished, do_step, save, progress
    )
    raw = {**fixed, **free_raw}
    vehicle_out, params = tunable.to_params(raw, vehicle)
    return TuneResult(raw, vehicle_out, params, history, stopped)


def tune_stacked(
    tunable: Tunable,
    raws: list[dict],
    loss: Callable,
    sample_roads: Callable,
    optimiser_spec: OptimiserSpec,
    *,
    key: jax.Array,
    vehicle: Any,
    labels: list[str],
    out_dir: Path | None = None,
    label: str = "tune",
    checkpoint_every: int = 10,
    resume: bool = False,
    stop_after: int | None = None,
    compiler_options: dict | str | None = "auto",
) -> list[TuneResult]:
    """:func:`tune` from several raw points of one tunable at once, on one road stream: one
    compiled :func:`make_stacked_step`, so every step draws its roads once and runs one
    gradient over every point (a screen's starts, :mod:`suspjax.screen`).

    Point ``s``'s history and result are what :func:`tune` from ``raws[s]`` gives, to
    rounding. There is no plateau stop (every point runs all its steps, as a screen's
    starts do) and no ``lbfgs`` (its line search is a loop of its own per point).

    Args:
        tunable: the parameterisation; ``raws`` are raw points of it that differ from
            ``tunable.raw`` only in its free groups (the loss holds the fixed part).
        loss: ``(free_stacked, roads) -> (costs (S,), terms)``
            (:func:`suspjax.fast.make_stacked_loss` of ``tunable``).
        labels: one per point: its history CSV is ``<labels[s]>_history.csv`` in ``out_dir``.
        label: the checkpoint is ``<label>.ckpt`` (every point's state in one file) and the
            progress line's name (it shows the step's lowest cost and the lowest smoothed
            best over the points, which may be two points').
        Others: as :func:`tune`.

    Returns:
        One :class:`TuneResult` per point, each ``stopped`` ``"steps"``, or
        ``"stop_after"`` where ``stop_after`` interrupted the loop.
    """
    if optimiser_spec.name == "lbfgs":
        raise ValueError("tune_stacked: lbfgs is tuned one point at a time; use tune")
    if optimiser_spec.patience < optimiser_spec.steps:
        raise ValueError(
            f"tune_stacked: patience={optimiser_spec.patience} < steps="
            f"{optimiser_spec.steps}: stacked points run all their steps (no plateau stop)"
        )
    if len(labels) != len(raws) or not raws or len(set(labels)) != len(labels):
        raise ValueError(
            f"tune_stacked: {len(raws)} points and labels {labels!r}: give one distinct "
            "label per point"
        )
    optimiser = make_optimiser(optimiser_spec)
    step_fn = make_stacked_step(loss, optimiser, sample_roads, compiler_options=compiler_options)
    _, fixed = split(tunable.raw, tunable.free)
    frees = [split(raw, tunable.free)[0] for raw in raws]
    free = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *frees)
    opt_state = jax.vmap(lambda r: init_state(optimiser, r))(free)
    ckpt = out_dir / f"{label}.ckpt" if out_dir is not None else None
    saved = _read_checkpoint(ckpt, resume, "histories")
    if saved:
        if len(saved["histories"]) != len(raws):
            raise ValueError(
                f"{ckpt}: a checkpoint of {len(saved['histories'])} points, not {len(raws)}"
            )
        free, opt_state = saved["free_raw"], saved["opt_state"]
    histories: list[list[dict]] = saved.get("histories", [[] for _ in raws])
    start, finished = saved.get("step", 0), saved.get("stopped")
    bests = saved.get("best", [np.inf] * len(raws))
    since = [h[-1].get("since_best", 0) if h else 0 for h in histories]
    smoothed = [h[-1]["smoothed_cost"] if h else None for h in histories]
    progress = _Progress(label, optimiser_spec.steps)
    t0 = time.perf_counter() - (histories[0][-1]["wall_time"] if histories[0] else 0.0)
    # As in tune: the last finished step as one tuple, replaced by one assignment.
    committed = (free, opt_state, start, bests, since, smoothed)

    def save(done: str | None = None):
        named = dict(zip(labels, histories, strict=True))
        _write_checkpoint(out_dir, f"{label}.ckpt", committed, done, named, "histories")

    def do_step(index):
        nonlocal committed, free, opt_state, bests, since, smoothed
        new_free, new_state, info = step_fn(free, opt_state, key, index)
        info = {k: np.asarray(v, dtype=np.float64) for k, v in info.items()}
        wall = time.perf_counter() - t0
        rows = [
            _history_row(
                optimiser_spec,
                index,
                {k: float(v[s]) for k, v in info.items()},
                smoothed[s],
                bests[s],
                since[s],
                wall,
            )
            for s in range(len(raws))
        ]
        for history, (row, *_) in zip(histories, rows, strict=True):
            history.append(row)
        news = tuple([r[k] for r in rows] for k in (1, 2, 3))
        committed = (new_free, new_state, index + 1, *news)
        free, opt_state, _, bests, since, smoothed = committed
        for name, (row, *_) in zip(labels, rows, strict=True):
            if row["skipped"]:
                print(
                    f"\n{name}: step {index}: non-finite gradient, update skipped", file=sys.stderr
                )
        costs = info["cost"][np.isfinite(info["cost"])]
        progress.update(index, float(costs.min()) if costs.size else np.inf, min(bests))
        if (index + 1) % checkpoint_every == 0:
            save()
        return None  # no plateau stop

    first = optimiser_spec.steps if finished else start
    stopped = _run_steps(
        optimiser_spec, first, start, stop_after, finished, do_step, save, progress
    )
    results = []
    for s, history in enumerate(histories):
        raw = {**fixed, **jax.tree_util.tree_map(lambda x, s=s: x[s], free)}
        vehicle_out, params = tunable.to_params(raw, vehicle)
        results.append(TuneResult(raw, vehicle_out, params, history, stopped))
    return results
