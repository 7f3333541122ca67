"""Small per-process memos: a dict of computed values, emptied when it grows past a bound
(a gain sweep or a campaign asks for the same few keys again and again; a long session that
asks for many never holds more than the bound)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

#: the default bound of a memo's entries
LIMIT = 64


def remember(memo: dict[Any, Any], key: Any, value: T, limit: int = LIMIT) -> T:
    """Store ``value`` under ``key`` (the memo emptied first when it holds more than
    ``limit`` entries) and return it."""
    if len(memo) > limit:
        memo.clear()
    memo[key] = value
    return value


def recall(memo: dict[Any, Any], key: Any, make: Callable[[], T],
           limit: int = LIMIT) -> T:
    """The value kept under ``key``, or ``make()`` computed now and kept
    (:func:`remember`)."""
    got = memo.get(key)
    if got is None:
        got = remember(memo, key, make(), limit)
    return got  # type: ignore[no-any-return]
