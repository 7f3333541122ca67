r"""A constraint on the end-effector position inside a larger p_a (arms with 4 or more joints).

With the base-rooted task coordinates (:mod:`pin_dem.task_coords`) ``p_a = [x, y, z; o]``,
``o`` the held orientation angles and extra joints. The surface acts on the position alone:

.. math::
    \phi(p_a) = \phi_{pos}(p_a[:3]), \quad J_c = [J_{c,pos}\ \ 0], \quad
    x_1 = [x_{1,pos};\ o], \quad x_2 = x_{2,pos}, \quad
    L = \begin{bmatrix} L_{pos} & 0 \\ 0 & I \end{bmatrix}

so ``J_c L = 0`` (eq. 6) holds block by block, the normal position is the only dependent
coordinate and the orientation rows are free coordinates the controller tracks (to their
initial value: the tool held).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pin_dem.control.constraints.base import Array, Constraint, as_vector
from pin_dem.errors import ConstraintError


@dataclass(frozen=True)
class PositionConstraint(Constraint):
    """``inner`` (a constraint on the first ``inner.n`` rows of p_a) in a p_a of size ``n``.

    Attributes:
        inner: the surface on the position rows (e.g. a :class:`PlaneConstraint`).
        n: size of p_a (> inner.n).
    """

    inner: Constraint
    n: int
    m: int = field(init=False)
    x1_index: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        k = self.inner.n
        if not self.n > k:
            raise ConstraintError(f"p_a of size {self.n} must be larger than the position "
                                  f"part {k} of the constraint")
        object.__setattr__(self, "m", self.inner.m)
        object.__setattr__(self, "x1_index", tuple(self.inner.x1_index) + tuple(range(k,
                                                                                   self.n)))

    @property
    def k(self) -> int:
        """Rows of the position part of p_a."""
        return self.inner.n

    @property
    def is_affine(self) -> bool:
        """As ``inner``."""
        return self.inner.is_affine

    def phi(self, p_a: ArrayLike) -> Array:
        """phi_pos(p_a[:k]), eq. (4)."""
        return self.inner.phi(as_vector(p_a, self.n, "p_a")[: self.k])

    def _phi(self, p_a: Array) -> Array:
        return self.inner._phi(p_a[: self.k])

    def _jacobian(self, p_a: Array) -> Array:
        Jc = np.zeros((self.m, self.n))
        Jc[:, : self.k] = self.inner._jacobian(p_a[: self.k])
        return Jc

    def hessian(self, p_a: ArrayLike) -> Array:
        """The inner Hessian in the position block, zero elsewhere."""
        return self._hessian(as_vector(p_a, self.n, "p_a"))

    def _hessian(self, p_a: Array) -> Array:
        Hs = np.zeros((self.m, self.n, self.n))
        k = self.k
        Hs[:, :k, :k] = self.inner._hessian(p_a[:k])
        return Hs

    def sigma(self, x1: ArrayLike, x2_guess: ArrayLike | None = None) -> Array:
        """x2 = sigma_pos(x1[:r_pos]) (the orientation rows do not enter)."""
        x1v = as_vector(x1, self.r, "x1")
        return self.inner.sigma(x1v[: self.inner.r], x2_guess)

    def _lift(self, x1: Array, x2_guess: Array | None = None) -> Array:
        p = np.empty(self.n)
        p[: self.k] = self.inner._lift(x1[: self.inner.r], x2_guess)
        p[self.k:] = x1[self.inner.r:]
        return p

    def Ldot(self, x1: ArrayLike, x1dot: ArrayLike, p_a: ArrayLike | None = None) -> Array:
        """blockdiag(Ldot_pos, 0)."""
        x1v, xd = as_vector(x1, self.r, "x1"), as_vector(x1dot, self.r, "x1dot")
        r_in, k = self.inner.r, self.k
        Ld = np.zeros((self.n, self.r))
        pa = None if p_a is None else as_vector(p_a, self.n, "p_a")[:k]
        Ld[:k, :r_in] = self.inner.Ldot(x1v[:r_in], xd[:r_in], pa)
        return Ld
