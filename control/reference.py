"""Reference trajectories x1^d(t) on the constraint and reference multipliers lambda^d(t).

A :class:`Reference` gives x1^d, its first two derivatives (eq. 9) and a bounded lambda^d(t)
(the force reference f^d = J_c^T(p_a^d) lambda^d, section 2.3). Values are written into the
caller's buffers (``fill``) so the controller's loop does not allocate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem.errors import DimensionError, PinDemError

Array = NDArray[np.float64]


class Reference(ABC):
    """x1^d(t) (r,) with derivatives and lambda^d(t) (m,)."""

    r: int
    m: int

    @abstractmethod
    def fill(self, t: float, x1d: Array, x1d_dot: Array, x1d_ddot: Array, lam_d: Array) -> None:
        """Write x1^d(t) [m], its rate [m/s], acceleration [m/s^2] and lambda^d(t)."""

    def sample(self, t: float) -> tuple[Array, Array, Array, Array]:
        """(x1d, x1d_dot, x1d_ddot, lambda_d) at t, freshly allocated."""
        out = (np.empty(self.r), np.empty(self.r), np.empty(self.r), np.empty(self.m))
        self.fill(t, *out)
        return out


def quintic(t: float, t0: float, tf: float) -> tuple[float, float, float]:
    """Rest-to-rest fifth-degree blend s(t) in [0, 1] with s', s'' = 0 at both ends.

    s = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = (t - t0) / (tf - t0) clipped to [0, 1].
    """
    T = tf - t0
    tau = min(max((t - t0) / T, 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    if tau <= 0.0 or tau >= 1.0:
        return s, 0.0, 0.0
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
    return s, ds, dds


@dataclass(frozen=True)
class QuinticReference(Reference):
    """x1^d(t) = x1_start + (x1_end - x1_start) s(t) with the quintic blend of :func:`quintic`
    over [t0, tf] (the paper: t_f = 3 s), and lambda^d(t) constant or a callable.
    """

    x1_start: Array
    x1_end: Array
    tf: float = 3.0
    t0: float = 0.0
    lambda_d: float | ArrayLike | Callable[[float], ArrayLike] = 0.0
    m: int = 1
    _blend: tuple[tuple[float, float], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a = np.atleast_1d(np.asarray(self.x1_start, dtype=float)).copy()
        b = np.atleast_1d(np.asarray(self.x1_end, dtype=float)).copy()
        if a.shape != b.shape or a.ndim != 1:
            raise DimensionError("x1_end", a.shape, b.shape)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise PinDemError(f"reference end points must be finite, got {a} -> {b}")
        if not (np.isfinite(self.t0) and np.isfinite(self.tf) and self.tf > self.t0):
            raise PinDemError(f"need finite tf > t0, got t0 = {self.t0}, tf = {self.tf}")
        if isinstance(self.m, bool) or not isinstance(self.m, (int, np.integer)) or self.m < 1:
            raise PinDemError(f"reference m (number of multipliers) must be an integer >= 1, "
                              f"got {self.m!r}")
        a.setflags(write=False)
        b.setflags(write=False)
        object.__setattr__(self, "x1_start", a)
        object.__setattr__(self, "x1_end", b)
        #: (x1_start_i, x1_end_i - x1_start_i) per coordinate, as floats for :meth:`fill`
        object.__setattr__(self, "_blend", tuple(zip(a.tolist(), (b - a).tolist(),
                                                     strict=True)))
        if not callable(self.lambda_d):
            lam = np.asarray(self.lambda_d, dtype=float)
            if lam.ndim > 1 or lam.size not in (1, self.m):
                raise DimensionError("lambda_d", (self.m,), tuple(lam.shape))
            if not np.all(np.isfinite(lam)):
                raise PinDemError(f"lambda_d must be finite, got {lam}")
            lam = np.broadcast_to(lam.reshape(-1), (self.m,)).copy()
            lam.setflags(write=False)
            object.__setattr__(self, "lambda_d", lam)

    @property
    def r(self) -> int:  # type: ignore[override]
        """Dimension of x1."""
        return self.x1_start.shape[0]

    def fill(self, t: float, x1d: Array, x1d_dot: Array, x1d_ddot: Array, lam_d: Array) -> None:
        """Quintic blend and lambda^d at t."""
        s, ds, dds = quintic(t, self.t0, self.tf)
        # r is 1 to 3: element-wise in floats (each numpy call costs more than the arithmetic)
        for i, (a, d) in enumerate(self._blend):
            x1d[i] = d * s + a
            x1d_dot[i] = d * ds
            x1d_ddot[i] = d * dds
        if callable(self.lambda_d):
            lam = np.asarray(self.lambda_d(t), dtype=float)
            if lam.size != self.m:
                raise DimensionError("lambda_d(t)", (self.m,), tuple(lam.shape))
            lam_d[:] = lam.reshape(self.m)
        else:
            lam_d[:] = self.lambda_d
