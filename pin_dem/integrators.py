"""Fourth-order Runge-Kutta on the configuration manifold of a Pinocchio model.

For vector-space configurations (revolute, spherical-ZYX: the DEM) this is classical RK4 on
``(q, v)``. For Lie-group roots (free-flyer, planar: the SM) it is the Runge-Kutta-Munthe-Kaas
scheme: ``q(t) = q0 (+) Omega(t)`` with ``dOmega/dt = Jr(Omega)^{-1} v``, where ``Jr`` is
Pinocchio's ``dIntegrate`` w.r.t. the increment; RK4 on ``(Omega, v)`` keeps fourth order.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from . import linalg

Array = NDArray[np.float64]
#: acceleration callback a(t, q, v) -> qddot
Accel = Callable[[float, Array, Array], Array]


def is_vector_space(model: pin.Model) -> bool:
    """True when ``integrate(q, v) = q + v`` for this model (nq == nv and no Lie-group joint)."""
    if model.nq != model.nv:
        return False
    return all(j.shortname() not in ("JointModelFreeFlyer", "JointModelSpherical")
               for j in model.joints)


def rk4_step(model: pin.Model, accel: Accel, t: float, q: Array, v: Array,
             dt: float, vector_space: bool | None = None) -> tuple[Array, Array]:
    """One RK4 step of ``qddot = accel(t, q, v)`` from ``(q, v)`` at ``t`` over ``dt`` [s]."""
    if vector_space is None:
        vector_space = is_vector_space(model)
    h = 0.5 * dt
    if vector_space:
        a1 = accel(t, q, v)
        q2, v2 = q + h * v, v + h * a1
        a2 = accel(t + h, q2, v2)
        q3, v3 = q + h * v2, v + h * a2
        a3 = accel(t + h, q3, v3)
        q4, v4 = q + dt * v3, v + dt * a3
        a4 = accel(t + dt, q4, v4)
        q_next = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v_next = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q_next, v_next

    arg1 = pin.ArgumentPosition.ARG1

    def omega_dot(omega: Array, vel: Array) -> Array:
        Jr = pin.dIntegrate(model, q, omega, arg1)
        return linalg.solve(Jr, vel)  # LAPACK dgesv without numpy.linalg's dispatch

    a1 = accel(t, q, v)
    k1 = v
    om2, v2 = h * k1, v + h * a1
    a2 = accel(t + h, pin.integrate(model, q, om2), v2)
    k2 = omega_dot(om2, v2)
    om3, v3 = h * k2, v + h * a2
    a3 = accel(t + h, pin.integrate(model, q, om3), v3)
    k3 = omega_dot(om3, v3)
    om4, v4 = dt * k3, v + dt * a3
    a4 = accel(t + dt, pin.integrate(model, q, om4), v4)
    k4 = omega_dot(om4, v4)
    omega = dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    v_next = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return np.asarray(pin.integrate(model, q, omega)), v_next
