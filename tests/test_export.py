"""Exports to MATLAB .fis and FCL (suspjax.export), read back by independent readers.

* fuzzylab (pip): ``readfis`` + ``evalfis`` on the .fis — agrees with suspjax's
  ``G · fuzzy_inference`` to ``RTOL`` of full scale inside the universes; outside them it
  evaluates the raw Gaussians (no clipping), like ``saturate_inputs=False``; clipping to
  the exported ``Range`` first (what MATLAB's evalfis does) gives the saturated controller.
* the fuzzylite command-line tool (Debian package ``fuzzylite``) on the .fis and the FCL::

      fuzzylite -i FILE -if {fis|fcl} -of fld -d INPUTS.fld -decimals 17 -dheader false
                -dinputs false

  (one output per line on stdout). fuzzylite ignores rules firing below its macheps
  ``1e-6``: it agrees to ``RTOL`` with the centre-average over the rules that reach ``1e-6``
  (computed here with numpy from the original parameters), and with suspjax itself to
  ``FUZZYLITE_RTOL`` of full scale. It does not clip inputs to ``RANGE`` either.

Full scale is ``max |G · y_r|``.
"""

from __future__ import annotations

import re

import jax.numpy as jnp
import numpy as np
import pytest
from _fuzzy_tools import fuzzylab_eval, fuzzylab_patched, fuzzylite_eval, fuzzylite_exe

from suspjax.controllers.fuzzy import (
    FAR_INPUT_WIDTHS,
    FuzzyParams,
    fuzzy_controller,
    fuzzy_inference,
    linguistic_labels,
    thesis_params,
)
from suspjax.export import exported_system, to_fcl, to_fis, write_fcl, write_fis

RTOL = 1e-9  # of full scale: exact readers (numbers are written round-trip exact)
FUZZYLITE_RTOL = 1e-5  # of full scale: fuzzylite drops rules firing below 1e-6
FUZZYLITE_MACHEPS = 1e-6
N_POINTS = 200


# ----------------------------------------------------------------------------- systems


def _tuned(seed: int = 0) -> FuzzyParams:
    """A perturbed ("tuned") thesis controller: unequal widths, 25 distinct singletons,
    gain ≠ 100, non-unit input scaling with a negative factor (reverses the set order)."""
    rng = np.random.default_rng(seed)
    base = thesis_params("thesis")
    centres = tuple(
        jnp.asarray(np.sort(np.asarray(c) + rng.uniform(-0.3, 0.3, np.shape(c))))
        for c in base.centres
    )
    widths = tuple(jnp.asarray(rng.uniform(0.4, 1.6, np.shape(w))) for w in base.widths)
    rule_outputs = jnp.asarray(
        np.asarray(base.rule_outputs) + rng.normal(0.0, 20.0, np.shape(base.rule_outputs))
    )
    return FuzzyParams(
        centres=centres,
        widths=widths,
        rule_outputs=rule_outputs,
        output_gain=jnp.asarray(137.25),
        input_scaling=jnp.asarray([23.5, -4.75]),
    )


def _three_inputs() -> FuzzyParams:
    """3 inputs with 3, 4 and 2 sets, repeated singleton values, one scaling < 0."""
    rng = np.random.default_rng(7)
    centres = (np.array([-1.0, 0.1, 0.9]), np.array([-3.0, -1.0, 0.5, 2.0]), np.array([0.0, 1.0]))
    widths = (np.array([0.5, 0.7, 0.4]), np.array([1.0, 0.8, 1.2, 0.9]), np.array([0.6, 0.6]))
    levels = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    rule_outputs = levels[rng.integers(0, 5, (3, 4, 2))]
    return FuzzyParams(
        centres=tuple(jnp.asarray(c) for c in centres),
        widths=tuple(jnp.asarray(w) for w in widths),
        rule_outputs=jnp.asarray(rule_outputs),
        output_gain=jnp.asarray(-40.0),
        input_scaling=jnp.asarray([2.0, 0.5, -1.5]),
    )


SYSTEMS = {
    "thesis": lambda: thesis_params("thesis"),
    "thesis_antisymmetric": lambda: thesis_params("thesis_antisymmetric"),
    "tuned": _tuned,
    "three_inputs": _three_inputs,
}


@pytest.fixture(params=sorted(SYSTEMS), scope="module")
def system(request):
    return request.param, SYSTEMS[request.param]()


def _raw_universe(params: FuzzyParams) -> np.ndarray:
    """(k, 2) raw-unit universes [min c/s, max c/s]."""
    rows = []
    for c, s in zip(params.centres, np.asarray(params.input_scaling), strict=True):
        rows.append(sorted((float(np.min(c)) / s, float(np.max(c)) / s)))
    return np.asarray(rows)


def _points(params: FuzzyParams, *, outside: float = 0.0, seed: int = 1) -> np.ndarray:
    """Random raw inputs: inside the universes (outside=0), or up to `outside` × half-width
    beyond them (every point outside at least one universe)."""
    rng = np.random.default_rng(seed)
    universe = _raw_universe(params)
    lo, hi = universe[:, 0], universe[:, 1]
    if outside == 0.0:
        x = rng.uniform(lo, hi, (N_POINTS, len(lo)))
        x[:4] = np.stack([lo, hi, 0.5 * (lo + hi), lo])  # the corners / the centre
        return x
    half = 0.5 * (hi - lo)
    x = rng.uniform(lo - outside * half, hi + outside * half, (N_POINTS, len(lo)))
    inside = np.all((x >= lo) & (x <= hi), axis=1)
    return x[~inside]


def _suspjax(params: FuzzyParams, x: np.ndarray, saturate: bool = True) -> np.ndarray:
    y = fuzzy_inference(params, jnp.asarray(x), saturate_inputs=saturate)
    return float(params.output_gain) * np.asarray(y)


def _full_scale(params: FuzzyParams) -> float:
    return float(np.max(np.abs(float(params.output_gain) * np.asarray(params.rule_outputs))))


def _thresholded_reference(params: FuzzyParams, x: np.ndarray) -> np.ndarray:
    """fuzzylite's arithmetic: centre-average over the rules firing at least 1e-6, no
    input clipping (numpy, from the original scaled-unit parameters)."""
    k = len(params.centres)
    scaled = x * np.asarray(params.input_scaling)[None, :]
    w = np.ones((x.shape[0],) + tuple(np.shape(c)[0] for c in params.centres))
    for i in range(k):
        c = np.asarray(params.centres[i])
        s = np.asarray(params.widths[i])
        mu = np.exp(-((scaled[:, i : i + 1] - c[None, :]) ** 2) / (2.0 * s[None, :] ** 2))
        shape = (x.shape[0],) + (1,) * i + (c.shape[0],) + (1,) * (k - 1 - i)
        w = w * mu.reshape(shape)
    w = w.reshape(x.shape[0], -1)
    w = np.where(w >= FUZZYLITE_MACHEPS, w, 0.0)
    y = float(params.output_gain) * np.asarray(params.rule_outputs).reshape(-1)
    return (w @ y) / np.sum(w, axis=1)


# ----------------------------------------------------------------------------- file text


def test_fis_text_structure(system):
    name, params = system
    text = to_fis(params)
    k = params.n_inputs
    n_sets = params.n_sets
    n_rules = int(np.prod(n_sets))
    sections = re.findall(r"^\[(\w+)\]$", text, flags=re.M)
    assert sections == ["System", *[f"Input{i + 1}" for i in range(k)], "Output1", "Rules"]
    system_block = text.split("\n\n")[0].splitlines()
    assert system_block == [
        "[System]",
        "Name='suspjax_flc'",
        "Type='sugeno'",
        "Version=2.0",
        f"NumInputs={k}",
        "NumOutputs=1",
        f"NumRules={n_rules}",
        "AndMethod='prod'",
        "OrMethod='probor'",
        "ImpMethod='prod'",
        "AggMethod='sum'",
        "DefuzzMethod='wtaver'",
    ]
    num_mfs = [int(v) for v in re.findall(r"^NumMFs=(\d+)$", text, flags=re.M)]
    n_out = len({float(params.output_gain) * v for v in np.asarray(params.rule_outputs).flat})
    assert num_mfs == [*n_sets, n_out]
    gauss = re.findall(r"^MF\d+='\w+':'gaussmf',\[(\S+) (\S+)\]$", text, flags=re.M)
    assert len(gauss) == sum(n_sets)
    assert all(float(sigma) > 0 for sigma, _ in gauss)
    const = re.findall(r"^MF\d+='\w+':'constant',\[(\S+)\]$", text, flags=re.M)
    assert len(const) == n_out
    assert [float(v) for v in const] == sorted(float(v) for v in const)
    rules = text.split("[Rules]\n")[1].splitlines()
    assert len(rules) == n_rules
    pattern = re.compile(r"^" + " ".join([r"(\d+)"] * k) + r", (\d+) \(1\) : 1$")
    for line in rules:
        m = pattern.match(line)
        assert m, line
        idx = [int(g) for g in m.groups()]
        assert all(1 <= idx[i] <= n_sets[i] for i in range(k)) and 1 <= idx[k] <= n_out
    # every combination of sets exactly once (full grid)
    assert len({tuple(r.split(",")[0].split()) for r in rules}) == n_rules
    assert text.endswith("\n") and "\n\n\n" not in text


def test_fis_thesis_numbers():
    text = to_fis(thesis_params(), input_names=["susp_deflection", "susp_velocity"])
    assert "Name='susp_deflection'\nRange=[-2.5 2.5]\nNumMFs=5\n" in text
    assert "MF2='NS':'gaussmf',[1 -1.25]" in text
    assert "Name='susp_velocity'\nRange=[-5 5]\n" in text
    assert "MF5='PL':'gaussmf',[1 5]" in text
    assert "Name='force'\nRange=[-15000 15000]\nNumMFs=5\n" in text
    assert "MF1='NL':'constant',[-15000]" in text and "MF3='Z':'constant',[0]" in text
    rules = text.split("[Rules]\n")[1].splitlines()
    # rule_outputs[defl, vel] = Table 5.1 transposed: (defl PL, vel NL) = PL (as printed)
    assert rules[0] == "1 1, 1 (1) : 1"
    assert rules[5 * 4 + 0] == "5 1, 5 (1) : 1"
    anti = to_fis(thesis_params("thesis_antisymmetric")).split("[Rules]\n")[1].splitlines()
    assert anti[5 * 4 + 0] == "5 1, 3 (1) : 1"


def test_fcl_text_structure(system):
    name, params = system
    names = [f"in_{i}" for i in range(params.n_inputs)]
    text = to_fcl(params, name="flc", input_names=names, output_name="u_thesis")
    lines = text.splitlines()
    code = [line for line in lines if not line.startswith("//")]
    assert code[0] == "FUNCTION_BLOCK flc" and code[-1] == "END_FUNCTION_BLOCK"
    assert any("SPEC" in line and "-u_thesis" in line for line in lines if line.startswith("//"))
    closing = {
        "VAR_INPUT": "END_VAR",
        "VAR_OUTPUT": "END_VAR",
        "FUZZIFY": "END_FUZZIFY",
        "DEFUZZIFY": "END_DEFUZZIFY",
        "RULEBLOCK": "END_RULEBLOCK",
    }
    opened, seen = None, []
    for line in code[1:-1]:  # blocks neither nest nor stay open
        word = line.split(" ")[0]
        if word in closing:
            assert opened is None, line
            opened = word
            seen.append(word)
        elif opened is not None and word == closing[opened]:
            opened = None
    assert opened is None
    k = params.n_inputs
    assert seen == ["VAR_INPUT", "VAR_OUTPUT", *["FUZZIFY"] * k, "DEFUZZIFY", "RULEBLOCK"]
    assert re.findall(r"^  (\w+) : REAL;$", text, flags=re.M) == [*names, "u_thesis"]
    fuzzify = re.findall(r"^FUZZIFY (\w+)$", text, flags=re.M)
    assert fuzzify == names
    gauss = re.findall(r"^  TERM (\w+) := Gaussian (\S+) (\S+);$", text, flags=re.M)
    assert len(gauss) == sum(params.n_sets)
    for i, n in enumerate(params.n_sets):
        block = text.split(f"FUZZIFY {names[i]}\n")[1].split("END_FUZZIFY")[0]
        assert re.findall(r"TERM (\w+) :=", block) == list(linguistic_labels(n))
        assert re.match(r"  RANGE := \((\S+) \.\. (\S+)\);", block)
    singletons = re.findall(r"^  TERM (\w+) := (\S+);$", text, flags=re.M)
    values = [float(v) for _, v in singletons]
    assert values == sorted(set(values))
    for line in ("  METHOD : COGS;", "  AND : PROD;", "  ACT : PROD;", "  ACCU : UnboundedSum;"):
        assert line in lines
    rules = [line for line in lines if line.startswith("  RULE ")]
    assert len(rules) == int(np.prod(params.n_sets))
    for r, line in enumerate(rules):
        cond = " and ".join(rf"{n} is \w+" for n in names)
        assert re.fullmatch(rf"  RULE {r + 1} : if {cond} then u_thesis is \w+;", line), line


def test_numbers_round_trip_exactly():
    """The text holds the folded float64 values exactly (c/s, |σ/s|, G·y_r)."""
    params = _tuned()
    fis, fcl = to_fis(params), to_fcl(params)
    for i, s in enumerate(np.asarray(params.input_scaling)):
        c, w = np.asarray(params.centres[i]), np.asarray(params.widths[i])
        order = np.argsort(c / s)
        block = fis.split(f"[Input{i + 1}]\n")[1].split("\n\n")[0]
        pairs = re.findall(r"'gaussmf',\[(\S+) (\S+)\]", block)
        assert [float(m) for _, m in pairs] == list((c / s)[order])
        assert [float(g) for g, _ in pairs] == list((np.abs(w) / abs(s))[order])
        block = fcl.split(f"FUZZIFY input{i + 1}\n")[1].split("END_FUZZIFY")[0]
        pairs = re.findall(r"Gaussian (\S+) (\S+);", block)
        assert [float(m) for m, _ in pairs] == list((c / s)[order])
        assert [float(g) for _, g in pairs] == list((np.abs(w) / abs(s))[order])
    values = sorted(set((137.25 * np.asarray(params.rule_outputs)).ravel().tolist()))
    assert [float(v) for v in re.findall(r"'constant',\[(\S+)\]", fis)] == values
    assert [float(v) for v in re.findall(r"^  TERM \w+ := (\S+);$", fcl, flags=re.M)] == values


def test_folding_negative_scaling_reverses_sets():
    params = _tuned()
    system = exported_system(params)
    s = float(params.input_scaling[1])
    assert s < 0
    c = np.asarray(params.centres[1])
    w = np.asarray(params.widths[1])
    vel = system.inputs[1]
    np.testing.assert_allclose(vel.means, (c / s)[::-1], rtol=1e-15)
    np.testing.assert_allclose(vel.sigmas, (w / abs(s))[::-1], rtol=1e-15)
    assert vel.order == (4, 3, 2, 1, 0)
    assert vel.range == (float(c.max() / s), float(c.min() / s))
    np.testing.assert_allclose(
        system.output_values,
        sorted(137.25 * np.asarray(params.rule_outputs).ravel()),
        rtol=1e-15,
    )


def test_unsaturated_ranges_reach_as_far_as_suspjax():
    params = thesis_params()
    system = exported_system(params, saturate_inputs=False)
    assert system.inputs[0].range == (-2.5 - FAR_INPUT_WIDTHS, 2.5 + FAR_INPUT_WIDTHS)
    custom = exported_system(params, input_ranges=[(-3.0, 3.0), None])
    assert custom.inputs[0].range == (-3.0, 3.0) and custom.inputs[1].range == (-5.0, 5.0)


def test_exported_output_is_minus_the_spec_force():
    """The documented convention: the file's output G·y is −u of a sign='thesis' controller
    (and +u of a sign='spec' one)."""
    params = _tuned()
    x = _points(params)[:20]
    obs = {"susp_deflection": jnp.asarray(x[:, 0]), "susp_velocity": jnp.asarray(x[:, 1])}
    u_thesis, _ = fuzzy_controller(sign="thesis").apply(params, obs, ())
    u_spec, _ = fuzzy_controller(sign="spec").apply(params, obs, ())
    exported = _suspjax(params, x)
    np.testing.assert_allclose(np.asarray(u_thesis), -exported, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(u_spec), exported, rtol=1e-12)


def test_write_files(tmp_path):
    params = _tuned()
    p = write_fis(tmp_path / "sub" / "c.fis", params, name="tuned")
    q = write_fcl(tmp_path / "sub" / "c.fcl", params, name="tuned")
    assert p.read_text() == to_fis(params, name="tuned")
    assert q.read_text() == to_fcl(params, name="tuned")
    assert sorted(f.name for f in (tmp_path / "sub").iterdir()) == ["c.fcl", "c.fis"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"input_names": ["a b", "v"]}, "identifier"),
        ({"input_names": ["if", "v"]}, "reserved"),
        ({"input_names": ["x", "x"]}, "distinct"),
        ({"input_names": ["x"]}, "need 2"),
        ({"output_name": "force", "input_names": ["force", "v"]}, "distinct"),
        ({"name": "2fast"}, "identifier"),
        ({"input_ranges": [(1.0, -1.0), None]}, "lo < hi"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        to_fis(thesis_params(), **kwargs)


def test_zero_scaling_and_non_finite_refused():
    params = thesis_params()
    zero = FuzzyParams(
        params.centres, params.widths, params.rule_outputs, params.output_gain, jnp.zeros(2)
    )
    with pytest.raises(ValueError, match="scaling 0"):
        to_fcl(zero)
    nan = FuzzyParams(
        params.centres, params.widths, params.rule_outputs, jnp.asarray(np.nan), jnp.ones(2)
    )
    with pytest.raises(ValueError, match="non-finite"):
        to_fis(nan)


# ----------------------------------------------------------------------------- fuzzylab


@pytest.fixture(scope="module")
def fuzzylab():
    """fuzzylab, its evalfis made to run under numpy >= 2 (tests/_fuzzy_tools.py)."""
    with fuzzylab_patched() as lab:
        yield lab


def test_fuzzylab_matches_inside(system, fuzzylab, tmp_path):
    name, params = system
    path = write_fis(tmp_path / f"{name}.fis", params)
    x = _points(params)
    fis, got = fuzzylab_eval(fuzzylab, path, x)
    assert fis.Type == "sugeno" and len(fis.Rules) == int(np.prod(params.n_sets))
    want = _suspjax(params, x)
    err = np.max(np.abs(got - want)) / _full_scale(params)
    assert err < RTOL, err


def test_fuzzylab_outside_clipped_to_range_is_saturated(system, fuzzylab, tmp_path):
    """fuzzylab does not clip: it equals suspjax unsaturated; clipped to the exported Range
    (as MATLAB's evalfis does) it equals suspjax's saturated controller."""
    name, params = system
    path = write_fis(tmp_path / f"{name}.fis", params)
    x = _points(params, outside=0.6)
    assert len(x) > 50
    fis, raw = fuzzylab_eval(fuzzylab, path, x)
    scale = _full_scale(params)
    assert np.max(np.abs(raw - _suspjax(params, x, saturate=False))) / scale < RTOL
    lo = np.array([v.Range[0] for v in fis.Inputs])
    hi = np.array([v.Range[1] for v in fis.Inputs])
    _, clipped = fuzzylab_eval(fuzzylab, path, np.clip(x, lo, hi))
    assert np.max(np.abs(clipped - _suspjax(params, x))) / scale < RTOL


# ----------------------------------------------------------------------------- fuzzylite


@pytest.fixture(scope="module")
def fuzzylite():
    return fuzzylite_exe()


@pytest.mark.parametrize("fmt", ["fis", "fcl"])
def test_fuzzylite_matches_inside(system, fuzzylite, fmt, tmp_path):
    name, params = system
    writer = write_fis if fmt == "fis" else write_fcl
    path = writer(tmp_path / f"{name}.{fmt}", params)
    x = _points(params)
    got = fuzzylite_eval(fuzzylite, path, fmt, x, tmp_path)
    scale = _full_scale(params)
    exact = _thresholded_reference(params, x)
    assert np.max(np.abs(got - exact)) / scale < RTOL
    err = np.max(np.abs(got - _suspjax(params, x))) / scale
    assert err < FUZZYLITE_RTOL, err


@pytest.mark.parametrize("fmt", ["fis", "fcl"])
def test_fuzzylite_does_not_clip_inputs(fuzzylite, fmt, tmp_path):
    params = _tuned()
    writer = write_fis if fmt == "fis" else write_fcl
    path = writer(tmp_path / f"c.{fmt}", params)
    x = _points(params, outside=0.3)
    got = fuzzylite_eval(fuzzylite, path, fmt, x, tmp_path)
    scale = _full_scale(params)
    with np.errstate(invalid="ignore"):
        exact = _thresholded_reference(params, x)
    ok = np.isfinite(exact)  # where no rule reaches 1e-6: NaN from a .fis, DEFAULT 0 (FCL)
    assert ok.mean() > 0.5
    if fmt == "fis":
        assert np.all(np.isnan(got[~ok]))
    else:
        assert np.all(got[~ok] == 0.0)
    assert np.max(np.abs(got[ok] - exact[ok])) / scale < RTOL
    saturated = _suspjax(params, x)
    assert np.max(np.abs(got[ok] - saturated[ok])) / scale > 1e-3  # visibly unsaturated
