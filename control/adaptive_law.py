r"""Adaptive law for the network weights with projection onto a ball, eq. (22).

Unprojected flow (y = Xi^T L s~2, in R^{sum p_k}):

.. math::
    \dot\Theta_0 = -Z^{-T} \Xi^T L \tilde s_2                          \quad (22)

**Bound.** The paper writes the region as Theta^T Theta <= M_theta (section 3) and the switch
as ||Theta|| = M_theta (eq. 22). We take the norm reading, Omega_Theta = {||Theta||_2 <=
M_theta}; the squared reading is the same set with M_theta replaced by its square root.

**Projection.** On the boundary, when the flow points outward (Theta^T Thetadot_0 > 0),

.. math::
    \dot\Theta = \dot\Theta_0
        - \frac{\Theta^T \dot\Theta_0}{\Theta^T Z^{-1} \Theta} Z^{-1} \Theta,

which is tangent to the sphere (Theta^T Thetadot = 0) and, for Theta* in the ball, adds
-(Theta~^T Theta)(Theta^T Thetadot_0) / (Theta^T Z^{-1} Theta) <= 0 to Theta~^T Z Thetadot,
so it never spoils the Lyapunov derivative. For Z = z I it is exactly the paper's second case,
-Z^{-1} y + Z^{-1} (s~2^T L^T Xi Theta / ||Theta||^2) Theta, and the outward test
Theta^T Thetadot_0 > 0 is the paper's s~2^T L^T Xi Theta < 0. For a non-scalar Z the paper's
formula is not tangent; the form above is the standard (Ioannou-Sun) projection in the Z
metric and reduces to it.

**Discretisation** (controller period dt): explicit Euler of the projected flow, then, when
||Theta|| > M_theta, the projection onto the ball *in the Z metric* (the metric of the
Lyapunov term 1/2 ||Theta~||_Z^2):

.. math::
    \Theta \leftarrow \arg\min_{\|x\| \le M_\theta} (x - \Theta)^T Z (x - \Theta)
      = (Z + \mu I)^{-1} Z\, \Theta, \qquad \|(Z + \mu I)^{-1} Z \Theta\| = M_\theta,

a monotone 1-D root in mu > 0 (safeguarded Newton on 1/||x(mu)|| - 1/M_theta, with the
eigendecomposition of Z computed once). For scalar Z it is the radial map
Theta M_theta / ||Theta||. The projection onto a convex set is non-expansive in its own
metric, so ||Theta|| <= M_theta holds after every step and ||Theta - Theta*||_Z never
increases for Theta* in the ball (the radial map can increase it for a non-scalar Z).
"On the boundary" is ||Theta|| >= (1 - 1e-12) M_theta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem.control import hinf_law
from pin_dem.control.xp import NUMPY
from pin_dem.errors import DimensionError, PinDemError

Array = NDArray[np.float64]


class AdaptiveLawError(PinDemError, ValueError):
    """Adaptation gain or bound is invalid (Z not symmetric positive definite, M_theta <= 0)."""


@dataclass(frozen=True)
class AdaptiveLaw:
    """Projected gradient law of eq. (22).

    Attributes:
        Z: adaptation weight Z = Z^T > 0 (scalar z means z I), Z^{-1} is the learning rate.
        M_theta: radius of the weight ball ||Theta|| <= M_theta.
        n_params: length of Theta (sum p_k).
    """

    n_params: int
    Z: float | Array = 1.0
    M_theta: float = 100.0
    Z_inv: Array | float = field(init=False, repr=False)
    _scalar: bool = field(init=False, repr=False)
    _z_eig: Array = field(init=False, repr=False)    # eigenvalues of Z (ascending)
    _z_vec: Array = field(init=False, repr=False)    # its orthonormal eigenvectors

    def __post_init__(self) -> None:
        if isinstance(self.n_params, bool) or not isinstance(self.n_params, (int, np.integer)):
            raise AdaptiveLawError(f"n_params must be an integer, got {self.n_params!r}")
        if self.n_params < 1:
            raise AdaptiveLawError(f"n_params must be >= 1, got {self.n_params}")
        if not (np.isfinite(self.M_theta) and self.M_theta > 0):
            raise AdaptiveLawError(f"M_theta must be positive, got {self.M_theta}")
        Z = np.asarray(self.Z, dtype=float)
        if Z.ndim == 0:
            if not (np.isfinite(Z) and Z > 0):
                raise AdaptiveLawError(f"Z must be positive, got {float(Z)}")
            object.__setattr__(self, "Z", float(Z))
            object.__setattr__(self, "Z_inv", 1.0 / float(Z))
            object.__setattr__(self, "_scalar", True)
            return
        if Z.shape != (self.n_params, self.n_params):
            raise DimensionError("Z", (self.n_params, self.n_params), Z.shape)
        if not np.allclose(Z, Z.T, rtol=0, atol=1e-12 * np.abs(Z).max()):
            raise AdaptiveLawError("Z must be symmetric")
        try:
            np.linalg.cholesky(Z)
        except np.linalg.LinAlgError:
            raise AdaptiveLawError("Z must be positive definite") from None
        Zi = np.linalg.inv(Z)
        Zi = 0.5 * (Zi + Zi.T)
        Z = Z.copy()
        w, V = np.linalg.eigh(0.5 * (Z + Z.T))
        for a in (Z, Zi, w, V):
            a.setflags(write=False)
        object.__setattr__(self, "Z", Z)
        object.__setattr__(self, "Z_inv", Zi)
        object.__setattr__(self, "_scalar", False)
        object.__setattr__(self, "_z_eig", w)
        object.__setattr__(self, "_z_vec", V)

    def rate(self, Theta: Array, y: Array) -> tuple[Array, bool]:
        """(Thetadot, projected?) for the gradient y = Xi^T L s~2, eq. (22)
        (:func:`control.hinf_law.adaptive_rate`)."""
        d, proj = hinf_law.adaptive_rate(NUMPY, Theta, y, self.Z_inv, self.M_theta,
                                         not self._scalar)
        return d, bool(proj)

    def step(self, Theta: Array, Xi: Array, L: Array, s2: Array, dt: float) -> bool:
        """Advance ``Theta`` in place by one controller period ``dt`` [s].

        Explicit Euler of the projected flow, then the projection onto the ball
        (:func:`control.hinf_law.adaptive_step`). Returns True when the projection (either
        one) acted.
        """
        Th, proj = hinf_law.adaptive_step(
            NUMPY, Theta, Xi, L, s2, dt, self.Z_inv, self.M_theta, not self._scalar,
            None if self._scalar else self.projected_copy)
        Theta[:] = Th
        return bool(proj)

    def projected_copy(self, Theta: Array) -> tuple[Array, bool]:
        """(:meth:`project` applied to a copy of ``Theta``, moved?)."""
        th = Theta.copy()
        return th, self.project(th)

    def project(self, Theta: Array) -> bool:
        """Project ``Theta`` in place onto ||Theta|| <= M_theta in the Z metric (module doc).

        Returns True when it moved ``Theta`` (i.e. ||Theta|| > M_theta on entry).
        """
        M = self.M_theta
        nrm = math.sqrt(float(Theta @ Theta))
        if nrm <= M:
            return False
        if not self._scalar:
            Theta[:] = self._z_projection(Theta, nrm)
            nrm = float(np.sqrt(Theta @ Theta))
        if nrm > M:  # scalar Z (radial map), or a last rounding ulp of the Z projection
            Theta *= M / nrm
        return True

    def _z_projection(self, y: Array, ynorm: float) -> Array:
        """x(mu) = (Z + mu I)^{-1} Z y with ||x(mu)|| = M_theta, for ||y|| > M_theta."""
        z, V, M = self._z_eig, self._z_vec, self.M_theta
        c2 = (V.T @ y) ** 2
        lo, hi = 0.0, float(z[-1]) * (ynorm / M - 1.0)  # ||x(hi)|| <= M (z/(z+mu) <= z_max/..)
        mu = 0.0
        for _ in range(100):
            f = z / (z + mu)
            n2 = float(c2 @ f**2)
            g = 1.0 / np.sqrt(n2) - 1.0 / M          # increasing in mu, nearly linear
            if abs(g) * M <= 1e-14:                   # ||x(mu)|| = M to rounding
                break
            if g < 0.0:
                lo = mu
            else:
                hi = mu
            dn2 = -2.0 * float(c2 @ (f**2 / (z + mu)))   # d ||x||^2 / d mu
            step = -g / (-0.5 * n2**-1.5 * dn2)
            new = mu + step
            if not (lo < new < hi):
                new = 0.5 * (lo + hi)
            done = abs(new - mu) <= 1e-14 * mu or hi - lo <= 1e-14 * hi
            mu = new
            if done:
                break
        return V @ ((z / (z + mu)) * (V.T @ y))

    def initial(self, Theta0: ArrayLike | None = None) -> Array:
        """A fresh weight vector: zeros, or ``Theta0`` (radially projected onto the ball)."""
        if Theta0 is None:
            return np.zeros(self.n_params)
        th = np.array(Theta0, dtype=float).reshape(-1)
        if th.shape != (self.n_params,):
            raise DimensionError("Theta0", (self.n_params,), th.shape)
        if not np.all(np.isfinite(th)):
            raise AdaptiveLawError(f"Theta0 has non-finite entries: {th}")
        nrm = np.linalg.norm(th)
        if nrm > self.M_theta:
            th *= self.M_theta / nrm
        return th
