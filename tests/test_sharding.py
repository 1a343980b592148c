"""suspjax.sharding: the batch axis split over devices gives results identical to one device.

Several host CPU devices need ``XLA_FLAGS=--xla_force_host_platform_device_count`` set before
JAX starts, so that check runs in a subprocess; the in-process tests use what is there. The
subprocess also dumps every program XLA compiles (``--xla_dump_to``) and checks none has a
collective: the sharded runs need no communication, and a collective on host CPU devices can
stall (``rendezvous.cc: Termination timeout``), as dropping the padding on the devices did.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np

from suspjax import fast, sharding
from suspjax.controllers.skyhook import SkyhookParams
from suspjax.cost import TERMS, CostReferences, CostSpec, CostWeights
from suspjax.models import quarter_car

SCRIPT = textwrap.dedent(
    """
    import dataclasses
    import json
    import pathlib
    import sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    from suspjax import fast, sharding
    from suspjax.controllers import fuzzy
    from suspjax.controllers.skyhook import SkyhookParams
    from suspjax.cost import CostReferences, CostSpec, CostWeights
    from suspjax.models import front_axle, quarter_car

    vehicle = front_axle().default_params()
    roads = 0.02 * jax.random.normal(jax.random.PRNGKey(0), (10, 201, 2))  # 10: pads to 12
    gains = jnp.linspace(60.0, 140.0, 10)

    def run(roads, gains):
        # one parameter set per road (a sweep over the output gain)
        n = roads.shape[0]
        params = jax.tree_util.tree_map(
            lambda x: jnp.broadcast_to(x, (n,) + x.shape), fuzzy.thesis_params()
        )
        params = dataclasses.replace(params, output_gain=gains)
        return fast.simulate(fast.front_axle(), vehicle, fast.fuzzy_controller(), params,
                             roads, 1e-3, batch_params=True).metrics

    one = sharding.sharded(run, mesh=sharding.batch_mesh(jax.devices()[:1]), n_batched=2)
    every = sharding.sharded(run, n_batched=2)
    a = sharding.to_host(one(roads, gains))
    b = sharding.to_host(every(roads, gains))
    c = jax.device_get(jax.jit(run)(roads, gains))

    # a sweep of 3 roads x 2 gains: 6 (road, set) pairs, padded to 8
    spec = CostSpec(CostWeights(), CostReferences(0.5, 0.05, 0.01), skip=0.02)
    sweeps = [
        fast.sweep(fast.quarter_car(), quarter_car().default_params(), fast.skyhook(),
                   SkyhookParams(jnp.asarray([500.0, 2500.0])),
                   0.01 * jax.random.normal(jax.random.PRNGKey(1), (3, 101, 1)), 1e-3, spec,
                   mesh=mesh)
        for mesh in (sharding.batch_mesh(jax.devices()[:1]), None)
    ]

    # one device's array laid out on all four (attempt 107: through a numpy view of its
    # buffer, which the CPU client takes in place). Each device holds its slice, or the
    # whole; the slices share the source's buffer; donating the source is refused (the view
    # holds it), and donating a laid-out array (which JAX then deletes) writes into none of
    # the others; a weak scalar stays weak and typed PRNG keys (no numpy form) are laid out
    # as before. Copies, not views, are kept for the checks, so no view of a laid-out array
    # is alive when it is donated (a view could make the CPU client refuse the donation).
    mesh = sharding.batch_mesh()
    width = 1024  # slices of 3 x 4 KiB: large enough that the client aliases, not copies
    source = jnp.arange(12 * width, dtype=jnp.float32).reshape(12, width) + 1.0
    expected = np.array(source, copy=True)
    laid = sharding.put_batch(source, mesh)
    whole = sharding.put_replicated(source, mesh)
    shares = sorted(s.data.unsafe_buffer_pointer() - source.unsafe_buffer_pointer()
                    for s in laid.addressable_shards)
    slices = {s.device: np.array(s.data, copy=True) for s in laid.addressable_shards}
    batch_ok = all(
        np.array_equal(slices[d], expected[3 * i : 3 * i + 3]) for i, d in enumerate(mesh.devices)
    )
    replicated_ok = len(whole.addressable_shards) == 4 and all(
        np.array_equal(np.array(s.data, copy=True), expected) for s in whole.addressable_shards
    )
    donate = jax.jit(lambda a: a * 0.0 - 5.0, donate_argnums=0)
    jax.block_until_ready(donate(source))
    refused = not source.is_deleted()
    jax.block_until_ready(donate(laid))
    intact = bool(np.array_equal(np.array(source, copy=True), expected)
                  and np.array_equal(np.array(whole, copy=True), expected))
    jax.block_until_ready(donate(whole))
    intact = intact and bool(np.array_equal(np.array(source, copy=True), expected))
    keys = jax.random.split(jax.random.key(0), 12)
    laid_keys = sharding.put_batch(keys, mesh)
    layout = {
        "batch": bool(batch_ok),
        "replicated": bool(replicated_ok),
        "shares_buffer": shares == [i * 3 * width * 4 for i in range(4)],
        "source_donation_refused": refused,
        "others_intact_after_donations": intact,
        "scalar_weak": bool(sharding.put_replicated(jnp.asarray(2.0), mesh).weak_type),
        "keys": bool(np.array_equal(jax.random.key_data(laid_keys), jax.random.key_data(keys)))
        and len(laid_keys.addressable_shards) == 4,
    }

    # a gradient over a sharded batch, with no collective: each device returns its slice's
    # mean cost and gradient (a leading axis of one), the host averages them (equal slices;
    # benchmarks/gradient_scaling.py --devices). 12 roads: 3 per device, no padding.
    qc = quarter_car().default_params()
    grad_roads = 0.01 * jax.random.normal(jax.random.PRNGKey(2), (12, 101, 1))

    def mean_cost(damping, roads):
        result = fast.simulate(fast.quarter_car(), qc, fast.skyhook(), SkyhookParams(damping),
                               roads, 1e-3, metrics=False, cost=spec)
        return jnp.mean(result.cost["total"])

    per_device = sharding.sharded(lambda r, c: jax.tree_util.tree_map(
        lambda x: x[None], jax.value_and_grad(mean_cost)(c, r)))
    value, grad = sharding.to_host(per_device(grad_roads, jnp.asarray(1500.0)))
    want_value, want_grad = jax.value_and_grad(mean_cost)(jnp.asarray(1500.0), grad_roads)
    # each device's entry is its own slice's (mesh order: jax.devices()), and their mean the
    # whole batch's
    per_slice = [
        jax.value_and_grad(mean_cost)(jnp.asarray(1500.0), grad_roads[3 * i : 3 * i + 3])
        for i in range(4)
    ]
    sharded_gradient = bool(
        value.shape == (4,) and np.isfinite(want_grad) and float(want_grad) != 0.0
        and np.allclose(value, [v for v, _ in per_slice], rtol=1e-12, atol=0)
        and np.allclose(grad, [g for _, g in per_slice], rtol=1e-12, atol=0)
        and np.allclose(value.mean(), want_value, rtol=1e-12, atol=0)
        and np.allclose(grad.mean(), want_grad, rtol=1e-12, atol=0)
    )

    ops = ("all-reduce", "all-gather", "collective-permute", "all-to-all", "reduce-scatter")
    with_collectives, on_every_device = [], 0
    for path in sorted(pathlib.Path(sys.argv[1]).glob("*after_optimizations.txt")):
        text = path.read_text()
        on_every_device += "num_partitions=4" in text
        if any(f" {op}(" in text or f" {op}-start(" in text for op in ops):
            with_collectives.append(path.name)
    print(json.dumps({
        "devices": len(jax.devices()),
        "platform": jax.devices()[0].platform,
        "identical_to_one_device": all(np.array_equal(a[k], b[k]) for k in a),
        "identical_to_plain_jit": all(np.array_equal(c[k], b[k]) for k in a),
        "n": int(b["rms_body_acc_left"].shape[0]),
        "sweep_identical_to_one_device": bool(
            np.array_equal(sweeps[0].cost, sweeps[1].cost)
            and np.array_equal(sweeps[0].diverged, sweeps[1].diverged)
        ),
        "sharded_programs_seen": on_every_device > 0,
        "programs_with_collectives": with_collectives,
        "layout": layout,
        "sharded_gradient_equals_one_device": sharded_gradient,
    }))
    """
)


def test_four_host_devices_give_identical_results_and_compile_no_collective(tmp_path):
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "")
        + " --xla_force_host_platform_device_count=4"
        + f" --xla_dump_to={tmp_path} --xla_dump_hlo_as_text --xla_dump_hlo_pass_re=^$"
    ).strip()
    env["JAX_PLATFORMS"] = "cpu"
    # Bit-identity is a property of the programs XLA optimises by default: at LLVM's level 0
    # (JAX_DISABLE_MOST_OPTIMIZATIONS=1) some metrics of the sharded run differ from one
    # device's by one rounding (docs/PERFORMANCE.md, attempt 113).
    env["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "0"
    # Every program compiled, none loaded from the suite's cache: JAX leaves the dump flags
    # out of a cache entry's key, and a loaded program writes no dump to check.
    env["JAX_ENABLE_COMPILATION_CACHE"] = "false"
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report == {
        "devices": 4,
        "platform": "cpu",
        "identical_to_one_device": True,
        "identical_to_plain_jit": True,
        "n": 10,
        "sweep_identical_to_one_device": True,
        "sharded_programs_seen": True,
        "programs_with_collectives": [],
        "layout": {
            "batch": True,
            "replicated": True,
            "shares_buffer": True,
            "source_donation_refused": True,
            "others_intact_after_donations": True,
            "scalar_weak": True,
            "keys": True,
        },
        "sharded_gradient_equals_one_device": True,
    }


def test_sharded_on_the_devices_at_hand_pads_and_matches_jit():
    """Whatever devices this process has (one here): padding a batch that does not divide,
    shared arguments replicated, results equal to a plain jit."""
    vehicle = quarter_car().default_params()
    mesh = sharding.batch_mesh()
    n = 2 * mesh.devices.size + 1

    def run(roads, params):
        return fast.simulate(fast.quarter_car(), vehicle, fast.skyhook(), params, roads, 1e-3)

    roads = 0.01 * jax.random.normal(jax.random.PRNGKey(1), (n, 101, 1))
    params = SkyhookParams(jnp.asarray(1500.0))
    got = sharding.sharded_batch(lambda r, p: run(r, p).metrics, (roads,), (params,), mesh=mesh)
    want = jax.jit(lambda r, p: run(r, p).metrics)(roads, params)
    assert sharding.padded_size(n, mesh) % mesh.devices.size == 0
    for name in want:
        np.testing.assert_array_equal(np.asarray(got[name]), np.asarray(want[name]))
        assert got[name].shape == (n,)


def test_batch_arguments_must_share_a_leading_size():
    f = sharding.sharded(lambda a, b: a + b, n_batched=2)
    try:
        f(jnp.zeros((3,)), jnp.zeros((4,)))
    except ValueError as err:
        assert "leading size" in str(err)
    else:
        raise AssertionError("mismatched batch sizes were accepted")


def test_sweep_roads_by_params_by_weightings():
    """A 3-road × 2-set × 2-weighting sweep equals separate runs; the cost is the weighted
    sum of the unit-weight terms."""
    vehicle = quarter_car().default_params()
    roads = 0.01 * jax.random.normal(jax.random.PRNGKey(2), (3, 101, 1))
    gains = jnp.asarray([500.0, 2500.0])
    spec = CostSpec(CostWeights(), CostReferences(0.5, 0.05, 0.01), skip=0.02)
    weightings = (CostWeights(), CostWeights(ride=2.0, handling=0.0))
    out = fast.sweep(
        fast.quarter_car(),
        vehicle,
        fast.skyhook(),
        SkyhookParams(gains),
        roads,
        1e-3,
        spec,
        weightings,
    )
    assert out.cost.shape == (3, 2, 2)
    assert set(out.terms) == set(TERMS)
    run = jax.jit(
        lambda g: fast.simulate(
            fast.quarter_car(),
            vehicle,
            fast.skyhook(),
            SkyhookParams(g),
            roads,
            1e-3,
            cost=spec._replace(weights=weightings[1]),
        )
    )
    for p in range(2):
        alone = run(gains[p])
        np.testing.assert_allclose(out.cost[:, p, 1], alone.cost["total"], rtol=1e-12)
        np.testing.assert_allclose(
            out.metrics["rms_body_acc"][:, p], alone.metrics["rms_body_acc"], rtol=1e-12
        )
