"""Plain data (a parsed TOML table) into the frozen dataclasses of a scenario's sections.

Each value is checked against its field's type hint (numbers finite, lists of numbers, true or
false); unknown keys, keys replaced by newer ones (a class's ``REPLACED``) and wrong types raise
:class:`~pin_dem.errors.ScenarioError` naming the key (``section.key``); each built section
then checks its own values (its ``validate(key)``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from typing import Any

from pin_dem.errors import ScenarioError


def positive(key: str, value: float) -> None:
    """Raise :class:`~pin_dem.errors.ScenarioError` on ``key`` unless ``value > 0``."""
    if not value > 0:
        raise ScenarioError(key, f"must be positive, got {value!r}")


def merged(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated with ``update``, recursing into the tables both have."""
    out = dict(base)
    for k, v in update.items():
        out[k] = merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) \
            else v
    return out


@functools.cache
def _origin_args(hint: Any) -> tuple[Any, tuple[Any, ...]]:
    """``typing.get_origin`` and ``typing.get_args`` of a field's hint (once per hint)."""
    return typing.get_origin(hint), typing.get_args(hint)


def _coerce(key: str, value: Any, hint: Any) -> Any:
    origin, args = _origin_args(hint)
    if origin is tuple:
        if args[0] is float and type(value) in (tuple, list) and \
                all(type(v) is float for v in value) and all(map(math.isfinite, value)):
            return tuple(value)  # finite Python floats already: what the loop below gives
        if not isinstance(value, (list, tuple)):
            value = [value] if isinstance(value, (int, float)) and not isinstance(value, bool) \
                else value
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(key, f"expected a list of numbers, got {type(value).__name__}")
        inner = args[0]
        return tuple(_coerce(f"{key}[{i}]", v, inner) for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(key, f"expected true or false, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(key, f"expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ScenarioError(key, f"must be finite, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(key, f"expected an integer, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(key, f"expected a string, got {value!r}")
        return value
    return value


@functools.cache
def _fields_of(cls: type) -> tuple[dict[str, Any], frozenset[str]]:
    """(type hints, field names) of a config class (resolved once: a campaign builds a
    scenario per trial)."""
    return typing.get_type_hints(cls), frozenset(f.name for f in dataclasses.fields(cls))


def _check_keys(cls: type, data: dict[str, Any], prefix: str) -> None:
    """Refuse the keys of ``data`` that ``cls`` replaced or does not have."""
    hints, names = _fields_of(cls)
    replaced = getattr(cls, "REPLACED", {})
    for name in sorted(set(data) & set(replaced)):
        raise ScenarioError(f"{prefix}.{name}" if prefix else name, replaced[name])
    unknown = sorted(set(data) - names)
    if unknown:
        raise ScenarioError(f"{prefix}.{unknown[0]}" if prefix else unknown[0],
                            f"unknown key (allowed: {sorted(names)})")


def build_section(cls: type, data: dict[str, Any], prefix: str) -> Any:
    """An instance of the dataclass ``cls`` from the table ``data`` (nested sections built
    recursively), validated; ``prefix`` is the key of the table in error messages ("" at
    the top)."""
    if not isinstance(data, dict):
        raise ScenarioError(prefix, f"expected a table, got {type(data).__name__}")
    _check_keys(cls, data, prefix)
    hints, _ = _fields_of(cls)
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        hint = hints[name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            kwargs[name] = build_section(hint, value, key)
        else:
            kwargs[name] = _coerce(key, value, hint)
    obj = cls(**kwargs)
    if hasattr(obj, "validate"):
        obj.validate(prefix)
    return obj


def updated_section(current: Any, data: dict[str, Any], prefix: str) -> Any:
    """``build_section(type(current), merged(asdict(current), data), prefix)`` of a built
    section, without reading back the values it keeps: only the keys of ``data`` are checked
    and coerced (nested tables merged into the current nested sections, recursively); the
    rest were when ``current`` was built, and coercing them again gives them back as they
    are (the fields hold immutable numbers, strings and tuples). The result runs the
    constructor and its own ``validate``, every cross-key check, as a built section does."""
    cls: Any = type(current)
    _check_keys(cls, data, prefix)
    hints, _ = _fields_of(cls)
    kwargs = {}
    for name in [n for n in hints if n in data]:  # field order: the first error is the same
        value = data[name]
        key = f"{prefix}.{name}" if prefix else name
        hint = hints[name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            kwargs[name] = updated_section(getattr(current, name), value, key) \
                if isinstance(value, dict) else build_section(hint, value, key)
        else:
            kwargs[name] = _coerce(key, value, hint)
    obj = dataclasses.replace(current, **kwargs)
    if hasattr(obj, "validate"):
        obj.validate(prefix)
    return obj
