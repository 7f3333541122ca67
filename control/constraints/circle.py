r"""Circle in the x-y plane (n = 2, m = 1): the simplest constraint whose L depends on x1.

.. math::
    \phi(p_a) = \frac{\|p_a - c\|^2 - \rho^2}{2\rho}, \qquad
    J_c = \frac{(p_a - c)^T}{\rho}, \qquad H = \frac{I_2}{\rho}

so that |J_c| = 1 on the circle and lambda is a force [N] along the outward normal.
With x1 = p_a[i], x2 = p_a[j]: sigma(x1) = c_j + s sqrt(rho^2 - (x1 - c_i)^2) on the branch
s = +-1 and Gamma = -(x1 - c_i) / (x2 - c_j); the partition fails where x2 = c_j.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pin_dem.control.constraints.base import Array, Constraint, as_vector, check_partition
from pin_dem.errors import ConstraintError, PartitionError


@dataclass(frozen=True)
class CircleConstraint(Constraint):
    """Circle of centre ``center`` [m] and radius ``radius`` [m]; ``branch`` = +1 takes the
    half with p_a[x2] > c[x2], -1 the other half.
    """

    center: Array
    radius: float
    branch: int = 1
    x1_index: tuple[int, ...] = (0,)
    n: int = field(init=False, default=2)
    m: int = field(init=False, default=1)

    def __post_init__(self) -> None:
        c = as_vector(self.center, 2, "center").copy()
        c.setflags(write=False)
        object.__setattr__(self, "center", c)
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ConstraintError(f"radius must be positive, got {self.radius}")
        if self.branch not in (1, -1):
            raise ConstraintError(f"branch must be +1 or -1, got {self.branch}")
        idx, _ = check_partition(2, 1, self.x1_index)
        object.__setattr__(self, "x1_index", idx)

    @classmethod
    def through(cls, p_a0: ArrayLike, center: ArrayLike,
                x1_index: tuple[int, ...] = (0,)) -> CircleConstraint:
        """Circle centred at ``center`` passing through ``p_a0``, on p_a0's branch."""
        p = as_vector(p_a0, 2, "p_a0")
        c = as_vector(center, 2, "center")
        j = 1 - x1_index[0]
        return cls(center=c, radius=float(np.linalg.norm(p - c)),
                   branch=1 if p[j] >= c[j] else -1, x1_index=x1_index)

    def phi(self, p_a: ArrayLike) -> Array:
        """Phi = (|p_a - c|^2 - rho^2) / (2 rho) [m], eq. (4)."""
        return self._phi(as_vector(p_a, 2, "p_a"))

    def _phi(self, p_a: Array) -> Array:
        d = p_a - self.center
        return np.array([(d @ d - self.radius**2) / (2.0 * self.radius)])

    def _jacobian(self, p_a: Array) -> Array:
        return ((p_a - self.center) / self.radius).reshape(1, 2)

    def hessian(self, p_a: ArrayLike) -> Array:
        """H = I / rho (constant)."""
        as_vector(p_a, 2, "p_a")
        return self._hessian(p_a)  # type: ignore[arg-type]

    def _hessian(self, p_a: Array) -> Array:
        return (np.eye(2) / self.radius).reshape(1, 2, 2)

    def sigma(self, x1: ArrayLike, x2_guess: ArrayLike | None = None) -> Array:
        """x2 = c_j + branch sqrt(rho^2 - (x1 - c_i)^2)."""
        x = as_vector(x1, 1, "x1")[0]
        i, j = self.x1_index[0], self.x2_index[0]
        h2 = self.radius**2 - (x - self.center[i]) ** 2
        if h2 <= (1e-9 * self.radius) ** 2:
            raise PartitionError(self.join([x], [self.center[j]]),
                                 f"|x1 - c| >= radius: the circle has no (or a vertical) "
                                 f"tangent point at x1 = {x:.6g}")
        return np.array([self.center[j] + self.branch * np.sqrt(h2)])
