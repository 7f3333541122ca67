"""A user-given constraint phi(p_a) = 0 with optional Jacobian (eqs. 4-6).

sigma is found by Newton's method on x2 (from a stored guess ``x2_guess`` or the caller's),
Gamma by the implicit-function theorem (base class). Without a user Jacobian, J_c is a
central difference of phi (step ``fd_step``, error O(h^2) ~ 1e-10) and the Hessian a
second-order central difference of phi; with it, the Hessian is a central difference of J_c.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pin_dem.control.constraints.base import Array, Constraint, as_vector, check_partition
from pin_dem.errors import ConstraintError, DimensionError


@dataclass(frozen=True)
class GenericConstraint(Constraint):
    """phi: R^n -> R^m given as a callable; ``jacobian`` optional (m x n callable)."""

    phi_fn: Callable[[Array], ArrayLike]
    n: int
    m: int
    x1_index: tuple[int, ...]
    jacobian: Callable[[Array], ArrayLike] | None = None
    x2_guess: Array | None = None
    fd_step: float = 1e-6
    _hess_step: float = field(default=1e-4, repr=False)

    def __post_init__(self) -> None:
        if not callable(self.phi_fn):
            raise ConstraintError("phi_fn must be callable")
        if self.jacobian is not None and not callable(self.jacobian):
            raise ConstraintError("jacobian must be callable or None")
        idx, _ = check_partition(int(self.n), int(self.m), self.x1_index)
        object.__setattr__(self, "x1_index", idx)
        if self.x2_guess is not None:
            g = as_vector(self.x2_guess, self.m, "x2_guess").copy()
            g.setflags(write=False)
            object.__setattr__(self, "x2_guess", g)
        if not (0 < self.fd_step < 1e-2):
            raise ConstraintError(f"fd_step must be in (0, 1e-2), got {self.fd_step}")

    def phi(self, p_a: ArrayLike) -> Array:
        """phi(p_a) (m,) from the user callable, shape checked."""
        p = as_vector(p_a, self.n, "p_a")
        f = np.atleast_1d(np.asarray(self.phi_fn(p), dtype=float))
        if f.shape != (self.m,):
            raise DimensionError("phi(p_a)", (self.m,), tuple(f.shape))
        if not np.all(np.isfinite(f)):
            raise ConstraintError(f"phi(p_a) is not finite at p_a = {p}: {f}")
        return f

    def _jacobian(self, p_a: Array) -> Array:
        if self.jacobian is not None:
            Jc = np.asarray(self.jacobian(p_a), dtype=float)
            if Jc.ndim == 1 and self.m == 1:
                Jc = Jc.reshape(1, -1)
            if Jc.shape != (self.m, self.n):
                raise DimensionError("J_c(p_a)", (self.m, self.n), tuple(Jc.shape))
            return Jc
        h = self.fd_step * max(1.0, float(np.abs(p_a).max()))
        Jc = np.empty((self.m, self.n))
        for k in range(self.n):
            e = np.zeros(self.n)
            e[k] = h
            Jc[:, k] = (self.phi(p_a + e) - self.phi(p_a - e)) / (2 * h)
        return Jc

    def hessian(self, p_a: ArrayLike) -> Array:
        """H[i, j, k] = d^2 phi_i / dp_j dp_k by central differences (symmetrised)."""
        p = as_vector(p_a, self.n, "p_a")
        h = self._hess_step * max(1.0, float(np.abs(p).max()))
        H = np.empty((self.m, self.n, self.n))
        E = np.eye(self.n) * h
        if self.jacobian is not None:
            for k in range(self.n):
                H[:, :, k] = (self._jacobian(p + E[k]) - self._jacobian(p - E[k])) / (2 * h)
        else:
            f0 = self.phi(p)
            for j in range(self.n):
                for k in range(j, self.n):
                    if j == k:
                        v = (self.phi(p + E[j]) - 2 * f0 + self.phi(p - E[j])) / h**2
                    else:
                        v = (self.phi(p + E[j] + E[k]) - self.phi(p + E[j] - E[k])
                             - self.phi(p - E[j] + E[k]) + self.phi(p - E[j] - E[k])) / (4 * h**2)
                    H[:, j, k] = v
                    H[:, k, j] = v
        return 0.5 * (H + H.transpose(0, 2, 1))

    def sigma(self, x1: ArrayLike, x2_guess: ArrayLike | None = None) -> Array:
        """Newton's method on x2, started from ``x2_guess`` (argument, then the stored one)."""
        guess = x2_guess if x2_guess is not None else self.x2_guess
        return super().sigma(x1, guess)
