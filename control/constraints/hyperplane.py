r"""Affine constraints: a straight line in the plane (n = 2) and a plane in space (n = 3).

.. math::
    \phi(p_a) = \nu^T (p_a - p_0), \qquad J_c = \nu^T, \qquad
    \sigma(x_1) = x_{2,0} - \nu_2^{-1} \nu_1^T (x_1 - x_{1,0}), \qquad
    \Gamma = -\nu_2^{-1}\nu_1^T \ (constant), \qquad \dot L = 0

The normal ``nu`` is kept as given (not normalised) so that the paper's line
``phi = -y - x + x(0) + y(0)`` has exactly ``J_c = [-1 -1]`` and ``L = [1 -1]^T`` (section 4),
and the multiplier lambda has the paper's scaling.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem.control.constraints.base import Array, Constraint, as_vector, check_partition
from pin_dem.errors import ConstraintError, PartitionError


@dataclass(frozen=True)
class _Hyperplane(Constraint):
    point: Array
    normal: Array
    x1_index: tuple[int, ...]
    n: int = field(init=False)
    m: int = field(init=False, default=1)
    #: x1_index as an index array, and the index of x2 in p_a (derived, set by __post_init__)
    _i1: NDArray[np.intp] = field(init=False, repr=False, compare=False)
    _i2: int = field(init=False, repr=False, compare=False)

    _dim = 0

    def __post_init__(self) -> None:
        d = self._dim
        object.__setattr__(self, "n", d)
        p0 = as_vector(self.point, d, "point").copy()
        nu = as_vector(self.normal, d, "normal").copy()
        if np.linalg.norm(nu) < 1e-12:
            raise ConstraintError(f"normal must be non-zero, got {nu}")
        idx, rest = check_partition(d, 1, self.x1_index)
        if abs(nu[rest[0]]) <= 1e-9 * np.linalg.norm(nu):
            raise PartitionError(p0, f"normal {nu} has no component along x2 = p_a[{rest[0]}]: "
                                     "x2 cannot be solved from x1")
        p0.setflags(write=False)
        nu.setflags(write=False)
        object.__setattr__(self, "point", p0)
        object.__setattr__(self, "normal", nu)
        object.__setattr__(self, "x1_index", idx)
        object.__setattr__(self, "_i1", np.array(idx))
        object.__setattr__(self, "_i2", rest[0])

    @property
    def is_affine(self) -> bool:
        """True: J_c = nu^T and L are constant, H = 0 and Ldot = 0."""
        return True

    def _lift(self, x1: Array, x2_guess: Array | None = None) -> Array:
        """[x1; sigma(x1)] in p_a ordering, unchecked (the arithmetic of :meth:`sigma`)."""
        i1, i2, nu, p0 = self._i1, self._i2, self.normal, self.point
        p = np.empty(self.n)
        p[i1] = x1
        p[i2] = p0[i2] - nu[i1] @ (x1 - p0[i1]) / nu[i2]
        return p

    def phi(self, p_a: ArrayLike) -> Array:
        """Phi = nu^T (p_a - p_0) [m x |nu|], eq. (4)."""
        return self._phi(as_vector(p_a, self.n, "p_a"))

    def _phi(self, p_a: Array) -> Array:
        return np.array([self.normal @ (p_a - self.point)])

    def _jacobian(self, p_a: Array) -> Array:
        return self.normal.reshape(1, -1).copy()

    def hessian(self, p_a: ArrayLike) -> Array:
        """Zero: the constraint is affine."""
        as_vector(p_a, self.n, "p_a")
        return np.zeros((1, self.n, self.n))

    def _hessian(self, p_a: Array) -> Array:
        return np.zeros((1, self.n, self.n))

    def sigma(self, x1: ArrayLike, x2_guess: ArrayLike | None = None) -> Array:
        """Closed form x2 = x2_0 - (nu_1^T (x1 - x1_0)) / nu_2."""
        x1v = as_vector(x1, self.r, "x1")
        i1, i2 = list(self.x1_index), self.x2_index[0]
        return np.array([self.point[i2]
                         - self.normal[i1] @ (x1v - self.point[i1]) / self.normal[i2]])

    def Ldot(self, x1: ArrayLike, x1dot: ArrayLike, p_a: ArrayLike | None = None) -> Array:
        """Zero: L is constant for an affine constraint."""
        as_vector(x1, self.r, "x1")
        as_vector(x1dot, self.r, "x1dot")
        return np.zeros((self.n, self.r))


@dataclass(frozen=True)
class LineConstraint(_Hyperplane):
    """Straight line in the x-y plane through ``point`` [m] with normal ``normal``.

    ``x1_index=(0,)`` takes x1 = x_ef (the paper's choice), ``(1,)`` takes x1 = y_ef.
    """

    x1_index: tuple[int, ...] = (0,)
    _dim = 2

    @classmethod
    def from_direction(cls, point: ArrayLike, direction: ArrayLike,
                       x1_index: tuple[int, ...] = (0,)) -> LineConstraint:
        """Line through ``point`` along ``direction`` (unit normal [-d_y, d_x] / |d|)."""
        d = as_vector(direction, 2, "direction")
        nd = np.linalg.norm(d)
        if nd < 1e-12:
            raise ConstraintError("direction must be non-zero")
        return cls(point=np.asarray(point, float), normal=np.array([-d[1], d[0]]) / nd,
                   x1_index=x1_index)

    @classmethod
    def paper(cls, p_a0: ArrayLike) -> LineConstraint:
        """Section 4: phi = -y - x + x(0) + y(0), J_c = [-1 -1], x1 = x_ef, L = [1 -1]^T."""
        return cls(point=np.asarray(p_a0, float), normal=np.array([-1.0, -1.0]), x1_index=(0,))


@dataclass(frozen=True)
class PlaneConstraint(_Hyperplane):
    """Plane in space (n = 3, m = 1) through ``point`` [m] with normal ``normal``.

    ``x1_index`` defaults to the two coordinates other than the normal's largest component.
    """

    x1_index: tuple[int, ...] = ()
    _dim = 3

    def __post_init__(self) -> None:
        if self.x1_index == ():
            nu = as_vector(self.normal, 3, "normal")
            k = int(np.argmax(np.abs(nu)))
            object.__setattr__(self, "x1_index", tuple(i for i in range(3) if i != k))
        super().__post_init__()
