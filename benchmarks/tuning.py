"""Time to tune the front-axle config's FLC to its plateau, and the held-out cost reached.

configs/front_axle.yaml, exactly as ``python -m suspjax.tune`` sets it up: cost references
from the seed passive suspension on a reference batch, the thesis FLC with every group
free, adam (0.05, cosine, clip 1), a fresh batch of 16 class-C training roads × 3 s per
step drawn from ``fold_in(key, step)`` (the same roads), early stop on a plateau (patience
40) or 150 steps. Rows:

* ``fast roads + fast loss`` — suspjax.fast.iso8608_batch and suspjax.fast.make_loss (what
  ``python -m suspjax.tune`` runs for this config, through ``suspjax.tune_setup``);
* ``fast roads + per-road loss`` — the per-road simulator's gradient;
* ``per-road roads + per-road loss`` — what ``python -m suspjax.tune`` ran before it used
  ``suspjax.tune_setup`` (the fast roads), timed over
  its first steps (``--quick``: 5, else 15) and extrapolated to the same step count
  (marked as such);
* ``lbfgs, N fixed roads`` (N = 4, 16) — the config with ``optimiser: {name: lbfgs,
  warmup_steps: 10, steps: 70, patience: 10}`` (10 adam steps on fresh roads, the config's
  learning rate, constant, then L-BFGS on one fixed batch: docs/TUNING.md) and
  ``train_roads.batch: N`` (the cost and its references the config's 16-road ones), the
  fast roads and loss. Its simulations are its evaluations × N (one per line-search
  trial), and its first step's time is adam's compile; L-BFGS's compile falls in the
  step after the warm-up (``first_lbfgs_step_s``).

Wall time includes compilation. The held-out cost is the config's ``iso_c_heldout`` scenario
(8 roads × 5 s, seed 101), scored by the same cost.

    python benchmarks/tuning.py [--quick] [--flag]
"""

from __future__ import annotations

import sys
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:], doc=__doc__, options={})

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import ROOT, machine, table, write_json  # noqa: E402

from suspjax import fast  # noqa: E402
from suspjax import roads as road_lib  # noqa: E402
from suspjax.build import build_all  # noqa: E402
from suspjax.config import ConfigError, load_config, read_yaml  # noqa: E402
from suspjax.parameterise import family_groups, make_tunable  # noqa: E402
from suspjax.tune_setup import make_tuning_loss, road_sampler, tuning_setup  # noqa: E402
from suspjax.tuning import OptimiserSpec, tune  # noqa: E402


def setup_config(seed_from: tuple[str, str] | None = None):
    """configs/front_axle.yaml set up by suspjax.tune_setup, as ``python -m suspjax.tune`` does.

    ``seed_from``: ``(file, entry)``, the FLC seed (the config's ``flc``, the thesis preset)
    loaded instead from ``entry`` of a params.json (``params_from``; e.g. run 36's
    narrow-set seeds from benchmarks/narrow_seeds.py). The tunable's units are then the
    loaded seed's own, as ``python -m suspjax.tune`` gives a loaded seed. A file or entry
    that does not fit exits with the config's message."""
    data = read_yaml(ROOT / "configs" / "front_axle.yaml")
    if seed_from is not None:
        file, entry = seed_from
        flc = {"name": "flc", "type": "fuzzy", "params_from": {"file": file, "controller": entry}}
        data["controllers"] = [flc if c["name"] == "flc" else c for c in data["controllers"]]
    try:  # the entry is checked when the config loads, its values when it is built
        cfg = load_config(data)
        model, vehicle, scenarios, controllers = build_all(cfg)
    except ConfigError as err:  # a bad --seed-from: one line, no traceback
        raise SystemExit(f"--seed-from: {err}") from None
    setup = tuning_setup(cfg, model, vehicle)
    seed = next(b for b in controllers if b.name == "flc")
    tunable = make_tunable(seed.spec, seed.params, model, family_groups(seed.spec))
    tunable = tunable._replace(
        raw=jax.tree_util.tree_map(lambda x: jnp.asarray(x, setup.dtype), tunable.raw)
    )
    heldout = next(s for s in scenarios if s.name == "iso_c_heldout")
    return dict(
        cfg=cfg,
        model=model,
        fmodel=fast.front_axle(linear=cfg["model"]["linear"]),
        vehicle=vehicle,
        dt=setup.dt,
        setup=setup,
        train=cfg["tuning"]["train_roads"],
        key=jax.random.fold_in(setup.key, 0),  # the first tuned controller's key in tune.py
        cost=setup.cost,
        opt=setup.optimiser,
        seed=seed,
        tunable=tunable,
        heldout=heldout.roads.astype(setup.dtype),
        # the loaded seed's record (absolute file, entry, SHA-256), None for the thesis preset
        seed_from=seed.spec["params_from"] if seed_from else None,
    )


def tuning_loss(s, use_fast: bool = True):
    """The seed FLC's tuning loss, on the batched core with ``use_fast`` (what
    ``python -m suspjax.tune`` runs for this config, through suspjax.tune_setup)."""
    return make_tuning_loss(
        s["cfg"],
        s["model"],
        s["seed"],
        s["tunable"],
        s["vehicle"],
        s["dt"],
        s["cost"],
        use_fast=use_fast,
    )


def road_costs(s, params, roads):
    """Each road's tuning cost for the config's FLC with ``params`` (a JAX array, jit-able;
    the batched core, as the tuner's loss)."""
    result = fast.simulate(
        s["fmodel"],
        s["vehicle"],
        fast.fuzzy_controller(),
        params,
        roads,
        s["dt"],
        metrics=False,
        cost=s["cost"],
    )
    return result.cost["total"]


#: The root key of the fresh roads that basins.py and fresh_roads.py score on (neither
#: tuner draws from it).
FRESH_KEY = 777


def fresh_road_batches(s, n_batches: int) -> list:
    """``n_batches`` batches of the config's training-like roads (16 × 3 s each), the
    ``i``-th from ``fold_in(PRNGKey(FRESH_KEY), i)``."""
    base = jax.random.PRNGKey(FRESH_KEY)
    return [s["setup"].sample_roads(jax.random.fold_in(base, i)) for i in range(n_batches)]


def heldout_total(s, params):
    """The mean cost of ``params`` on the config's held-out roads (a JAX scalar: jit-able)."""
    return jnp.mean(road_costs(s, params, s["heldout"]))


def heldout_cost(s, params):
    return float(heldout_total(s, params))


def lbfgs_spec(config_spec: OptimiserSpec, warmup: int = 0) -> OptimiserSpec:
    """The L-BFGS tuner the benchmarks run (tuning.py's rows, derivative_free.py --lbfgs):
    at most 60 L-BFGS steps after ``warmup`` adam steps (the config's learning rate and
    clip), patience 10 (its cost on one fixed batch is exact: no smoothing), the config's
    min_delta."""
    return OptimiserSpec(
        name="lbfgs",
        learning_rate=config_spec.learning_rate,
        clip_norm=config_spec.clip_norm,
        steps=60 + warmup,
        patience=10,
        min_delta=config_spec.min_delta,
        warmup_steps=warmup,
    )


def run_variant(s, label, roads_kind, loss_kind, max_steps=None, opt=None, batch=None):
    dt, train, setup = s["dt"], s["train"], s["setup"]
    batch = batch or train["batch"]
    if batch != train["batch"]:
        sample_roads = road_sampler(train["duration"], dt, batch, setup.road_options, setup.dtype)
    elif roads_kind == "fast":
        sample_roads = setup.sample_roads  # what python -m suspjax.tune uses now
    else:
        t_train = road_lib.time_grid(train["duration"], dt, dtype=setup.dtype)

        def sample_roads(k):
            return road_lib.iso8608_batch(k, t_train, train["batch"], **setup.road_options).astype(
                setup.dtype
            )

    loss = tuning_loss(s, use_fast=loss_kind == "fast")
    opt = opt or s["opt"]
    opt = opt if max_steps is None else opt._replace(steps=max_steps)
    t0 = time.perf_counter()
    result = tune(
        s["tunable"], loss, sample_roads, opt, key=s["key"], vehicle=s["vehicle"], label=label[:16]
    )
    wall = time.perf_counter() - t0
    history = result.history
    first = history[0]["wall_time"]  # includes the compile of the step
    per_step = (history[-1]["wall_time"] - first) / max(len(history) - 1, 1)
    warmup = opt.warmup_steps
    extra = {}
    if warmup and len(history) > warmup:  # the step that compiled L-BFGS's
        extra["first_lbfgs_step_s"] = (
            history[warmup]["wall_time"] - history[warmup - 1]["wall_time"]
        )
    return {
        "row": label,
        "steps": len(history),
        "stopped": result.stopped,
        "wall_s": wall,
        "first_step_s": first,
        "per_step_s": per_step,
        "train_cost_first": history[0]["cost"],
        "train_cost_last_smoothed": history[-1]["smoothed_cost"],
        "heldout_cost": heldout_cost(s, result.params),
        "optimiser": opt.name,
        "batch": batch,
        # one simulation of the batch per evaluation (lbfgs: per line-search trial)
        "simulations": int(sum(h["evaluations"] for h in history)) * batch,
        **extra,
        "raw": jax.tree_util.tree_map(lambda x: np.asarray(x).tolist(), result.raw),
    }


def main():
    s = setup_config()
    seed_cost = heldout_cost(s, s["seed"].params)
    rows = []
    cap = 20 if OPTS["quick"] else None
    rows.append(run_variant(s, "fast roads + fast loss", "fast", "fast", max_steps=cap))
    print({k: v for k, v in rows[-1].items() if k != "raw"}, flush=True)
    steps = rows[0]["steps"]
    rows.append(run_variant(s, "fast roads + per-road loss", "fast", "per-road", max_steps=cap))
    print({k: v for k, v in rows[-1].items() if k != "raw"}, flush=True)
    partial = run_variant(
        s,
        "per-road roads + per-road loss (python -m suspjax.tune before)",
        "per-road",
        "per-road",
        max_steps=5 if OPTS["quick"] else 15,
    )
    partial["extrapolated_wall_s_to_same_steps"] = (
        partial["first_step_s"] + (steps - 1) * partial["per_step_s"]
    )
    rows.append(partial)
    print({k: v for k, v in rows[-1].items() if k != "raw"}, flush=True)
    lbfgs = lbfgs_spec(s["opt"], warmup=10)
    for batch in (4, 16):
        rows.append(
            run_variant(
                s, f"lbfgs, {batch} fixed roads", "fast", "fast", cap, opt=lbfgs, batch=batch
            )
        )
        print({k: v for k, v in rows[-1].items() if k != "raw"}, flush=True)
    payload = {"machine": machine(), "options": OPTS, "seed_heldout_cost": seed_cost, "rows": rows}
    write_json("tuning", payload)
    print(
        table(
            rows,
            [
                ("row", "tuner"),
                ("steps", "steps"),
                ("stopped", "stop"),
                ("wall_s", "wall s"),
                ("first_step_s", "1st step (compile) s"),
                ("per_step_s", "s/step"),
                ("heldout_cost", "held-out cost"),
                ("simulations", "simulations"),
                ("first_lbfgs_step_s", "1st L-BFGS step s"),
                ("extrapolated_wall_s_to_same_steps", "extrapolated s"),
            ],
        )
    )
    print("seed held-out cost:", seed_cost)


if __name__ == "__main__":
    main()
