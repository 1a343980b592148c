"""suspjax.threefry: jax.random's split, fold_in and uniform, bit for bit, without the rolled
hash loop that JAX emits on CPU (the road samplers and the tuning step draw through it)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from suspjax import threefry
from suspjax.tune_setup import road_sampler
from suspjax.tuning import make_step

KEYS = {
    "PRNGKey(0)": jax.random.PRNGKey(0),
    "PRNGKey(12345)": jax.random.PRNGKey(12345),
    "key(7)": jax.random.key(7),
    "folded": jax.random.fold_in(jax.random.PRNGKey(3), 2**30),
}


def _data(key):
    key = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    return np.asarray(key)


def _bits(x):
    return np.asarray(x, np.float32).view(np.uint32)


def _hashes_itself(f, *args) -> bool:
    """Whether ``f(*args)`` lowers without JAX's threefry2x32 (i.e. drew through the module)."""
    return "threefry2x32" not in jax.jit(f).lower(*args).as_text()


@pytest.mark.parametrize("name", list(KEYS))
def test_draws_equal_jax_random_bit_for_bit(name):
    key = KEYS[name]
    assert threefry.supported(key)
    for num in (2, 3, 16, (2, 3)):
        got, want = threefry.split(key, num), jax.random.split(key, num)
        assert got.dtype == want.dtype and got.shape == want.shape
        np.testing.assert_array_equal(_data(got), _data(want))
        assert _hashes_itself(lambda k, num=num: threefry.split(k, num), key)
    for data in (0, 1, 5, 2**31 - 1, 2**31 + 3, 2**32 - 1, jnp.asarray(-1, jnp.int32)):
        got, want = threefry.fold_in(key, data), jax.random.fold_in(key, data)
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(_data(got), _data(want))
    assert _hashes_itself(threefry.fold_in, key, jnp.asarray(7, jnp.int32))
    for shape in ((256,), (3, 5), (1,), (), 4):
        got, want = threefry.uniform(key, shape), jax.random.uniform(key, shape, jnp.float32)
        assert got.dtype == want.dtype == jnp.float32 and got.shape == want.shape
        np.testing.assert_array_equal(_bits(got), _bits(want))
    assert _hashes_itself(lambda k: threefry.uniform(k, (256,)), key)


@pytest.mark.parametrize("typed", [False, True])
def test_draws_equal_jax_random_under_jit_and_vmap(typed):
    keys = jax.random.split(jax.random.key(5) if typed else jax.random.PRNGKey(5), 4)

    def chain(random, k, i):
        a, b = random.split(random.fold_in(k, i))
        return random.uniform(a, (10,), jnp.float32), random.uniform(b, (3,), jnp.float32)

    ours = jax.vmap(lambda k, i: chain(threefry, k, i))
    got = jax.jit(ours)(keys, jnp.arange(4))
    want = jax.jit(jax.vmap(lambda k, i: chain(jax.random, k, i)))(keys, jnp.arange(4))
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(_bits(g), _bits(w))
    assert _hashes_itself(ours, keys, jnp.arange(4))


def test_other_keys_and_arguments_are_left_to_jax_random():
    rbg = jax.random.key(1, impl="rbg")
    assert not threefry.supported(rbg)
    np.testing.assert_array_equal(_data(threefry.split(rbg, 3)), _data(jax.random.split(rbg, 3)))
    np.testing.assert_array_equal(
        _bits(threefry.uniform(rbg, (4,))), _bits(jax.random.uniform(rbg, (4,), jnp.float32))
    )
    key = jax.random.PRNGKey(2)
    got = threefry.uniform(key, (6,), jnp.float64)  # the suite runs with x64 on
    assert got.dtype == jnp.float64
    np.testing.assert_array_equal(got, jax.random.uniform(key, (6,), jnp.float64))
    # what jax.random refuses, it refuses here too, in its own words
    batch = jax.random.split(jax.random.key(0), 2)
    assert not threefry.supported(batch) and not threefry.supported(None)
    with pytest.raises(ValueError, match="single key"):
        threefry.split(batch, 2)
    with pytest.raises(TypeError, match="scalar"):
        threefry.fold_in(key, jnp.arange(3))
    with pytest.raises(OverflowError):
        threefry.fold_in(key, -1)
    with pytest.raises(Exception) as ours:
        threefry.split(key, -1)
    with pytest.raises(Exception) as theirs:
        jax.random.split(key, -1)
    assert type(ours.value) is type(theirs.value)
    # a raw key where jax.random would refuse it
    jax.config.update("jax_legacy_prng_key", "error")
    try:
        assert not threefry.supported(key)
        with pytest.raises(ValueError, match="[Ll]egacy"):
            threefry.split(key)
    finally:
        jax.config.update("jax_legacy_prng_key", "allow")


def test_the_samplers_and_the_tuning_step_hold_no_rolled_hash():
    """What the module is for: the fast sampler's program (and the per-road one's, for four
    wheels) and the tuning step around it draw without JAX's threefry2x32 primitive, whose
    CPU lowering is a loop."""
    options = dict(road_class="C", speed=20.0, n_wheels=2, tracks="correlated", correlation=0.5)
    key = jax.random.PRNGKey(0)
    for n_wheels in (2, 4):
        opts = dict(options, n_wheels=n_wheels)
        if n_wheels == 4:
            opts["rear_delay"] = 0.13
        sample = road_sampler(0.2, 1e-3, 3, opts, jnp.float32)
        assert _hashes_itself(sample, key)

    def loss(raw, roads):
        return jnp.mean(roads**2) * raw["gain"] ** 2, {}

    optimiser = optax.adam(0.1)
    raw = {"gain": jnp.asarray(1.0, jnp.float32)}
    step = make_step(loss, optimiser, sample)
    text = step.lower(raw, optimiser.init(raw), key, jnp.asarray(0, jnp.int32)).as_text()
    assert "threefry2x32" not in text
    # the check would see the hash: jax.random's own draws lower to a function of that name
    assert not _hashes_itself(lambda k: jax.random.uniform(k, (4,), jnp.float32), key)
