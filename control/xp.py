r"""The array namespace the control law is written over: numpy evaluates it, CasADi traces it.

The law (:mod:`control.hinf_law`) is written once, against the handful of operations below,
the way Pinocchio templates its algorithms on the scalar type. Arithmetic, ``@``, ``.T`` and
slicing are the arrays' own (numpy arrays and ``casadi.SX``/``MX`` both support them, and mix
with each other: ``ndarray @ SX`` is an ``SX``); the namespace supplies what differs:

- ``asarray(a)``: numpy: ``a`` itself; CasADi: a numpy constant as ``DM``;
- ``solve(A, b)``: LAPACK ``dgesv`` (or ``numpy.linalg.solve``); ``casadi.solve``;
- ``tanh``, ``sqrt``: ``numpy.tanh``, ``math.sqrt``; ``casadi.tanh``, ``casadi.sqrt``;
- ``dot(a, b)``: ``numpy.dot`` (a float); ``casadi.dot`` (1 x 1);
- ``concat(parts)``: ``numpy.concatenate``; ``casadi.vertcat``; ``hstack(parts)``:
  ``numpy.column_stack``; ``casadi.horzcat`` (matrices side by side);
- ``zeros(rows, cols)``: ``numpy.zeros``; ``SX.zeros``;
- ``maximum``, ``minimum``: ``numpy.maximum``, ``numpy.minimum``; ``casadi.fmax``, ``fmin``;
- ``where(c, a, b)``, ``logical_and``: item by item, ``numpy.where``, ``numpy.logical_and``;
  ``casadi.if_else``, ``casadi.logic_and``;
- ``cond(c, f, g)``: ``f() if c else g()``; ``if_else(c, f(), g())``;
- ``blockdiag_rows(h, offsets)``: the rows h[o_k:o_k+1]^T on the block diagonal (Xi, eq. 12).

``cond`` takes its branches as callables: numpy evaluates only the branch taken (no 0 / 0 in
the branch not taken, no time spent on it), CasADi builds both and selects, the way
``jax.lax.cond`` does. Two numpy namespaces: :data:`NUMPY` (the controller's fast step: 2x2
systems by Cramer's rule, larger ones by one ``dgesv`` call, :mod:`pin_dem.linalg`) and
:data:`NUMPY_REFERENCE` (``numpy.linalg.solve``: the slow, clear twin of ``step_reference``).
This module does not import casadi; :mod:`control.xp_casadi` does, and only it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from pin_dem import linalg


class ArrayNamespace(Protocol):
    """The operations :mod:`control.hinf_law` needs beyond arithmetic, ``@``, ``.T`` and
    slicing (module doc)."""

    name: str

    def asarray(self, a: Any) -> Any: ...
    def solve(self, A: Any, b: Any) -> Any: ...
    def tanh(self, x: Any) -> Any: ...
    def sqrt(self, x: Any) -> Any: ...
    def dot(self, a: Any, b: Any) -> Any: ...
    def concat(self, parts: Sequence[Any]) -> Any: ...
    def hstack(self, parts: Sequence[Any]) -> Any: ...
    def zeros(self, rows: int, cols: int | None = None) -> Any: ...
    def maximum(self, a: Any, b: Any) -> Any: ...
    def minimum(self, a: Any, b: Any) -> Any: ...
    def where(self, c: Any, a: Any, b: Any) -> Any: ...
    def logical_and(self, a: Any, b: Any) -> Any: ...
    def cond(self, c: Any, if_true: Callable[[], Any], if_false: Callable[[], Any]) -> Any: ...
    def blockdiag_rows(self, h: Any, offsets: Sequence[int]) -> Any: ...


def _zeros(rows: int, cols: int | None = None) -> Any:
    return np.zeros(rows if cols is None else (rows, cols))


def _cond(c: Any, if_true: Callable[[], Any], if_false: Callable[[], Any]) -> Any:
    return if_true() if c else if_false()


def _identity(a: Any) -> Any:
    return a


#: per (offsets), the flat indices of the diagonal blocks of an (n, offsets[-1]) matrix
_BLOCKS: dict[tuple[int, ...], np.ndarray] = {}


def _blockdiag_rows(h: Any, offsets: Sequence[int]) -> Any:
    """blockdiag(h[o_0:o_1]^T, ..., h[o_{n-1}:o_n]^T) (n, o_n): row k holds block k."""
    key = tuple(offsets)
    idx = _BLOCKS.get(key)
    n, total = len(key) - 1, key[-1]
    if idx is None:
        rows = np.repeat(np.arange(n), np.diff(key))
        idx = _BLOCKS[key] = rows * total + np.arange(total)
    out = np.zeros((n, total))
    out.put(idx, h)
    return out


class NumpyNamespace:
    """:class:`ArrayNamespace` on numpy arrays; ``solve`` is the one choice (module doc)."""

    def __init__(self, name: str, solve: Callable[[Any, Any], Any]) -> None:
        # the numpy functions themselves (no wrapper: a call costs what numpy's costs)
        F = Callable[..., Any]
        self.name = name
        self.solve: F = solve
        self.asarray: F = _identity
        self.tanh: F = np.tanh
        self.sqrt: F = math.sqrt
        self.dot: F = np.dot
        self.concat: F = np.concatenate
        self.hstack: F = np.column_stack
        self.zeros: F = _zeros
        self.maximum: F = np.maximum
        self.minimum: F = np.minimum
        self.where: F = np.where
        self.logical_and: F = np.logical_and
        self.cond: F = _cond
        self.blockdiag_rows: F = _blockdiag_rows

    def __repr__(self) -> str:
        return f"<array namespace {self.name}>"


#: the fast step's numpy (small systems in closed form or one LAPACK call)
NUMPY = NumpyNamespace("numpy", linalg.solve)
#: the clear twin's numpy (``numpy.linalg.solve``, checked)
NUMPY_REFERENCE = NumpyNamespace("numpy-reference", np.linalg.solve)
