"""Reverse mode of the batched time loop as one custom VJP (``checkpoint="adjoint"``).

The forward pass runs the plain primal step and stores each step's carry (the state before
the step) and the step's ``extra`` outputs, less the carry entries the step's re-run does
not need (``LoopPlan.unsaved``: the Wk filters' state, whose outputs are the extras, attempt
75); the backward pass is one explicit reverse loop that re-runs each step
(``step_bwd``, the same function, possibly fenced differently) under ``jax.vjp`` and adds
the step's parameter cotangents to its own carry. The same arithmetic as a custom VJP per
step inside ``lax.scan`` (what ``checkpoint="adjoint"`` was until attempt 74), but JAX no
longer linearises, partially evaluates and transposes the scan: the step is traced twice
(primal, and its VJP) instead of four times, and what is stored is written in place into
one ``(n_steps, ...)`` buffer per stored leaf and read back at each step's index, where
the scan's residuals were copied chunk by chunk into and out of the outer loop's
(docs/PERFORMANCE.md, attempt 74). As with any custom VJP, forward mode (``jax.jvp``) does
not go through it.

The loop is the two-level one of :func:`suspjax.fast.core.simulate`: chunks of ``k_len``
steps, each summing its accumulators from the identity and combined into the totals once
per chunk (two-level summation in float32), then ``rest`` steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

#: Positions of the Wk filters' state and of the accumulators in the loop's carry
#: ``(state, controller state, held command, Wk state, accumulators, first_bad)``.
WK, ACC = 3, 4


@dataclass(frozen=True)
class LoopPlan:
    """The static shape of the time loop: ``n_chunks`` chunks of ``k_len`` steps, then
    ``rest`` steps; ``identity(zero)`` / ``combine(a, b)`` the accumulators' (zero: a
    ``(batch,)`` array of ``dtype``); ``unsaved``: carry entries the forward does not store
    (the backward's re-run of a step gets zeros for them, and the step's saved extra
    outputs, see :func:`time_loop`)."""

    k_len: int
    n_chunks: int
    rest: int
    unroll: int
    batch: int
    dtype: Any
    identity: Any
    combine: Any
    unsaved: tuple[int, ...] = ()


def segments(roads, start, length):
    """The per-step inputs ``(r0, r_half, r1, k)`` of steps ``start .. start + length - 1``,
    time-major (``(length, n_corners, B)``) from roads ``(B, 2 n_steps + 1, n_corners)``."""
    seg = jax.lax.dynamic_slice_in_dim(roads, 2 * start, 2 * length + 1, axis=1)
    seg = jnp.moveaxis(seg, 0, -1)
    ks = start + jnp.arange(length, dtype=jnp.int32)
    return seg[0:-1:2], seg[1::2], seg[2::2], ks


def _stackable(values):
    return (
        isinstance(values, tuple)
        and len(values) > 1
        and all(v.shape == values[0].shape and v.dtype == values[0].dtype for v in values)
    )


def _save(carry, extra, unsaved):
    """What the forward stores of one step: the carry less its ``unsaved`` entries, and the
    step's ``extra`` outputs. The plant state (the carry's first entry) as one stacked array:
    one store per step instead of one per state variable (attempt 55). (Stores that the
    backward never reads, e.g. the additive accumulators', XLA removes.)"""
    parts = list(carry)
    if _stackable(parts[0]):
        parts[0] = jnp.stack(parts[0])
    for i in unsaved:
        parts[i] = None
    return tuple(parts), extra


def _unsave(saved, like, unsaved):
    """``(carry, extra)`` from :func:`_save`'s output; zeros for the unsaved entries."""
    parts, extra = saved
    parts = list(parts)
    if _stackable(like[0]):
        parts[0] = tuple(parts[0])
    for i in unsaved:  # zeros: constants, which XLA folds into the re-run
        parts[i] = jax.tree_util.tree_map(jnp.zeros_like, like[i])
    return tuple(parts), extra


def _extra_like(fn, consts, carry, roads):
    """The shapes of a step's extra outputs."""
    xs0 = jax.tree_util.tree_map(lambda x: x[0], segments(roads, 0, 1))
    return jax.eval_shape(fn, carry, xs0, *consts)[2]


def _inexact(x) -> bool:
    return jnp.issubdtype(jnp.result_type(x), jnp.inexact)


def _zero_ct(x):
    """The zero cotangent of ``x``: zeros, or float0 for an integer array."""
    if _inexact(x):
        return jnp.zeros(jnp.shape(x), jnp.result_type(x))
    return np.zeros(jnp.shape(x), jax.dtypes.float0)


def _floats(tree):
    """The inexact leaves of a cotangent tree (what a loop can carry)."""
    return [x for x in jax.tree_util.tree_leaves(tree) if _inexact(x)]


def _full(floats, like):
    """A cotangent tree shaped as ``like`` from its inexact leaves (float0 for the rest)."""
    leaves, treedef = jax.tree_util.tree_flatten(like)
    it = iter(floats)
    out = [next(it) if _inexact(x) else _zero_ct(x) for x in leaves]
    return jax.tree_util.tree_unflatten(treedef, out)


def _chunk(fn, consts, plan, roads, carry, buf, start, length):
    """``length`` steps from ``start``, the accumulators summed from the identity and
    combined into the totals at the end. With ``buf`` (one ``(n_steps, ...)`` array per
    leaf of :func:`_save`'s output): what is stored of each step (its carry less the
    unsaved entries, its extra outputs) written into it at the step's index, and the
    totals and partial sums that were combined returned."""
    zero = jnp.zeros((plan.batch,), plan.dtype)
    inner0 = carry[:ACC] + (plan.identity(zero),) + carry[ACC + 1 :]

    def body(state, x):
        c, b = state
        new, ys, extra = fn(c, x, *consts)
        if b is not None:
            k = x[3]
            b = jax.tree_util.tree_map(
                lambda a, v: jax.lax.dynamic_update_index_in_dim(a, v, k, 0),
                b,
                _save(c, extra, plan.unsaved),
            )
        return (new, b), ys

    (final, buf), ys = jax.lax.scan(
        body, (inner0, buf), segments(roads, start, length), unroll=plan.unroll
    )
    new = final[:ACC] + (plan.combine(carry[ACC], final[ACC]),) + final[ACC + 1 :]
    return new, buf, ys, (carry[ACC], final[ACC])


def _loop(fn, consts, plan, roads, carry, save):
    buf = None
    if save:
        # Written in place step by step (no per-chunk copies of the saved carries) and
        # read back by the backward loop at each step's index.
        n_steps = plan.n_chunks * plan.k_len + plan.rest
        saved = jax.eval_shape(
            partial(_save, unsaved=plan.unsaved), carry, _extra_like(fn, consts, carry, roads)
        )
        buf = jax.tree_util.tree_map(lambda v: jnp.zeros((n_steps,) + v.shape, v.dtype), saved)

    def chunk_body(state, index):
        c, b = state
        c, b, ys, combined = _chunk(fn, consts, plan, roads, c, b, index * plan.k_len, plan.k_len)
        return (c, b), (ys, combined)

    (carry, buf), (ys, combined) = jax.lax.scan(
        chunk_body, (carry, buf), jnp.arange(plan.n_chunks, dtype=jnp.int32)
    )
    ys_rest = combined_rest = None
    if plan.rest:
        start = plan.n_chunks * plan.k_len
        carry, buf, ys_rest, combined_rest = _chunk(
            fn, consts, plan, roads, carry, buf, start, plan.rest
        )
    return carry, (ys, ys_rest), (buf, combined, combined_rest)


#: At most this many per-road parameter cotangents share one stacked accumulator in the
#: backward loop (attempt 81): XLA:CPU fuses the stack with its producers up to 8 of them
#: (1 024 roads: backward body 319 -> 301-304 kernels for runs of 3-8), not at 11 or more
#: (321 kernels, a separate concatenate). 5: one input's centres, or its widths.
STACKED_COTANGENTS = 5


def _stacking_runs(leaves, batch):
    """Indices of ``leaves`` in runs: consecutive per-road leaves (shape ``(batch,)``, one
    dtype), at most :data:`STACKED_COTANGENTS` per run, each other leaf a run of its own."""
    runs = []
    for i, x in enumerate(leaves):
        per_road = jnp.shape(x) == (batch,)
        if runs and per_road:
            last = leaves[runs[-1][0]]
            if (
                jnp.shape(last) == (batch,)
                and jnp.result_type(last) == jnp.result_type(x)
                and len(runs[-1]) < STACKED_COTANGENTS
            ):
                runs[-1].append(i)
                continue
        runs.append([i])
    return runs


def _stacked(leaves, runs):
    """One value per run: the run's leaves as one stacked ``(n, batch)`` array, so that one
    kernel per run adds a step's cotangents to its accumulator (docs/PERFORMANCE.md,
    attempt 81); a run of one leaf, the leaf."""
    return [jnp.stack([leaves[i] for i in run]) if len(run) > 1 else leaves[run[0]] for run in runs]


def _unstack(acc, runs):
    out = [None] * sum(len(run) for run in runs)
    for a, run in zip(acc, runs, strict=True):
        for pos, i in enumerate(run):
            out[i] = a[pos] if len(run) > 1 else a
    return out


@partial(jax.custom_vjp, nondiff_argnums=(0, 1, 2))
def time_loop(fn, fn_bwd, plan, consts, consts_bwd, carry, roads):
    """The time loop: ``(final carry, (ys of the chunks (n_chunks, k_len, ...), ys of the
    rest steps or None))``. ``fn(carry, xs, *consts) -> (carry, ys, extra)`` is one step,
    ``extra`` what the backward needs of it besides the carry (stored per step);
    ``fn_bwd(carry, xs, extra, *consts_bwd) -> (carry, ys)`` the same function as the
    backward pass re-runs it, with zeros for the carry's ``plan.unsaved`` entries (its
    cotangents are the parameters'; ``consts`` get zeros)."""
    carry, ys, _ = _loop(fn, consts, plan, roads, carry, save=False)
    return carry, ys


def _time_loop_fwd(fn, fn_bwd, plan, consts, consts_bwd, carry, roads):
    final, ys, res = _loop(fn, consts, plan, roads, carry, save=True)
    return (final, ys), (consts, consts_bwd, carry, roads, res)


def _time_loop_bwd(fn, fn_bwd, plan, residuals, ct):
    consts, consts_bwd, carry0, roads, (buf, combined, combined_rest) = residuals
    ct_final, (ct_ys, ct_ys_rest) = ct
    n_steps = plan.n_chunks * plan.k_len + plan.rest

    def step_vjp(carry_k, xs_k, extra_k, ct_out):
        _, vjp = jax.vjp(lambda c, x, k: fn_bwd(c, x, extra_k, *k), carry_k, xs_k, consts_bwd)
        return vjp(ct_out)

    def chunk_bwd(ct_carry, ct_k, combined_chunk, start, length, ct_ys_chunk):
        """The chunk's cotangents, last step first: the combine's, then each step's."""
        _, combine_vjp = jax.vjp(plan.combine, *combined_chunk)
        ct_full = _full(ct_carry, carry0)
        ct_totals, ct_part = combine_vjp(ct_full[ACC])
        inner_ct = _floats(ct_full[:ACC] + (ct_part,) + ct_full[ACC + 1 :])

        def body(acc, x):
            ct_c, ct_kk = acc
            xs_k, ct_y = x
            saved = jax.tree_util.tree_map(
                lambda a: jax.lax.dynamic_index_in_dim(a, xs_k[3], 0, keepdims=False), buf
            )
            like, extra_k = _unsave(saved, carry0, plan.unsaved)
            ct_prev, ct_x, ct_p = step_vjp(like, xs_k, extra_k, (_full(ct_c, carry0), ct_y))
            ct_kk = [a + b for a, b in zip(ct_kk, _stacked(_floats(ct_p), runs), strict=True)]
            return (_floats(ct_prev), ct_kk), _floats(ct_x[:3])

        (ct_c, ct_k), ct_xs = jax.lax.scan(
            body,
            (inner_ct, ct_k),
            (segments(roads, start, length), ct_ys_chunk),
            reverse=True,
            unroll=plan.unroll,
        )
        ct_first = _full(ct_c, carry0)
        # the chunk started from the accumulators' identity: their cotangent goes to the
        # totals that the combine received
        ct_first = ct_first[:ACC] + (ct_totals,) + ct_first[ACC + 1 :]
        return _floats(ct_first), ct_k, ct_xs

    ct_carry = _floats(ct_final)
    runs = _stacking_runs(_floats(consts_bwd), plan.batch)
    ct_k = [jnp.zeros_like(x) for x in _stacked(_floats(consts_bwd), runs)]
    ct_r_rest = None
    if plan.rest:
        start = plan.n_chunks * plan.k_len
        ct_carry, ct_k, ct_r_rest = chunk_bwd(
            ct_carry, ct_k, combined_rest, start, plan.rest, ct_ys_rest
        )

    def outer(acc, x):
        ct_c, ct_kk = acc
        index, combined_chunk, ct_ys_chunk = x
        ct_c, ct_kk, ct_xs = chunk_bwd(
            ct_c, ct_kk, combined_chunk, index * plan.k_len, plan.k_len, ct_ys_chunk
        )
        return (ct_c, ct_kk), ct_xs

    (ct_carry, ct_k), ct_r = jax.lax.scan(
        outer,
        (ct_carry, ct_k),
        (jnp.arange(plan.n_chunks, dtype=jnp.int32), combined, ct_ys),
        reverse=True,
    )
    # (n_chunks, k_len, n_corners, B) per road sample -> the roads' (B, 2 n + 1, n_corners)
    ct_roads = jnp.zeros(roads.shape, roads.dtype)
    for j, ct_j in enumerate(ct_r):
        ct_j = ct_j.reshape((plan.n_chunks * plan.k_len,) + ct_j.shape[2:])
        if plan.rest:
            ct_j = jnp.concatenate([ct_j, ct_r_rest[j]])
        ct_roads = ct_roads.at[:, j : j + 2 * n_steps : 2, :].add(jnp.moveaxis(ct_j, -1, 0))
    ct_k = _unstack(ct_k, runs)
    return (
        jax.tree_util.tree_map(_zero_ct, consts),
        _full(ct_k, consts_bwd),
        _full(ct_carry, carry0),
        ct_roads,
    )


time_loop.defvjp(_time_loop_fwd, _time_loop_bwd)
