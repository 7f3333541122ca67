r"""The CasADi array namespace of :mod:`control.xp`: the control law of :mod:`control.hinf_law`
traced on ``casadi.SX`` (or ``MX``) symbols, for the compiled period.

This is the only module of :mod:`control` that imports casadi (the optional ``[fast]``
extra); nothing in :mod:`control` imports it at import time. Vectors are CasADi column
vectors (n x 1); an inner product ``dot`` is 1 x 1; ``cond`` builds both branches and selects
with ``if_else`` (a comparison of symbols is a symbol).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np


class CasadiNamespace:
    """:class:`control.xp.ArrayNamespace` on CasADi symbols (``SX`` by default)."""

    def __init__(self, sym: Any = ca.SX) -> None:
        self.name = f"casadi.{sym.__name__}"
        self._sym = sym

    @staticmethod
    def asarray(a: Any) -> Any:
        """A numpy constant as a CasADi ``DM``; a symbol or a float as itself."""
        return ca.DM(a) if isinstance(a, np.ndarray) else a

    @staticmethod
    def solve(A: Any, b: Any) -> Any:
        return ca.solve(A, b)

    @staticmethod
    def tanh(x: Any) -> Any:
        return ca.tanh(x)

    @staticmethod
    def sqrt(x: Any) -> Any:
        return ca.sqrt(x)

    @staticmethod
    def dot(a: Any, b: Any) -> Any:
        return ca.dot(a, b)

    @staticmethod
    def concat(parts: Sequence[Any]) -> Any:
        return ca.vertcat(*parts)

    @staticmethod
    def hstack(parts: Sequence[Any]) -> Any:
        return ca.horzcat(*parts)

    def zeros(self, rows: int, cols: int | None = None) -> Any:
        return self._sym.zeros(rows, 1 if cols is None else cols)

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        return ca.fmax(a, b)

    @staticmethod
    def minimum(a: Any, b: Any) -> Any:
        return ca.fmin(a, b)

    @staticmethod
    def where(c: Any, a: Any, b: Any) -> Any:
        """Item by item: a where c, else b."""
        return ca.if_else(c, a, b)

    @staticmethod
    def logical_and(a: Any, b: Any) -> Any:
        return ca.logic_and(a, b)

    @staticmethod
    def cond(c: Any, if_true: Callable[[], Any], if_false: Callable[[], Any]) -> Any:
        """Both branches built, one selected: ``if_else`` (item by item for tuples; a bool
        becomes 0 or 1)."""
        a, b = if_true(), if_false()
        if isinstance(a, tuple):
            return tuple(ca.if_else(c, float(u) if isinstance(u, bool) else u,
                                    float(v) if isinstance(v, bool) else v)
                         for u, v in zip(a, b, strict=True))
        return ca.if_else(c, a, b)

    def blockdiag_rows(self, h: Any, offsets: Sequence[int]) -> Any:
        """blockdiag(h[o_0:o_1]^T, ..., h[o_{n-1}:o_n]^T) (n, o_n)."""
        n = len(offsets) - 1
        out = self._sym.zeros(n, offsets[-1])
        for k in range(n):
            out[k, offsets[k]:offsets[k + 1]] = h[offsets[k]:offsets[k + 1]].T
        return out

    def __repr__(self) -> str:
        return f"<array namespace {self.name}>"


#: the compiled period's namespace
CASADI = CasadiNamespace(ca.SX)
