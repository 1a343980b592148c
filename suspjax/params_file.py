"""``params.json``: every controller's parameters as ``python -m suspjax.tune`` writes them,
and read back into a controller (a config entry's ``params_from``).

The file maps controller names to ``{"type", "params", ...}``: ``params`` is the
controller's parameter pytree as nested JSON (a dataclass or named tuple as a mapping of
its fields, a tuple as a list, an array as nested lists, in the constrained units the
controller uses: metres, newtons, ...), and ``vehicle``, where present, holds the vehicle
rates that the tuning changed (a tuned passive suspension's springs and dampers).

Reading needs the structure of the controller it goes into (:func:`params_like`): the
values replace its parameters leaf by leaf, and any difference in structure or shape is
refused by name, so that a file from another preset, preview window or model cannot be
loaded into a controller it does not fit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from suspjax.schema import ConfigError


def to_json(value: Any) -> Any:
    """A parameter pytree (or a vehicle) as nested JSON values: dataclasses and named
    tuples as mappings of their fields, tuples as lists, arrays as (nested) lists."""
    if dataclasses.is_dataclass(value):
        return {f.name: to_json(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if hasattr(value, "_asdict"):
        return {k: to_json(v) for k, v in value._asdict().items()}
    if isinstance(value, tuple | list):
        return [to_json(v) for v in value]
    arr = np.asarray(value)
    return arr.tolist() if arr.ndim else float(arr)


def file_digest(data: bytes) -> str:
    """SHA-256 (hex) of a file's bytes, as ``params_from.sha256`` pins it."""
    return hashlib.sha256(data).hexdigest()


def read_entry(
    file: str | Path, controller: str, sha256: str | None, path: str, given: str | None = None
) -> dict:
    """The entry ``controller`` of the params file ``file``, after checking the file's
    SHA-256 against ``sha256`` (when given). ``path`` is the config key reported in errors
    (``controllers[2].params_from``), ``given`` the file as the config wrote it."""
    shown = str(file) if given is None else given
    try:
        data = Path(file).read_bytes()
    except OSError as err:
        where = "" if shown == str(file) else f" (found from the config as {str(file)!r})"
        raise ConfigError(
            f"{path}.file", shown, f"cannot be read ({err.strerror}){where}"
        ) from None
    digest = file_digest(data)
    if sha256 is not None and sha256.lower() != digest:
        raise ConfigError(
            f"{path}.sha256",
            sha256,
            f"the file {str(file)!r} has SHA-256 {digest}: it changed since it was pinned "
            "(use the new digest, or null to accept any content)",
        )
    try:
        saved = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"{path}.file", shown, f"is not valid JSON ({err})") from None
    if not isinstance(saved, dict) or not all(isinstance(v, dict) for v in saved.values()):
        raise ConfigError(
            f"{path}.file",
            shown,
            "is not a params.json (a mapping of controller names to their entries)",
        )
    if controller not in saved:
        raise ConfigError(
            f"{path}.controller",
            controller,
            f"no such controller in {str(file)!r}; it has: {', '.join(saved) or 'none'}",
        )
    entry = saved[controller]
    if "params" not in entry or "type" not in entry:
        raise ConfigError(
            f"{path}.controller", controller, f"its entry in {str(file)!r} has no type or params"
        )
    return {**entry, "sha256": digest}


def params_like(template: Any, data: Any, where: str = "params", finite_in=None) -> Any:
    """``data`` (what :func:`to_json` wrote) as a pytree of ``template``'s structure, each
    leaf in the template leaf's dtype. Raises ``ValueError`` naming the first place
    (``params.centres[0]``) where the two differ in structure or shape, or where a value
    is not a finite number (in the leaf's dtype and in ``finite_in``, the simulation's
    dtype, when given: 1e39 is a float64 but not a float32)."""
    if dataclasses.is_dataclass(template) or hasattr(template, "_asdict"):
        names = (
            [f.name for f in dataclasses.fields(template)]
            if dataclasses.is_dataclass(template)
            else list(template._fields)
        )
        if not isinstance(data, dict) or set(data) != set(names):
            got = sorted(data) if isinstance(data, dict) else type(data).__name__
            raise ValueError(f"{where} has {got}; this controller's has {sorted(names)}")
        values = {
            n: params_like(getattr(template, n), data[n], f"{where}.{n}", finite_in) for n in names
        }
        if dataclasses.is_dataclass(template):
            return dataclasses.replace(template, **values)
        return type(template)(**values)
    if isinstance(template, tuple | list):
        if not isinstance(data, list) or len(data) != len(template):
            got = f"{len(data)} items" if isinstance(data, list) else type(data).__name__
            raise ValueError(f"{where} has {got}; this controller's has {len(template)} items")
        return type(template)(
            params_like(t, d, f"{where}[{i}]", finite_in)
            for i, (t, d) in enumerate(zip(template, data, strict=True))
        )
    import jax.numpy as jnp

    bad = _not_a_number(data)
    if bad is not _NONE:
        raise ValueError(f"{where} holds {json.dumps(bad)}, not a number")
    try:
        value = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{where} is not an array of finite numbers: {data!r}") from None
    if value.shape != np.shape(template):
        raise ValueError(
            f"{where} has shape {value.shape}; this controller's has {np.shape(template)}"
        )
    own = np.float64 if isinstance(template, float) else jnp.result_type(template)
    for dtype in (np.dtype(own),) + (() if finite_in is None else (np.dtype(finite_in),)):
        with np.errstate(over="ignore"):
            if not np.all(np.isfinite(value.astype(dtype))):
                raise ValueError(f"{where} holds a value that is not finite in {dtype.name}")
    if isinstance(template, float):  # a dataclass default (fuzzy PD): keep it a Python float
        return float(value)
    if getattr(template, "weak_type", False) and value.ndim == 0:
        # A scalar built from a Python number (a skyhook's c_sky): weakly typed, as the
        # configured one is, so that both run the same compiled program.
        return jnp.asarray(float(value))
    return jnp.asarray(value, dtype=jnp.result_type(template))


_NONE = object()


def _not_a_number(data: Any) -> Any:
    """The first leaf of nested lists that is not an int or a float (a bool, a string,
    null, a mapping), or ``_NONE``."""
    if isinstance(data, list):
        for d in data:
            bad = _not_a_number(d)
            if bad is not _NONE:
                return bad
        return _NONE
    return _NONE if isinstance(data, int | float) and not isinstance(data, bool) else data


def check_values(kind: str, params: Any, where: str = "params") -> None:
    """Refuse loaded values that the config's keys could not hold, or that the family's
    tuning cannot start from: a fuzzy controller's widths must be > 0 (a Gaussian of width
    0 divides by zero) and its centres strictly increasing (its tuning parameterises the
    gaps); a skyhook's c_sky >= 0; a fuzzy PD's scaling factors and force limit > 0 and its
    gain ranges 0 <= min <= max. ``params``: the base controller's (no preview wrapper)."""
    if kind == "fuzzy":
        for i, (c, w) in enumerate(zip(params.centres, params.widths, strict=True)):
            if not np.all(np.asarray(w) > 0):
                raise ValueError(f"{where}.widths[{i}] has a width <= 0: {np.asarray(w).tolist()}")
            if not np.all(np.diff(np.asarray(c)) > 0):
                raise ValueError(
                    f"{where}.centres[{i}] is not strictly increasing: {np.asarray(c).tolist()}"
                )
    elif kind == "skyhook":
        if not float(params.sky_damping) >= 0:
            raise ValueError(f"{where}.sky_damping is < 0: {float(params.sky_damping)}")
    elif kind == "fuzzy_pd":
        for name in ("psf", "dsf", "force_limit"):
            if not float(getattr(params, name)) > 0:
                raise ValueError(f"{where}.{name} is not > 0: {float(getattr(params, name))}")
        for lo, hi in (("kp_min", "kp_max"), ("kd_min", "kd_max")):
            a, b = float(getattr(params, lo)), float(getattr(params, hi))
            if not 0 <= a <= b:
                raise ValueError(f"{where}.{lo}, {hi} are not 0 <= {lo} <= {hi}: {a}, {b}")


def vehicle_like(vehicle: Any, data: Any, where: str = "vehicle") -> Any:
    """``vehicle`` with the spring and damper rates in ``data`` (a mapping of its field
    names to numbers > 0, what ``params.json`` keeps of a tuned passive suspension or
    skyhook) replaced; any other vehicle parameter is refused."""
    from suspjax.parameterise import vehicle_rates

    if not isinstance(data, dict):
        raise ValueError(f"{where} is not a mapping of vehicle parameters: {data!r}")
    rates = {name for names in vehicle_rates(vehicle) for name in names}
    unknown = sorted(set(data) - rates)
    if unknown:
        raise ValueError(
            f"{where} has {unknown}; allowed are this model's spring and damper rates: "
            + ", ".join(sorted(rates))
        )
    changes = {}
    for name, value in data.items():
        number = isinstance(value, int | float) and not isinstance(value, bool)
        try:
            value = float(value) if number else math.nan
        except OverflowError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{where}.{name} is not a finite number > 0: {data[name]!r}")
        changes[name] = value
    return dataclasses.replace(vehicle, **changes)


__all__ = [
    "check_values",
    "file_digest",
    "params_like",
    "read_entry",
    "to_json",
    "vehicle_like",
]
