"""A screen of starts (suspjax.screen, ``tuning.tune[].screen``): the starts it builds, how
it ranks them, and a tune run with a screen checked against the tuner run from the
winning start's seed on its own."""

from __future__ import annotations

import copy
import csv
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from suspjax.config import load_config
from suspjax.controllers import fuzzy
from suspjax.models import front_axle
from suspjax.parameterise import FAMILY_GROUPS, Tunable, make_tunable
from suspjax.params_file import to_json
from suspjax.schema import ConfigError
from suspjax.screen import StartError, narrowed_starts, window_costs

SIGMA = 0.03  # m: the narrowed sets' width

#: A tiny front-axle tune with a screen of the seed and the seed with each four of the
#: deflection's five sets narrowed: six starts, one compiled step.
SMALL = {
    "model": {"type": "front_axle"},
    "simulation": {"dt": 0.001, "duration": 0.3},
    "scenarios": [
        {"name": "step", "road": {"type": "step", "height": 0.05, "start": 0.1, "side": "right"}}
    ],
    "controllers": [
        {"name": "passive", "type": "passive"},
        {"name": "flc", "type": "fuzzy", "preset": "thesis"},
    ],
    "tuning": {
        "seed": 0,
        "tune": [
            {
                "controller": "flc",
                "screen": {"sigma": SIGMA, "sets": 4, "steps": 4, "rank_over": 2},
            }
        ],
        "train_roads": {"duration": 0.5, "batch": 2},
        "optimiser": {"steps": 6},
        "cost": {"skip": 0.1},
        "checkpoint_every": 2,
    },
    "figures": False,
}


def _seed(widths=None):
    params = fuzzy.thesis_params("thesis")
    if widths is not None:
        params = fuzzy.FuzzyParams(
            params.centres, widths, params.rule_outputs, params.output_gain, params.input_scaling
        )
    return params


@pytest.mark.parametrize("seed_width", [1.0, 0.4])
def test_narrowed_starts_set_the_named_sets_and_nothing_else(seed_width):
    """Each start maps (through the seed's own parameterisation) to the seed with just its
    named sets at σ = SIGMA, whatever the seed's widths were."""
    seed = _seed(
        widths=(np.full(5, seed_width, np.float32), np.full(5, 2 * seed_width, np.float32))
    )
    tunable = make_tunable({"type": "fuzzy"}, seed, front_axle(), FAMILY_GROUPS["fuzzy"])
    starts = narrowed_starts(tunable, seed, input=0, sets=2, sigma=SIGMA)
    assert [s.label for s in starts][:3] == ["seed", "sets_0_1", "sets_0_2"]
    assert len(starts) == 1 + math.comb(5, 2)
    vehicle = front_axle().default_params()
    for start in starts:
        _, params = tunable.to_params(start.raw, vehicle)
        expected = np.array(seed.widths[0], float)
        expected[list(start.narrowed)] = SIGMA
        np.testing.assert_allclose(params.widths[0], expected, rtol=1e-6)
        np.testing.assert_allclose(params.widths[1], seed.widths[1], rtol=1e-6)
        for got, want in zip(params.centres, seed.centres, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(params.rule_outputs, seed.rule_outputs, rtol=1e-6)
        np.testing.assert_allclose(params.output_gain, seed.output_gain, rtol=1e-6)
    assert starts[0].raw is tunable.raw and starts[0].narrowed == ()


def test_narrowed_starts_refuse_what_does_not_fit_the_seed():
    seed = _seed()
    tunable = make_tunable({"type": "fuzzy"}, seed, front_axle(), FAMILY_GROUPS["fuzzy"])
    for options, key, message in (
        ({"input": 2, "sets": 2, "sigma": SIGMA}, "input", "the seed has inputs 0 to 1"),
        ({"input": 0, "sets": 6, "sigma": SIGMA}, "sets", "allowed: 1 to 5"),
        ({"input": 0, "sets": 1, "sigma": 0.0}, "sigma", "allowed: > 0"),
    ):
        with pytest.raises(StartError, match=message) as info:
            narrowed_starts(tunable, seed, **options)
        assert info.value.key == key
    with pytest.raises(ValueError, match="need a fuzzy seed"):
        narrowed_starts(tunable, (), input=0, sets=1, sigma=SIGMA)
    zero = _seed(widths=(np.array([1.0, 0.0, 1.0, 1.0, 1.0], np.float32), np.ones(5, np.float32)))
    with pytest.raises(StartError, match=r"its sets \[1\] have width 0") as info:
        narrowed_starts(tunable, zero, input=0, sets=1, sigma=SIGMA)
    assert info.value.key == "input"


def test_window_costs_compare_the_same_last_steps():
    rows = lambda costs: [{"cost": c} for c in costs]  # noqa: E731
    histories = [
        rows([9, 5, 3, 1]),
        rows([9, 2, 2, 2]),
        rows([9, 1, math.nan, 0]),
        rows([9, 0]),  # stopped before the window
        rows([9, 0, 0]),  # stopped inside it
    ]
    costs, steps = window_costs(histories, rank_over=2)
    assert list(steps) == [2, 3]  # the screen's last two steps, whoever stopped early
    # a NaN in the window, or a history that ends before the window's end (an L-BFGS start
    # stopped on a non-finite step), ranks last: it does not pull the others' window back
    # to its length, nor is it ranked on the part of the window it has
    assert costs == [2.0, 2.0, math.inf, math.inf, math.inf]
    costs, steps = window_costs(histories, rank_over=10)  # the whole length
    assert list(steps) == [0, 1, 2, 3] and costs[0] == pytest.approx(18 / 4)


def _toy_screen(free, optimiser="adam", warmup=0, stacked=False, **tune_options):
    """tune_starts on a loss of two groups, ``widths`` (3,) and ``gain``: the cost is
    ``|w - TARGET|² + (gain - 1)²`` plus the step's road noise, common to every start, and
    NaN where ``w[2] > 2`` (start ``far``, which diverges from its first step). With
    ``stacked`` the loss has a stacked form (every start at once, vmapped)."""
    from suspjax.screen import Start, tune_starts
    from suspjax.tuning import TERMS, OptimiserSpec

    target = np.array([0.4, 0.0, 0.0])
    built = []

    def build_loss(t):
        fixed = {k: v for k, v in t.raw.items() if k not in t.free}
        built.append(t)

        def loss(free, roads):
            r = {**fixed, **free}
            w = r["widths"][0]
            value = jnp.sum((w - target) ** 2) + (r["gain"] - 1.0) ** 2 + roads
            value = jnp.where(w[2] > 2.0, jnp.nan, value)
            return value, {name: value for name in TERMS}

        return loss

    raw = {"widths": (jnp.zeros(3),), "gain": jnp.asarray(0.0)}
    tunable = Tunable(raw, free, lambda r, v: (v, r), ("widths", "gain"))
    starts = [
        Start("seed", raw, ()),
        Start("near", {**raw, "widths": (jnp.asarray([0.45, 0.0, 0.0]),)}, (0,)),
        Start("far", {**raw, "widths": (jnp.asarray([0.0, 0.0, 3.0]),)}, (2,)),
        Start("off", {**raw, "widths": (jnp.asarray([1.5, 0.0, 0.0]),)}, (0,)),
    ]
    spec = OptimiserSpec(
        name=optimiser, learning_rate=0.02, steps=6, patience=2, warmup_steps=warmup
    )

    def build_stacked_loss(t):
        built.append("stacked")
        return jax.vmap(build_loss(t), in_axes=(0, None))

    result, record, histories = tune_starts(
        tunable,
        starts,
        build_loss,
        lambda key: 1e-3 * jax.random.uniform(key),
        spec,
        rank_over=3,
        batch=2,
        label="toy",
        build_stacked_loss=build_stacked_loss if stacked else None,
        key=jax.random.PRNGKey(0),
        vehicle=None,
        **tune_options,
    )
    return result, record, histories, starts, built


@pytest.mark.parametrize("free", [("widths", "gain"), ("gain",)])
def test_tune_starts_ranks_a_diverged_start_last_and_holds_fixed_widths(free):
    """The screen's loop on a toy loss: the start nearest the minimum is kept, one that
    diverges is written null (screen.json refuses inf), no plateau stop cuts a start short,
    and with ``widths`` free every start runs one loss (one compiled step); with them fixed
    each start builds its own loss, and the kept result holds its start's widths."""
    result, record, histories, starts, built = _toy_screen(free)
    assert record["winner"] == "near"
    assert record["window"] == [3, 6] and record["simulations"] == 4 * 6 * 2
    by_label = {s["label"]: s for s in record["starts"]}
    assert by_label["far"]["window_cost"] is None and by_label["far"]["final_cost"] is None
    assert all(s["steps"] == 6 for s in record["starts"])  # patience 2: off in a screen
    json.dumps(record, allow_nan=False)
    assert sorted(histories) == sorted(f"toy.{s.label}" for s in starts)
    assert len(built) == (1 if "widths" in free else len(starts))
    if "widths" not in free:
        np.testing.assert_array_equal(np.asarray(result.raw["widths"][0]), [0.45, 0.0, 0.0])
    else:  # the free widths moved from the start (0.45), past the target (0.4)
        assert 0.3 < float(result.raw["widths"][0][0]) < 0.4
    assert float(result.raw["gain"]) > 0.05


def _without_wall_time(histories):
    return {
        k: [{c: v for c, v in row.items() if c != "wall_time"} for row in h]
        for k, h in histories.items()
    }


@pytest.mark.parametrize("free", [("widths", "gain"), ("gain",)])
def test_stacked_starts_follow_their_own_tunes(free):
    """With a stacked loss (every start in one step, suspjax.tuning.tune_stacked) each
    start's history is the one it has tuned alone (float64: to 1e-12), the NaN start
    skips every update on its own and ranks last, and the kept result is the same; with
    ``widths`` fixed (each start its own loss) the starts are tuned one after another."""
    alone = _toy_screen(free)
    together = _toy_screen(free, stacked=True)
    assert together[1]["winner"] == alone[1]["winner"] == "near"
    # one stacked loss (of one loss), or each start's own loss, as alone
    shared = "widths" in free
    assert together[4].count("stacked") == int(shared)
    assert len(together[4]) - int(shared) == len(alone[4]) == (1 if shared else 4)
    got, want = _without_wall_time(together[2]), _without_wall_time(alone[2])
    assert sorted(got) == sorted(want)
    for name in want:
        assert [r["step"] for r in got[name]] == [r["step"] for r in want[name]]
        for column in ("cost", "grad_norm", "smoothed_cost", "skipped", "since_best"):
            np.testing.assert_allclose(
                [r[column] for r in got[name]], [r[column] for r in want[name]], rtol=1e-12
            )
    assert all(r["skipped"] for r in got["toy.far"])
    ranked = [
        [np.nan if x["window_cost"] is None else x["window_cost"] for x in r[1]["starts"]]
        for r in (together, alone)
    ]
    np.testing.assert_allclose(ranked[0], ranked[1], rtol=1e-12)  # (NaN where both are)
    for a, b in zip(
        jax.tree_util.tree_leaves(together[0].raw),
        jax.tree_util.tree_leaves(alone[0].raw),
        strict=True,
    ):
        np.testing.assert_allclose(a, b, rtol=1e-12)


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"name": "lbfgs", "schedule": "constant"}, "lbfgs is tuned one point at a time"),
        ({"patience": 3}, "patience=3 < steps=6"),
    ],
)
def test_tune_stacked_refuses_what_it_cannot_stack(spec, message):
    from suspjax.tuning import OptimiserSpec, tune_stacked

    raw = {"gain": jnp.asarray(0.0)}
    tunable = Tunable(raw, ("gain",), lambda r, v: (v, r), ("gain",))
    with pytest.raises(ValueError, match=message):
        tune_stacked(
            tunable,
            [raw, raw],
            None,
            None,
            OptimiserSpec(**{"steps": 6, "patience": 6, **spec}),
            key=jax.random.PRNGKey(0),
            vehicle=None,
            labels=["a", "b"],
        )


@pytest.mark.parametrize(
    "first, then, stops, checkpoints",
    [
        # one start after another: stopped in the first start, then in the second (the
        # first finished), then resumed
        (False, False, (2, 5), ["toy.seed.ckpt"]),
        # stacked: every start stopped after 2 steps, then after the third (between two
        # checkpoints: the interruption writes one), then resumed
        (True, True, (2, 1), ["toy.starts.ckpt"]),
        # checkpointed start by start (as before the starts were stacked), resumed where a
        # stacked loss exists: it goes on start by start, losing nothing
        (False, True, (2,), ["toy.seed.ckpt"]),
    ],
)
def test_an_interrupted_toy_screen_resumes_to_the_uninterrupted_result(
    first, then, stops, checkpoints, tmp_path
):
    free = ("widths", "gain")
    whole = _toy_screen(free, stacked=first)
    options = dict(out_dir=tmp_path, checkpoint_every=4)
    for k, stop in enumerate(stops):
        stacked = first if k == 0 else then
        got = _toy_screen(free, stacked=stacked, stop_after=stop, resume=k > 0, **options)
        assert got[:3] == (None, None, None)
        if k == 0:
            assert sorted(p.name for p in tmp_path.glob("*.ckpt")) == checkpoints
    for _ in range(2):  # resumed to the end, then resumed again with nothing left to run
        resumed = _toy_screen(free, stacked=then, resume=True, **options)
        assert resumed[1] == whole[1]
        # (as JSON text: the NaN start's rows compare equal)
        text = json.dumps(_without_wall_time(resumed[2]))
        assert text == json.dumps(_without_wall_time(whole[2]))
    assert (tmp_path / "toy.starts.ckpt").exists() == first  # (case 3: never stacked)


@pytest.mark.parametrize("stacked", [False, True])
def test_a_ctrl_c_in_a_toy_screen_saves_its_last_step_and_resumes(stacked, tmp_path, monkeypatch):
    """A KeyboardInterrupt right after step 2 (its progress line: no periodic checkpoint
    yet) writes a checkpoint with the three finished steps, and the screen resumed from it
    ends as an uninterrupted one; one start after another and stacked."""
    import pickle

    from suspjax import tuning

    free = ("widths", "gain")
    whole = _toy_screen(free, stacked=stacked)
    update = tuning._Progress.update

    def interrupted(self, step, cost, best):
        update(self, step, cost, best)
        if step == 2:
            raise KeyboardInterrupt

    options = dict(stacked=stacked, out_dir=tmp_path, checkpoint_every=4)
    monkeypatch.setattr(tuning._Progress, "update", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _toy_screen(free, **options)
    monkeypatch.undo()
    ckpt = tmp_path / ("toy.starts.ckpt" if stacked else "toy.seed.ckpt")
    assert pickle.loads(ckpt.read_bytes())["step"] == 3
    resumed = _toy_screen(free, resume=True, **options)
    assert resumed[1] == whole[1]
    text = json.dumps(_without_wall_time(resumed[2]))
    assert text == json.dumps(_without_wall_time(whole[2]))


def test_an_lbfgs_screen_counts_its_line_searches_and_a_stopped_start_ranks_last():
    """With ``optimiser: lbfgs`` the diverged start stops at its first L-BFGS step (its
    batch is fixed, so every later step would skip again); it ranks last instead of
    shortening the others' window, and the simulations are every evaluation × the batch."""
    result, record, histories, starts, _ = _toy_screen(("widths", "gain"), "lbfgs", warmup=1)
    by_label = {s["label"]: s for s in record["starts"]}
    assert by_label["far"]["stopped"] == "non_finite" and by_label["far"]["steps"] == 2
    assert by_label["far"]["window_cost"] is None
    # (L-BFGS solves the quadratic from every other start: they tie at its minimum)
    assert record["window"] == [3, 6] and record["winner"] != "far"
    assert all(s["window_cost"] < 1e-3 for s in record["starts"] if s["label"] != "far")
    evaluations = sum(row["evaluations"] for h in histories.values() for row in h)
    # more evaluations than steps: the line searches' trials and the fresh starts counted
    assert record["simulations"] == evaluations * 2
    assert evaluations > sum(len(h) for h in histories.values())


def test_narrowed_starts_of_a_preview_wrapped_seed():
    """A fuzzy seed with a road preview: the starts narrow the base FLC's sets and keep
    the preview gains."""
    from suspjax.controllers.preview import PreviewParams
    from suspjax.parameterise import preview_tunable

    seed = _seed()
    gains = np.linspace(-1.0, 1.0, 4).astype(np.float32) * 1000.0
    base = make_tunable({"type": "fuzzy"}, seed, front_axle(), FAMILY_GROUPS["fuzzy"])
    free = FAMILY_GROUPS["fuzzy"] + ("preview",)
    tunable = preview_tunable(base, gains, 0.01, free)
    wrapped = PreviewParams(seed, jnp.asarray(gains))
    starts = narrowed_starts(tunable, wrapped, input=0, sets=1, sigma=SIGMA)
    assert len(starts) == 6
    vehicle = front_axle().default_params()
    for start in starts[1:]:
        _, params = tunable.to_params(start.raw, vehicle)
        expected = np.ones(5)
        expected[list(start.narrowed)] = SIGMA
        np.testing.assert_allclose(params.base.widths[0], expected, rtol=1e-6)
        np.testing.assert_allclose(params.gains, gains, rtol=1e-6)


@pytest.mark.parametrize(
    "screen,key,allowed",
    [
        ({"sigma": -0.01}, "sigma", "> 0"),
        ({"sigma": SIGMA, "sets": 0}, "sets", ">= 1"),
        ({"sigma": SIGMA, "rank_over": 5}, "rank_over", "at most the starts' steps (4)"),
        ({"sigma": SIGMA, "nsets": 2}, "nsets", "did you mean 'sets'"),
    ],
)
def test_bad_screen_values_are_refused_by_name(screen, key, allowed):
    cfg = copy.deepcopy(SMALL)
    cfg["tuning"]["tune"][0]["screen"] = {"steps": 4, **screen}
    with pytest.raises(ConfigError) as info:
        load_config(cfg)
    assert info.value.path == f"tuning.tune[0].screen.{key}"
    assert allowed in str(info.value)


def test_a_screen_of_a_controller_that_is_not_fuzzy_is_refused():
    cfg = copy.deepcopy(SMALL)
    cfg["tuning"]["tune"] = [{"controller": "passive", "screen": {"sigma": SIGMA}}]
    with pytest.raises(ConfigError) as info:
        load_config(cfg)
    assert info.value.path == "tuning.tune[0].screen.sigma"
    assert "'passive' is passive: use null" in str(info.value)


@pytest.mark.parametrize(
    "screen,key,allowed",
    [
        ({"input": 2}, "input", "the seed has inputs 0 to 1 ('flc')"),
        ({"sets": 6}, "sets", "input 0 has 5 sets (allowed: 1 to 5)"),
    ],
)
def test_a_screen_that_does_not_fit_the_seed_exits_2_before_writing(
    screen, key, allowed, tmp_path, capsys
):
    from suspjax.tune import main

    cfg = copy.deepcopy(SMALL)
    cfg["tuning"]["tune"][0]["screen"].update(screen)
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump(cfg, sort_keys=False))
    code = main([str(config), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"config error: tuning.tune[0].screen.{key}:"), err
    assert allowed in err, err
    assert not (tmp_path / "out" / "config.json").exists()


def test_the_stacked_loss_is_each_points_loss():
    """fast.make_stacked_loss over four points of the thesis FLC's tunable (the seed, two
    narrowed starts and one that diverges), float64, on enough roads that the points × roads
    take the batched core's wide layout (above STACK_BELOW) where one point's roads do not:
    each point's cost and terms are fast.make_loss's (infinite for the diverged one), and
    the gradient of the costs' sum is each other point's own."""
    from suspjax import fast, roads
    from suspjax.cost import CostReferences, CostSpec, CostWeights
    from suspjax.fast.controllers import STACK_BELOW
    from suspjax.parameterise import split

    params = fuzzy.thesis_params()
    tunable = make_tunable({"type": "fuzzy"}, params, front_axle(), FAMILY_GROUPS["fuzzy"])
    starts = narrowed_starts(tunable, params, input=0, sets=2, sigma=SIGMA)[:3]
    # and a point whose gain (e^25 times the seed's) makes its roads diverge
    gain = jnp.full_like(starts[0].raw["output_gain"], 25.0)  # (typed as the others: no recompile)
    starts.append(starts[0]._replace(raw={**starts[0].raw, "output_gain": gain}))
    n_roads = STACK_BELOW // len(starts) + 2
    assert n_roads <= STACK_BELOW < n_roads * len(starts)
    batch = roads.iso8608_batch(
        jax.random.PRNGKey(4),
        roads.time_grid(0.15, 1e-3),
        n_roads,
        road_class="E",
        speed=20.0,
        n_wheels=2,
        n_components=32,
        tracks="correlated",
        correlation=0.5,
    )
    spec = CostSpec(CostWeights(), CostReferences(0.8, 0.05, 0.01), 0.02, 500.0, skip=0.05)
    args = (fast.front_axle(), fast.fuzzy_controller(), tunable)
    args += (front_axle().default_params(), 1e-3, spec)
    one = jax.jit(jax.value_and_grad(fast.make_loss(*args), has_aux=True))
    stacked = fast.make_stacked_loss(*args)

    def total(free):
        costs, terms = stacked(free, batch)
        return jnp.sum(costs), (costs, terms)

    frees = [split(start.raw, tunable.free)[0] for start in starts]
    free = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *frees)
    (_, (costs, terms)), grads = jax.jit(jax.value_and_grad(total, has_aux=True))(free)
    assert costs.shape == (4,) and costs.dtype == jnp.float64
    assert costs[3] == np.inf == one(frees[3], batch)[0][0]
    for s, point in enumerate(frees[:3]):  # unmoved by the diverged point beside them
        (value, want_terms), want = one(point, batch)
        np.testing.assert_allclose(costs[s], value, rtol=1e-12)
        for k, v in want_terms.items():
            np.testing.assert_allclose(terms[k][s], v, rtol=1e-12, err_msg=k)
        for a, b in zip(
            jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(want), strict=True
        ):
            np.testing.assert_allclose(a[s], b, rtol=1e-9, atol=1e-12 * float(np.max(np.abs(b))))


def _rows(path):
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def screened(tmp_path_factory):
    """The screened tune, then the winning start's seed (the preset with the winner's sets
    at SIGMA, loaded from a params.json) tuned alone for the screen's steps, same roads."""
    from suspjax.tune import run

    base = tmp_path_factory.mktemp("screen")
    assert run(load_config(copy.deepcopy(SMALL)), base / "screen") == 0
    record = json.loads((base / "screen" / "screen.json").read_text())["flc_tuned"]
    winner = next(s for s in record["starts"] if s["label"] == record["winner"])
    widths = [np.ones(5), np.ones(5)]
    widths[0][winner["narrowed"]] = SIGMA
    seed = _seed(widths=tuple(np.asarray(w, np.float32) for w in widths))
    (base / "seed.json").write_text(
        json.dumps({"winner": {"type": "fuzzy", "params": to_json(seed)}})
    )
    alone = copy.deepcopy(SMALL)
    alone["controllers"][1] = {
        "name": "flc",
        "type": "fuzzy",
        "params_from": {"file": str(base / "seed.json"), "controller": "winner"},
    }
    # ... beside two more screened items of one start each (the seed and all five sets
    # narrowed), whose starts screen.json and screen.csv must both keep, and that screen
    # again with a drawn vehicle per training road (robust), beside the same item unscreened.
    one_start = {"sigma": SIGMA, "sets": 5, "steps": 2, "rank_over": 1}
    alone["tuning"]["tune"] = [
        {"controller": "flc"},
        {"controller": "flc", "name": "flc_a", "screen": one_start},
        {"controller": "flc", "name": "flc_b", "screen": one_start},
        {"controller": "flc", "name": "flc_r", "screen": one_start, "robust": True},
        {"controller": "flc", "name": "flc_rp", "robust": True},
    ]
    alone["tuning"]["vehicle_distribution"] = {"sprung_mass": 0.2, "tire_stiffness": 0.1}
    alone["tuning"]["optimiser"]["steps"] = record["steps"]
    assert run(load_config(alone), base / "alone") == 0
    # The screen (its starts stacked in one step) interrupted after 2 of its 4 steps (as a
    # Ctrl-C would, at a checkpoint), resumed and interrupted again after its third (between
    # two checkpoints: the interruption writes one), then resumed.
    small = lambda: load_config(copy.deepcopy(SMALL))  # noqa: E731
    assert run(small(), base / "resumed", stop_after=2) == 130
    assert not (base / "resumed" / "screen.json").exists()
    assert run(small(), base / "resumed", resume=True, stop_after=1) == 130
    assert run(small(), base / "resumed", resume=True) == 0
    return base, record


def test_the_screen_keeps_the_start_with_the_lowest_cost_over_the_ranked_steps(screened):
    base, record = screened
    out = base / "screen"
    assert [s["label"] for s in record["starts"]] == ["seed"] + [
        "sets_" + "_".join(str(j) for j in range(5) if j != k) for k in range(4, -1, -1)
    ]
    assert record["window"] == [2, 4] and record["steps"] == 4
    assert record["simulations"] == 6 * 4 * 2  # starts × steps × batch
    # Each start's ranked cost recomputed from screen.csv, and the kept one the lowest.
    rows = _rows(out / "screen.csv")
    for start in record["starts"]:
        costs = [float(r["cost"]) for r in rows if r["controller"] == f"flc_tuned.{start['label']}"]
        assert len(costs) == 4
        assert start["window_cost"] == pytest.approx(np.mean(costs[2:4]), rel=1e-12)
    lowest = min(record["starts"], key=lambda s: s["window_cost"])
    assert record["winner"] == lowest["label"]
    # history.csv's flc_tuned is the kept start's history
    kept = [r for r in rows if r["controller"] == f"flc_tuned.{record['winner']}"]
    history = [r for r in _rows(out / "history.csv") if r["controller"] == "flc_tuned"]
    assert [r["cost"] for r in history] == [r["cost"] for r in kept]
    params = json.loads((out / "params.json").read_text())["flc_tuned"]
    assert params["screen"]["winner"] == record["winner"]
    report = (out / "report.md").read_text()
    assert f"| {record['winner']} (kept) |" in report


def test_the_report_marks_a_start_that_stopped_and_ranked_last():
    from suspjax.report import _screen_lines

    screen = {
        "steps": 60,
        "rank_over": 20,
        "window": [40, 60],
        "winner": "sets_0_1",
        "simulations": 2880,
        "sets": 2,
        "input": 0,
        "sigma": 0.03,
        "starts": [
            {"label": "seed", "narrowed": [], "window_cost": 2.5, "final_cost": 2.49}
            | {"steps": 60, "stopped": "steps"},
            {"label": "sets_0_1", "narrowed": [0, 1], "window_cost": 2.4, "final_cost": 2.39}
            | {"steps": 60, "stopped": "steps"},
            {"label": "sets_1_2", "narrowed": [1, 2], "window_cost": None, "final_cost": 2.6}
            | {"steps": 31, "stopped": "non_finite"},
        ],
    }
    lines = _screen_lines("flc", screen)
    assert "| sets_0_1 (kept) | 0, 1 | 2.4000 | 2.3900 | 60 |" in lines
    assert "| sets_1_2 | 1, 2 | – | 2.6000 | 31 (non_finite) |" in lines
    assert "steps 40–59" in lines[0] and "ranks last" in lines[0]


def test_a_start_is_the_tuner_from_a_seed_with_those_widths(screened):
    """The winning start, tuned inside the screen (the preset's parameterisation, its widths'
    raw values shifted), follows the tuner started from a seed with those widths: the same
    training costs and tuned parameters, to float32 rounding."""
    base, record = screened
    assert record["winner"] != "seed"  # (the seed's start is the seed itself)
    kept = [
        float(r["cost"])
        for r in _rows(base / "screen" / "screen.csv")
        if r["controller"] == f"flc_tuned.{record['winner']}"
    ]
    alone = [
        float(r["cost"])
        for r in _rows(base / "alone" / "history.csv")
        if r["controller"] == "flc_tuned"
    ]
    np.testing.assert_allclose(kept, alone, rtol=2e-5)
    screened_params = json.loads((base / "screen" / "params.json").read_text())["flc_tuned"]
    alone_params = json.loads((base / "alone" / "params.json").read_text())["flc_tuned"]
    for group in ("centres", "widths", "rule_outputs", "output_gain", "input_scaling"):
        got = jax.tree_util.tree_leaves(screened_params["params"][group])
        want = jax.tree_util.tree_leaves(alone_params["params"][group])
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6, err_msg=group)
    # the alone run's two screened items, both in screen.json and screen.csv
    screens = json.loads((base / "alone" / "screen.json").read_text())
    assert sorted(screens) == ["flc_a", "flc_b", "flc_r"]
    labels = {r["controller"] for r in _rows(base / "alone" / "screen.csv")}
    assert labels == {
        f"{n}.{s}" for n in ("flc_a", "flc_b", "flc_r") for s in ("seed", "sets_0_1_2_3_4")
    }


def test_a_robust_screen_trains_its_starts_on_drawn_vehicles(screened):
    """A screened item with ``robust: true`` trains each start on the robust loss and the
    vehicle sampler: its seed start's first cost is the unscreened robust item's (the same
    seed, roads and drawn vehicles) and not the nominal screen's (same seed and roads, the
    nominal vehicle); its simulations count its starts, steps and batch."""
    base, _ = screened
    out = base / "alone"
    record = json.loads((out / "screen.json").read_text())["flc_r"]
    assert [s["label"] for s in record["starts"]] == ["seed", "sets_0_1_2_3_4"]
    assert record["simulations"] == 2 * 2 * 2  # starts × steps × batch
    tuned = json.loads((out / "params.json").read_text())
    assert tuned["flc_r"]["robust"] is True and tuned["flc_r"]["screen"] == record
    assert tuned["flc_a"]["robust"] is False

    def first_cost(path, controller):
        return next(float(r["cost"]) for r in _rows(path) if r["controller"] == controller)

    robust = first_cost(out / "screen.csv", "flc_r.seed")
    unscreened = first_cost(out / "history.csv", "flc_rp")
    nominal = first_cost(out / "screen.csv", "flc_a.seed")
    assert robust == pytest.approx(unscreened, rel=1e-6)
    assert abs(robust - nominal) > 1e-4 * abs(nominal), (robust, nominal)


def test_an_interrupted_screen_resumes_to_the_uninterrupted_result(screened):
    base, record = screened
    resumed = json.loads((base / "resumed" / "screen.json").read_text())["flc_tuned"]
    assert resumed == record
    columns = ("controller", "step", "cost", "grad_norm")
    for name in ("screen.csv", "history.csv"):
        want = [[r[c] for c in columns] for r in _rows(base / "screen" / name)]
        got = [[r[c] for c in columns] for r in _rows(base / "resumed" / name)]
        assert got == want, name
