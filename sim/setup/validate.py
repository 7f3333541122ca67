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


def _coerce(key: str, value: Any, hint: Any) -> Any:
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            value = [value] if isinstance(value, (int, float)) and not isinstance(value, bool) \
                else value
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(key, f"expected a list of numbers, got {type(value).__name__}")
        inner = typing.get_args(hint)[0]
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


def build_section(cls: type, data: dict[str, Any], prefix: str) -> Any:
    """An instance of the dataclass ``cls`` from the table ``data`` (nested sections built
    recursively), validated; ``prefix`` is the key of the table in error messages ("" at
    the top)."""
    if not isinstance(data, dict):
        raise ScenarioError(prefix, f"expected a table, got {type(data).__name__}")
    hints, names = _fields_of(cls)
    replaced = getattr(cls, "REPLACED", {})
    for name in sorted(set(data) & set(replaced)):
        raise ScenarioError(f"{prefix}.{name}" if prefix else name, replaced[name])
    unknown = sorted(set(data) - names)
    if unknown:
        raise ScenarioError(f"{prefix}.{unknown[0]}" if prefix else unknown[0],
                            f"unknown key (allowed: {sorted(names)})")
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
