"""Shard a batch axis over every device: large sweeps on one host, a multi-GPU node or many hosts.

A sweep (roads × parameter sets × cost weightings) is one batch axis, and batch entries are
independent, so the batch splits over devices with no communication: a 1-D device mesh
(:func:`batch_mesh`), the leading axis of each batched argument laid out with
``NamedSharding(mesh, PartitionSpec("batch"))``, the rest replicated, and one ``jax.jit`` with
those in/out shardings around ``jax.shard_map`` (:func:`sharded`): each device runs the
function on its own slice, in parallel; the results come back as one global array,
identical to a one-device run (per road, the same arithmetic on the same numbers) as XLA
compiles by default (with ``JAX_DISABLE_MOST_OPTIMIZATIONS=1``, LLVM at level 0, a slice's
program may round differently from the whole batch's).

Nothing here assumes a platform: the mesh is built from ``jax.devices()`` (every device of
every process), so the same code runs on host CPUs (``jax.config.update("jax_num_cpu_devices",
N)`` before the first computation, or ``XLA_FLAGS=--xla_force_host_platform_device_count=N``:
one device per core), a multi-GPU node, or several hosts after ``jax.distributed.initialize()``.
On one 2-core CPU, two host devices (the XLA flag) ran the 1 024-road forward 1.2-1.6x as fast
as one device on XLA's default two-thread pool in alternated runs, though that keeps both cores
busy too (docs/PERFORMANCE.md, run 27).
An array held on one CPU device is laid out on the others from a numpy view of its buffer, not
copied device to device (attempt 107).

With several processes each must call with the
same full (deterministic) batch — roads drawn from the same keys — and
:func:`put_batch` hands each process's devices their slices
(``jax.make_array_from_callback``); a global array already laid out (a previous sharded
call's output) passes through uncopied; :func:`to_host` gathers results everywhere, in one
program per call. tests/test_distributed.py runs two CPU processes (gloo collectives) and
checks their results bit for bit against one process.

A batch that does not divide by the number of devices is padded (by repeating its last
entry) and the padding is dropped from the results on the host: slicing the padded global
array on the devices (``y[:n]``) cannot leave it evenly split, so XLA compiles that slice as a
program with an all-reduce or all-gather across the devices — communication the sweep never
needs. It was the only collective in the sharded benchmark's programs, where an XLA CPU
collective once timed out (``rendezvous.cc: Termination timeout``, one device thread never
arrived; the B = 1 row pads 1 road to 2). The programs compiled here have no collective
(tested; with several processes, :func:`to_host`'s gather is one, by design).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

BATCH_AXIS = "batch"


def batch_mesh(devices: Sequence[Any] | None = None, *, axis: str = BATCH_AXIS) -> Mesh:
    """A 1-D mesh over ``devices`` (default: every device of every process)."""
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("batch_mesh needs at least one device")
    return Mesh(np.asarray(devices, dtype=object), (axis,))


def batch_sharding(mesh: Mesh, *, axis: str = BATCH_AXIS) -> NamedSharding:
    """Leading axis split over ``mesh``'s devices, the other axes whole on each."""
    return NamedSharding(mesh, PartitionSpec(axis))


def replicated(mesh: Mesh) -> NamedSharding:
    """The whole array on every device of ``mesh``."""
    return NamedSharding(mesh, PartitionSpec())


def padded_size(n: int, mesh: Mesh) -> int:
    """``n`` rounded up to a multiple of the mesh's device count."""
    d = mesh.devices.size
    return -(-n // d) * d


def _pad_leading(x, size: int):
    x = jnp.asarray(x) if not isinstance(x, np.ndarray) else x
    extra = size - x.shape[0]
    if extra == 0:
        return x
    if _spans_processes(x):  # padded on the host: on the devices it would be a gather anyway
        x = to_host(x)
    lib = np if isinstance(x, np.ndarray) else jnp
    tail = lib.repeat(x[-1:], extra, axis=0)
    return lib.concatenate([x, tail], axis=0)


def _spans_processes(x) -> bool:
    """Whether ``x`` is a jax.Array with pieces on other processes' devices."""
    return isinstance(x, jax.Array) and not x.is_fully_addressable


def put_batch(tree, mesh: Mesh, *, axis: str = BATCH_AXIS):
    """Lay out every leaf of ``tree`` (same leading size, already a multiple of the device
    count) with its leading axis split over ``mesh``.

    Works with several processes: every process passes the same full array and each of
    its devices receives its own slice.
    """
    return _put(tree, batch_sharding(mesh, axis=axis))


def put_replicated(tree, mesh: Mesh):
    """Lay out every leaf of ``tree`` whole on every device of ``mesh``."""
    return _put(tree, replicated(mesh))


def _put(tree, sharding):
    """Every leaf laid out by ``sharding``; with several processes each builds its own
    devices' pieces from the (identical) full host array."""

    def put(x):
        if isinstance(x, jax.Array) and x.sharding.is_equivalent_to(sharding, x.ndim):
            return x  # already there (a previous sharded call's output): no copy
        if _host_to_host(x, sharding):
            # One CPU device's array to several: jax.device_put copies it device to device
            # (78 MiB in 87 ms: run 27's copy_s), but from a numpy view of the same buffer the CPU
            # client takes each device's slice in place when it is aligned (< 1 ms):
            # docs/PERFORMANCE.md, attempt 107. np.asarray waits for x to be computed. On
            # an accelerator it would copy to the host and back, so only CPU to CPU.
            return jax.device_put(np.asarray(x), sharding)
        if jax.process_count() == 1 or not isinstance(x, (jax.Array, np.ndarray, np.generic)):
            # a Python scalar keeps its weak type (as one process would): device_put
            # lays it out on every process's devices
            return jax.device_put(x, sharding)
        if _spans_processes(x):
            return jax.device_put(x, sharding)  # re-laid out on the devices
        if getattr(x, "weak_type", False) and x.ndim == 0:
            # jnp.asarray(2.0) is weakly typed; through numpy it would become strong
            return jax.device_put(x.item(), sharding)
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    return jax.tree_util.tree_map(put, tree)


def _host_to_host(x, sharding) -> bool:
    """Whether this is one process, ``x`` a (strongly typed, numpy-typed) array held whole on
    one of its CPU devices and ``sharding`` lays it out on CPU devices only. (Several processes take
    the host route of :func:`_put` anyway.)"""
    if jax.process_count() != 1:
        return False
    if not isinstance(x, jax.Array) or getattr(x, "weak_type", False):
        return False
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.extended):
        return False  # typed PRNG keys have no numpy form
    if len(x.devices()) != 1:
        return False
    return all(d.platform == "cpu" for d in (*x.devices(), *sharding.device_set))


def to_host(tree):
    """Every leaf as a numpy array holding the whole (global) value, on every process.

    One process: each device's slice is copied to the host (no compiled program, no
    collective). Several processes: the arrays split over other processes' devices are
    gathered by one compiled program (an all-gather per array, one call for the whole
    tree, not one per leaf); numpy leaves (already whole) pass through.
    """
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    groups: dict = {}  # one program per device assignment (jit needs one)
    for i, x in enumerate(leaves):
        if _spans_processes(x):
            groups.setdefault(x.sharding._device_assignment, []).append(i)
    for devices, spread in groups.items():
        whole = jax.jit(
            _identity, out_shardings=tuple(_replicated_like(leaves[i], devices) for i in spread)
        )(*(leaves[i] for i in spread))
        for i, x in zip(spread, whole, strict=True):
            leaves[i] = x
    return jax.tree_util.tree_unflatten(treedef, [np.asarray(x) for x in leaves])


def _identity(*xs):
    return xs


def _replicated_like(x, devices):
    """The whole of ``x`` on every device of ``devices`` (its sharding's, in order)."""
    if isinstance(x.sharding, NamedSharding):
        return NamedSharding(x.sharding.mesh, PartitionSpec(), memory_kind=x.sharding.memory_kind)
    return NamedSharding(Mesh(np.asarray(devices, dtype=object), ("all",)), PartitionSpec())


def sharded(
    fn: Callable,
    *,
    mesh: Mesh | None = None,
    n_batched: int = 1,
    axis: str = BATCH_AXIS,
) -> Callable:
    """``fn`` jitted with its batch axis split over ``mesh`` (default: :func:`batch_mesh`).

    ``fn(*batched, *shared)``: the first ``n_batched`` positional arguments are pytrees whose
    leaves share one leading batch axis (split over the devices), the others are replicated.
    Every output leaf must have that leading batch axis (per-road metrics, costs ...); a
    scalar summary (a batch mean) belongs outside, on the host (:func:`to_host` first: a
    reduction over the split axis on the devices is an all-reduce). A mean's gradient can
    be taken so too: ``fn`` returns its slice's mean and gradient with a leading axis of
    one (one entry per device) and the host averages the entries; that needs a batch that
    divides over the devices (equal slices, no padding: a padded batch would count its last
    entry again, and the host's drop of the padding would not apply to per-device entries;
    tests/test_sharding.py, docs/PERFORMANCE.md's Scale section). The returned callable
    pads the batch to a multiple of the device count and runs; its results are global arrays
    split over the devices when the batch divides, else numpy arrays with the padding dropped
    on the host (module docstring: why not on the devices). Compiled once per shape.
    """
    mesh = batch_mesh() if mesh is None else mesh
    batch_spec = batch_sharding(mesh, axis=axis)
    jitted_cache: dict = {}

    def call(*args):
        if len(args) < n_batched:
            raise ValueError(f"expected at least {n_batched} batched arguments, got {len(args)}")
        batched, shared = args[:n_batched], args[n_batched:]
        sizes = {np.shape(x)[0] for x in jax.tree_util.tree_leaves(batched)}
        if len(sizes) != 1:
            raise ValueError(f"batched arguments must share one leading size, got {sorted(sizes)}")
        (n,) = sizes
        size = padded_size(n, mesh)
        batched = jax.tree_util.tree_map(lambda x: _pad_leading(x, size), batched)
        key = (jax.tree_util.tree_structure(batched), jax.tree_util.tree_structure(shared))
        if key not in jitted_cache:
            in_shardings = tuple(
                jax.tree_util.tree_map(lambda _: batch_spec, b) for b in batched
            ) + tuple(jax.tree_util.tree_map(lambda _: replicated(mesh), s) for s in shared)
            specs = tuple(
                jax.tree_util.tree_map(lambda _: PartitionSpec(axis), b) for b in batched
            ) + tuple(jax.tree_util.tree_map(lambda _: PartitionSpec(), s) for s in shared)
            # shard_map: each device runs fn on its own slice (the batch entries are
            # independent), so nothing inside fn is partitioned or communicated.
            local = jax.shard_map(
                fn, mesh=mesh, in_specs=specs, out_specs=PartitionSpec(axis), check_vma=False
            )
            jitted_cache[key] = jax.jit(local, in_shardings=in_shardings, out_shardings=batch_spec)
        out = jitted_cache[key](*put_batch(batched, mesh, axis=axis), *put_replicated(shared, mesh))
        if size == n:
            return out
        # Not out[:n] on the devices: that slice compiles to an all-reduce / all-gather.
        return jax.tree_util.tree_map(lambda y: y[:n], to_host(out))

    return call


def sharded_batch(fn: Callable, batch_args: tuple, shared_args: tuple = (), *, mesh=None):
    """One call of ``fn(*batch_args, *shared_args)`` with the batch split over the devices.

    A convenience over :func:`sharded` (which keeps the compiled function for reuse).
    """
    return sharded(fn, mesh=mesh, n_batched=len(batch_args))(*batch_args, *shared_args)


__all__ = [
    "BATCH_AXIS",
    "batch_mesh",
    "batch_sharding",
    "padded_size",
    "put_batch",
    "put_replicated",
    "replicated",
    "sharded",
    "sharded_batch",
    "to_host",
]
