"""Typed, frozen parameter sets: SI unit, bounds and log flag per field; TOML and JSON round trip.

A parameter set is a tree of frozen dataclasses whose leaves are floats or tuples of floats (a shim
stack). Every leaf is declared with :func:`param`, which records its unit, its allowed range and
whether a fit should move it in log space. Leaves are addressed by dotted paths
(``rebound_valve.bleed_area``); tuple entries by an index (``rebound_valve.stack[0]``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from shockid.core.errors import ParameterError
from shockid.core.units import SI_UNIT, parse_quantity

_DIMENSION_OF_UNIT = {unit: dim for dim, unit in SI_UNIT.items()}


def param(default, unit: str, lower: float, upper: float, *, log: bool = True, doc: str = "",
          allow_empty: bool = False):
    """Declare a parameter field: SI ``unit``, inclusive bounds, ``log`` = fit in log space;
    ``allow_empty`` lets a tuple field hold no value (an optional table)."""
    meta = {"unit": unit, "lower": lower, "upper": upper, "log": log, "doc": doc, "allow_empty": allow_empty}
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class FieldSpec:
    """What is known about one scalar parameter: its path, unit, bounds and log flag."""

    name: str
    unit: str
    lower: float
    upper: float
    log: bool
    doc: str


def _is_group(value: Any) -> bool:
    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def iter_fields(tree: Any, prefix: str = "") -> Iterator[tuple[str, Any, dataclasses.Field]]:
    """Yield ``(path, value, field)`` for every leaf of ``tree``, depth first, in declaration order."""
    for f in dataclasses.fields(tree):
        value = getattr(tree, f.name)
        path = f"{prefix}{f.name}"
        if _is_group(value):
            yield from iter_fields(value, path + ".")
        elif "unit" in f.metadata:
            yield path, value, f


def flatten(tree: Any) -> dict[str, float]:
    """Flat ``{path: float}`` of every scalar; tuple entries become ``path[i]``."""
    flat: dict[str, float] = {}
    for path, value, _ in iter_fields(tree):
        if isinstance(value, tuple):
            for i, item in enumerate(value):
                flat[f"{path}[{i}]"] = float(item)
        else:
            flat[path] = float(value)
    return flat


def field_specs(tree: Any) -> dict[str, FieldSpec]:
    """The :class:`FieldSpec` of every scalar in :func:`flatten` order."""
    specs: dict[str, FieldSpec] = {}
    for path, value, f in iter_fields(tree):
        m = f.metadata
        names = [f"{path}[{i}]" for i in range(len(value))] if isinstance(value, tuple) else [path]
        for name in names:
            specs[name] = FieldSpec(name, m["unit"], m["lower"], m["upper"], m["log"], m["doc"])
    return specs


def validate_ranges(tree: Any, prefix: str = "") -> None:
    """Raise :class:`ParameterError` naming the first parameter outside its declared range."""
    for path, value, f in iter_fields(tree, prefix):
        items = value if isinstance(value, tuple) else (value,)
        if isinstance(value, tuple) and not value and not f.metadata.get("allow_empty"):
            raise ParameterError(f"{path} must hold at least one value")
        for i, item in enumerate(items):
            name = f"{path}[{i}]" if isinstance(value, tuple) else path
            lo, hi, unit = f.metadata["lower"], f.metadata["upper"], f.metadata["unit"]
            if not isinstance(item, (int, float)) or isinstance(item, bool) or not math.isfinite(item):
                raise ParameterError(f"{name} = {item!r} is not a finite number ({unit})")
            if not lo <= item <= hi:
                raise ParameterError(f"{name} = {item:g} {unit} is outside its range [{lo:g}, {hi:g}] {unit}")


def with_values(tree: Any, values: dict[str, Any]) -> Any:
    """A copy of ``tree`` with the dotted-path ``values`` changed (and the result validated).

    Every group is rebuilt (and validated) once for all its changes; if that fails, the values are
    set one by one, so that the error names the value that made the set invalid."""
    try:
        changes: dict[str, Any] = {}
        for name, value in values.items():
            _plan_path(tree, name.split("."), value, changes)
        return _apply_changes(tree, changes)
    except ParameterError:
        pass
    for name, value in values.items():
        try:
            changes = {}
            _plan_path(tree, name.split("."), value, changes)
            tree = _apply_changes(tree, changes)
        except ParameterError as err:
            if str(err).startswith(name):
                raise
            raise ParameterError(f"{name}: {err}") from None
    return tree


def _plan_path(tree: Any, parts: list[str], value: Any, changes: dict) -> None:
    """Record ``value`` at ``parts`` in the nested ``changes`` (groups: dicts; a tuple's entries: an
    :class:`_Entries` under the tuple's name) after checking that the path exists in ``tree``."""
    head, rest = parts[0], parts[1:]
    index = None
    if head.endswith("]") and "[" in head:
        head, index_text = head[:-1].split("[", 1)
        index = int(index_text)
    names = {f.name for f in dataclasses.fields(tree)}
    if head not in names:
        raise ParameterError(f"unknown parameter '{head}' (known here: {', '.join(sorted(names))})")
    current = getattr(tree, head)
    if rest:
        if current is None or not _is_group(current):
            raise ParameterError(f"'{head}' is not a parameter group")
        _plan_path(current, rest, value, changes.setdefault(head, {}))
    elif index is not None:
        if not 0 <= index < len(current):
            raise ParameterError(f"{head}[{index}]: index out of range (it holds {len(current)} values)")
        entries = changes.get(head)
        if not isinstance(entries, _Entries):
            entries = changes[head] = _Entries(current if entries is None else entries)
        entries.set(index, value)
    else:
        changes[head] = tuple(float(v) for v in value) if isinstance(current, tuple) else value


class _Entries:
    """A tuple's changed entries (by index) over its current values."""

    def __init__(self, current):
        self.items = [float(v) for v in current]

    def set(self, index: int, value) -> None:
        self.items[index] = float(value)


def _apply_changes(tree: Any, changes: dict) -> Any:
    """``tree`` with the planned ``changes`` (:func:`_plan_path`), each group rebuilt once."""
    new = {}
    for head, change in changes.items():
        if isinstance(change, dict):
            new[head] = _apply_changes(getattr(tree, head), change)
        elif isinstance(change, _Entries):
            new[head] = tuple(change.items)
        else:
            new[head] = change
    return dataclasses.replace(tree, **new)


def to_dict(tree: Any) -> dict[str, Any]:
    """Nested plain dict (JSON-ready); ``None`` groups are left out."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(tree):
        value = getattr(tree, f.name)
        if value is None:
            continue
        out[f.name] = to_dict(value) if _is_group(value) else (list(value) if isinstance(value, tuple) else value)
    return out


def _read_value(raw: Any, spec: dataclasses.Field, path: str) -> Any:
    """A file value in SI, or a string with a unit (``"30 mm"``), as an SI float (or tuple)."""
    dimension = _DIMENSION_OF_UNIT.get(spec.metadata["unit"], "dimensionless")
    if isinstance(raw, list):
        return tuple(_read_value(item, spec, f"{path}[{i}]") for i, item in enumerate(raw))
    if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
        raise ParameterError(f"{path}: expected a number in {spec.metadata['unit']}, got {raw!r}")
    try:
        return parse_quantity(raw, dimension, path)
    except Exception as err:  # InputError from units: restate it as a parameter error
        raise ParameterError(str(err)) from None


def from_dict(cls: type, data: dict[str, Any], prefix: str = "", base: Any = None) -> Any:
    """Build ``cls`` from a nested dict; missing entries keep their defaults, unknown ones are errors.

    Defaults are those of ``base`` when given; a group keeps its own default (a bundled valve), not
    the generic defaults of its class.
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{prefix.rstrip('.') or 'parameters'}: expected a table, got {data!r}")
    fields_by_name = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields_by_name))
    if unknown:
        raise ParameterError(
            f"unknown parameter '{prefix}{unknown[0]}' (known: {', '.join(prefix + n for n in fields_by_name)})"
        )
    kwargs = {} if base is None else {name: getattr(base, name) for name in fields_by_name}
    for name, raw in data.items():
        f = fields_by_name[name]
        group_type = f.metadata.get("group")
        if group_type is not None:
            default = getattr(base, name) if base is not None else _field_default(f)
            kwargs[name] = from_dict(group_type, raw, f"{prefix}{name}.", default)
        else:
            kwargs[name] = _read_value(raw, f, prefix + name)
    try:
        return cls(**kwargs)
    except TypeError as err:
        raise ParameterError(f"{prefix.rstrip('.') or cls.__name__}: {err}") from None


def _field_default(f: dataclasses.Field) -> Any:
    """The default value of a dataclass field (``None`` when it has none)."""
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None if f.default is dataclasses.MISSING else f.default


def group(cls: type, default: Any = dataclasses.MISSING, optional: bool = False):
    """Declare a nested parameter group field (optional groups default to ``None`` = absent)."""
    if optional:
        return field(default=None, metadata={"group": cls, "optional": True})
    return field(default_factory=cls if default is dataclasses.MISSING else (lambda: default),
                 metadata={"group": cls})


def _toml_scalar(value: float) -> str:
    text = repr(float(value))
    return text if ("e" in text or "." in text or "inf" in text) else text + ".0"


def to_toml(tree: Any) -> str:
    """TOML text with one table per group and the unit of each value as a comment."""
    lines: list[str] = []

    def emit(node: Any, table: str) -> None:
        scalars, groups = [], []
        for f in dataclasses.fields(node):
            value = getattr(node, f.name)
            if "group" in f.metadata:
                groups.append((f, value))
            else:
                scalars.append((f, value))
        if scalars:
            if table:
                lines.append(f"\n[{table}]")
            for f, value in scalars:
                text = ("[" + ", ".join(_toml_scalar(v) for v in value) + "]") if isinstance(value, tuple) \
                    else _toml_scalar(value)
                doc = f.metadata.get("doc", "")
                lines.append(f"{f.name} = {text}  # {f.metadata['unit']}" + (f"; {doc}" if doc else ""))
        for f, value in groups:
            name = f"{table}.{f.name}" if table else f.name
            if value is None:
                lines.append(f"\n# [{name}] absent; add the table to enable it "
                             f"(fields: {', '.join(x.name for x in dataclasses.fields(f.metadata['group']))})")
            else:
                emit(value, name)

    emit(tree, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def load(cls: type, path: str | Path) -> Any:
    """Read a parameter set of type ``cls`` from a ``.toml`` or ``.json`` file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ParameterError(f"{path}: cannot read parameter file ({err.strerror})") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        raise ParameterError(f"{path}: not valid {'JSON' if path.suffix.lower() == '.json' else 'TOML'}: {err}") \
            from None
    try:
        return from_dict(cls, data)
    except ParameterError as err:
        raise ParameterError(f"{path}: {err}") from None


def parse_assignments(text: str, tree: Any) -> dict[str, Any]:
    """Parse ``'name=value,name=value'`` (values in SI or with units: ``50psi``, ``0.15mm``; a tuple
    as ``v1;v2;v3``) into ``{name: SI value}``, checking names against ``tree``."""
    units = {path: f.metadata["unit"] for path, _, f in iter_fields(tree)}
    out: dict[str, Any] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, raw = item.partition("=")
        name = name.strip()
        if not sep or not raw.strip():
            raise ParameterError(f"'{item}': expected NAME=VALUE, e.g. gas.charge_pressure=50psi")
        base = name.split("[")[0]
        if base not in units:
            raise ParameterError(f"unknown parameter '{name}' (names as in 'shockid params default', "
                                 "e.g. rebound_valve.bleed_area)")
        dimension = _DIMENSION_OF_UNIT.get(units[base], "dimensionless")
        try:
            values = [parse_quantity(v.strip(), dimension, name) for v in raw.split(";")]
        except Exception as err:  # InputError from units: restate as a parameter error
            raise ParameterError(str(err)) from None
        out[name] = tuple(values) if ";" in raw else values[0]
    return out
