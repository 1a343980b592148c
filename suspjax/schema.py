"""A small declarative schema for YAML configs: keys, types, ranges, units, docs.

The same declarations validate a config (:func:`validate`) and generate its
documentation (:func:`markdown`), so the two cannot drift. Errors are
:class:`ConfigError` with the key path (``model.params.sprung_mass``), the value and
what is allowed; unknown keys get the nearest valid name suggested.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Mapping
from typing import Any


class ConfigError(ValueError):
    """A config key is unknown, missing, of the wrong type or out of range."""

    def __init__(self, path: str, value: Any, allowed: str):
        self.path, self.value, self.allowed = path, value, allowed
        super().__init__(f"{path or '<config>'}: got {value!r}; {allowed}")


class _Required:
    def __repr__(self):
        return "required"


REQUIRED = _Required()


@dataclasses.dataclass(frozen=True)
class Key:
    """One scalar (or list-of-scalars) config key."""

    name: str
    kind: str  # "float" | "int" | "bool" | "str" | "list[str]" | "list[float]" | "any"
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    choices: tuple | None = None
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    nullable: bool = False

    def allowed(self, with_unit: bool = True) -> str:
        parts = []
        if self.choices is not None:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        else:
            parts.append(
                {"float": "a number", "int": "an integer", "bool": "true or false"}.get(
                    self.kind, self.kind
                )
            )
        if self.minimum is not None:
            parts.append(f"{'>' if self.exclusive_minimum else '>='} {self.minimum:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        if self.nullable:
            parts.append("or null")
        unit = f" ({self.unit})" if self.unit and with_unit else ""
        return "allowed: " + " ".join(parts) + unit

    def check(self, value: Any, path: str) -> Any:
        if value is None:
            if self.nullable:
                return None
            raise ConfigError(path, value, self.allowed())
        if self.kind in ("float", "int"):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(path, value, self.allowed())
            if self.kind == "int" and not float(value).is_integer():
                raise ConfigError(path, value, self.allowed())
            value = int(value) if self.kind == "int" else float(value)
            if not math.isfinite(value):
                raise ConfigError(path, value, self.allowed() + ", finite")
            if self.minimum is not None and (
                value < self.minimum or (self.exclusive_minimum and value == self.minimum)
            ):
                raise ConfigError(path, value, self.allowed())
            if self.maximum is not None and value > self.maximum:
                raise ConfigError(path, value, self.allowed())
        elif self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(path, value, self.allowed())
        elif self.kind == "str":
            if not isinstance(value, str):
                raise ConfigError(path, value, self.allowed())
        elif self.kind.startswith("list["):
            inner = self.kind[5:-1]
            if not isinstance(value, list | tuple):
                raise ConfigError(path, value, f"allowed: a list of {inner}")
            item_key = dataclasses.replace(self, kind=inner, nullable=False)
            value = tuple(item_key.check(v, f"{path}[{i}]") for i, v in enumerate(value))
            return value
        if self.choices is not None and value not in self.choices:
            raise ConfigError(path, value, self.allowed())
        return value


@dataclasses.dataclass(frozen=True)
class Section:
    """A mapping of known keys and sub-sections."""

    name: str
    keys: tuple = ()
    doc: str = ""
    check: Callable[[dict, str], None] | None = None  # cross-key checks after validation

    def validate(self, data: Any, path: str) -> dict:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(path, data, f"allowed: a mapping with keys {self.names()}")
        known = {k.name: k for k in self.keys}
        for name in data:
            if name not in known:
                hint = difflib.get_close_matches(str(name), list(known), n=1)
                sugg = f"did you mean {hint[0]!r}? " if hint else ""
                raise ConfigError(
                    _join(path, str(name)),
                    data[name],
                    f"unknown key; {sugg}allowed keys: {', '.join(self.names())}",
                )
        out = {}
        for key in self.keys:
            sub = _join(path, key.name)
            if key.name in data:
                out[key.name] = (
                    key.validate(data[key.name], sub)
                    if isinstance(key, Section | Variant | ListOf)
                    else key.check(data[key.name], sub)
                )
            elif isinstance(key, Section):
                out[key.name] = key.validate({}, sub)
            elif isinstance(key, ListOf | Variant):
                if key.default is REQUIRED:
                    raise ConfigError(sub, None, "required key is missing")
                out[key.name] = key.default
            elif key.default is REQUIRED:
                raise ConfigError(sub, None, f"required key is missing; {key.allowed()}")
            else:
                out[key.name] = key.default
        if self.check is not None:
            self.check(out, path)
        return out

    def names(self) -> list[str]:
        return [k.name for k in self.keys]


@dataclasses.dataclass(frozen=True)
class Variant:
    """A mapping whose ``type`` key selects one of several sections."""

    name: str
    variants: Mapping[str, Section]
    default: Any = REQUIRED
    doc: str = ""

    def validate(self, data: Any, path: str) -> dict:
        choices = list(self.variants)
        if not isinstance(data, Mapping):
            raise ConfigError(path, data, f"allowed: a mapping with 'type' one of {choices}")
        kind = data.get("type", None)
        if kind not in self.variants:
            hint = difflib.get_close_matches(str(kind), choices, n=1)
            sugg = f"did you mean {hint[0]!r}? " if hint else ""
            raise ConfigError(_join(path, "type"), kind, f"{sugg}allowed: one of {choices}")
        rest = {k: v for k, v in data.items() if k != "type"}
        return {"type": kind, **self.variants[kind].validate(rest, path)}


@dataclasses.dataclass(frozen=True)
class ListOf:
    """A non-empty list of items validated by ``item``, with unique ``name`` keys."""

    name: str
    item: Section | Variant
    default: Any = REQUIRED
    doc: str = ""
    min_items: int = 1

    def validate(self, data: Any, path: str) -> tuple:
        if not isinstance(data, list | tuple) or len(data) < self.min_items:
            raise ConfigError(path, data, f"allowed: a list of at least {self.min_items} item(s)")
        items = tuple(self.item.validate(v, f"{path}[{i}]") for i, v in enumerate(data))
        names = [it.get("name") for it in items]
        for i, n in enumerate(names):
            if n is not None and names.index(n) != i:
                raise ConfigError(f"{path}[{i}].name", n, "names must be unique in the list")
        return items


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def validate(schema: Section, data: Any) -> dict:
    """Validate ``data`` (parsed YAML) against ``schema``; defaults filled in."""
    return schema.validate(data, "")


# ---------------------------------------------------------------- documentation


def _default_text(key) -> str:
    if isinstance(key, Section):
        return ""
    d = getattr(key, "default", REQUIRED)
    if d is REQUIRED:
        return "required"
    if d is None:
        return "null"
    if isinstance(d, bool):
        return str(d).lower()
    if isinstance(d, tuple):
        return "[" + ", ".join(str(x) for x in d) + "]"
    return f"{d}"


def _rows(section: Section, path: str, out: list[str], titles: list[tuple[str, Section]]):
    for key in section.keys:
        sub = _join(path, key.name)
        if isinstance(key, Section):
            _rows(key, sub, out, titles)
        elif isinstance(key, Variant):
            out.append(
                f"| `{sub}` | mapping with `type` | | required | {key.doc} "
                f"(types: {', '.join(f'`{v}`' for v in key.variants)}) |"
            )
            for vname, vsec in key.variants.items():
                titles.append((f"{sub} (type: {vname})", vsec))
        elif isinstance(key, ListOf):
            out.append(f"| `{sub}` | list | | {_default_text(key)} | {key.doc} |")
            if isinstance(key.item, Variant):
                for vname, vsec in key.item.variants.items():
                    titles.append((f"{sub}[] (type: {vname})", vsec))
            else:
                titles.append((f"{sub}[]", key.item))
        else:
            allowed = key.allowed(with_unit=False).removeprefix("allowed: ")
            out.append(f"| `{sub}` | {allowed} | {key.unit} | {_default_text(key)} | {key.doc} |")


def markdown(schema: Section, title: str) -> str:
    """The schema as Markdown tables: key, allowed values, unit, default, meaning."""
    header = "| key | allowed | unit | default | meaning |\n|---|---|---|---|---|"
    lines = [f"# {title}", "", schema.doc, ""]
    pending: list[tuple[str, Section]] = [("top level", schema)]
    seen = 0
    while seen < len(pending):
        name, section = pending[seen]
        seen += 1
        rows: list[str] = []
        _rows(section, "", rows, pending)
        lines += [f"## {name}", ""]
        if section.doc and seen > 1:
            lines += [section.doc, ""]
        lines += [header, *rows, ""]
    return "\n".join(lines)
