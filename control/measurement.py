"""What the controller measures, and nothing else (section 3, issue 3).

A real free-floating arm measures its joint angles (the base attitude too: J(q) needs it, e.g.
from a star tracker), the active-joint rates (encoders), the end-effector pose and its rate
directly in the inertial frame (a camera: with the paper's uncertainty, link lengths x 1.1,
nominal forward kinematics would misplace the end-effector by centimetres) and the contact
multiplier lambda (a force sensor, lambda along the constraint normals, f = J_c^T lambda,
eq. 5). It does *not* measure accelerations, base rates or any hidden plant state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pin_dem.errors import DimensionError, PinDemError

Array = NDArray[np.float64]


def _vec(name: str, x: object) -> Array:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise DimensionError(name, (-1,), tuple(a.shape))
    if not np.all(np.isfinite(a)):
        raise PinDemError(f"measurement {name} has non-finite entries: {a}")
    return a


@dataclass(frozen=True)
class Measurement:
    """One sample of the sensors at time ``t`` [s].

    Attributes:
        t: time [s].
        q: joint angles ``q = [q_b, q_m]`` [rad] (base attitude included).
        qdot_m: active-joint rates [rad/s].
        p: end-effector task vector p = [p_u, p_a] (orientation [rad], position [m]).
        pdot: its rate [rad/s, m/s].
        lam: measured contact multiplier lambda (m,), f = J_c^T lambda, eq. (5).
    """

    t: float
    q: Array
    qdot_m: Array
    p: Array
    pdot: Array
    lam: Array

    def __post_init__(self) -> None:
        if not np.isfinite(self.t):
            raise PinDemError(f"measurement time must be finite, got {self.t}")
        object.__setattr__(self, "t", float(self.t))
        for name in ("q", "qdot_m", "p", "pdot", "lam"):
            object.__setattr__(self, name, _vec(name, getattr(self, name)))
        if self.p.shape != self.pdot.shape:
            raise DimensionError("pdot", self.p.shape, self.pdot.shape)
        if self.qdot_m.shape[0] > self.q.shape[0]:
            raise DimensionError("qdot_m", (self.q.shape[0],), self.qdot_m.shape)

    @classmethod
    def trusted(cls, t: float, q: Array, qdot_m: Array, p: Array, pdot: Array,
                lam: Array) -> Measurement:
        """A measurement from a trusted internal source (a simulated plant's sensors) without
        the checks of the constructor: float (k,) arrays, finite, owned by the measurement.
        Users build measurements with ``Measurement(...)``. Controllers skip their per-step
        shape checks for these (see :func:`is_trusted`)."""
        meas = object.__new__(cls)
        setattr_ = object.__setattr__
        setattr_(meas, "_trusted", True)
        setattr_(meas, "t", t)
        setattr_(meas, "q", q)
        setattr_(meas, "qdot_m", qdot_m)
        setattr_(meas, "p", p)
        setattr_(meas, "pdot", pdot)
        setattr_(meas, "lam", lam)
        return meas


def check_measurement(meas: Measurement, nq: int, n_active: int, task_dim: int, m: int) -> None:
    """Shapes of ``meas`` against a model with nq coordinates, n_active joints, m constraints."""
    for name, size in (("q", nq), ("qdot_m", n_active), ("p", task_dim), ("pdot", task_dim),
                       ("lam", m)):
        got = getattr(meas, name).shape
        if got != (size,):
            raise DimensionError(f"measurement.{name}", (size,), got)


def is_trusted(meas: object) -> bool:
    """Whether ``meas`` was built by :meth:`Measurement.trusted` (exact type, flag set).

    ``type()`` and ``vars()`` read no attribute through the object, so a proxy standing in for
    a measurement is never trusted (it is checked field by field instead).
    """
    return type(meas) is Measurement and vars(meas).get("_trusted", False) is True
