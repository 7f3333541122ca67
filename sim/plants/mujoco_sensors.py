"""The sensors of the MuJoCo plant (:mod:`sim.plants.mujoco_plant`), per control period.

What :meth:`sim.plants.sm_plant.SMPlant.output` reads, with the end-effector position and
velocity taken from MuJoCo itself (the sphere centre, ``mj_objectVelocity``): DEM coordinates
``q_dem`` and joint rates from the SM state (as :meth:`pin_dem.sm.SMModel.dem_state`, the
attitude unwrapped against the previous sample), the end-effector orientation from the SM's
kinematics (planar: ``phi_ef = signs @ q_dem + phi_0`` and its rate from the frame Jacobian;
spatial: ZYX angles of the frame's rotation, their rates from MuJoCo's angular velocity) and
phi at the sphere centre. Written with scalar Python where the reference builds small arrays,
and with the very same numpy, Pinocchio and MuJoCo calls wherever a float is computed, so the
readings equal :meth:`~sim.plants.mujoco_reference.MuJoCoReference.output_reference` bit for
bit (``tests/test_mujoco_fast.py``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pin_dem import euler
from pin_dem.sim.plants.base import PlantOutput
from pin_dem.sim.plants.mujoco_model import mujoco

Array = NDArray[np.float64]

_TWO_PI = 2.0 * np.pi
_GEOM = mujoco.mjtObj.mjOBJ_GEOM


_new_output = object.__new__


def _rint(x: float) -> float:
    """``np.round(x)`` of a float (half to even; NaN and inf pass through)."""
    return round(x) if math.isfinite(x) else x


def _zyx_rate_matrix(y: float, p: float) -> list[list[float]]:
    """:func:`pin_dem.euler.rate_matrix` as nested lists (the same scalar math)."""
    cy, sy, cp, sp = math.cos(y), math.sin(y), math.cos(p), math.sin(p)
    return [[0.0, -sy, cy * cp], [0.0, cy, sy * cp], [1.0, 0.0, -sp]]


class MuJoCoSensors:
    """The sensor half of :class:`~sim.plants.mujoco_plant.MuJoCoPlant` (a mixin: the plant
    sets the attributes below and calls :meth:`_init_sensors`)."""

    sm: Any
    n: int
    t: float
    q: Array
    v: Array
    lam: Array
    mj_model: Any
    mj_data: Any
    constraint: Any
    free_flight: bool
    contact_log: list[tuple[float, float, float, float, float]]
    _ee_geom: int
    _ee_xpos: Array
    _vel6: Array
    _contact: tuple[float, float, float]
    _att_list: list[Any] | None = None
    _phi_signs: Array
    _phi0: float
    _phi_now: Array | None
    _vel_now: bool

    def _init_sensors(self) -> None:
        sm = self.sm
        self._planar = bool(sm.planar)
        self._n_u = 1 if self._planar else 3
        self._nc_out = 2 if self._planar else 3
        #: (index in q, nq) of each active joint (revolute: the angle; continuous: cos, sin)
        self._jq = [(int(i), int(k)) for i, k in sm._joint_q]
        #: phi at the sphere centre (the contact check's) is the output's when the constraint
        #: reads the same position rows
        self._phi_shared = int(self.constraint.n) == self._nc_out
        self._yaw_q: Array | None = None  # the state (object) _yaw_v belongs to
        self._yaw_v: Any = 0.0

    def _yaw(self, q: Array, ql: list[float]) -> Any:
        """``arctan2(sin, cos)`` of a planar state's root angle [rad] (numpy's float; once per
        state: the sensors and the next period's map into MuJoCo both read it)."""
        if q is self._yaw_q:
            return self._yaw_v
        yaw = np.arctan2(ql[3], ql[2])
        if not q.flags.writeable:  # the plant's own (frozen) state: kept
            self._yaw_q, self._yaw_v = q, yaw
        return yaw

    def _angles(self, ql: list[float]) -> list[Any]:
        """Active joint angles [rad] (:meth:`pin_dem.sm.SMModel.joint_angles`)."""
        return [ql[i] if k == 1 else np.arctan2(ql[i + 1], ql[i]) for i, k in self._jq]

    @property
    def _att_prev(self) -> Array | None:
        """The previous sample's unwrapped attitude (SMPlant's attribute; kept as a list)."""
        att = self._att_list
        return None if att is None else np.array(att, dtype=float)

    @_att_prev.setter
    def _att_prev(self, value: Array | None) -> None:
        self._att_list = None if value is None else np.asarray(value, dtype=float).tolist()

    def _unwrap(self, att: list[Any]) -> list[Any]:
        """The attitude on the previous sample's branch (yaw and roll), as SMPlant.output:
        ``a - 2 pi round((a - a_prev) / (2 pi))``."""
        prev = self._att_list
        if prev is not None:
            att = [a - _TWO_PI * _rint((a - b) / _TWO_PI) for a, b in zip(att, prev,
                                                                         strict=True)]
        self._att_list = att
        return att

    def _phi_out(self, p_a: Array) -> Array:
        """phi (m,) at the sphere centre ``p_a``, the contact check's when it has it."""
        if self._phi_shared:
            if self._phi_now is None:
                self._eval_phi()  # type: ignore[attr-defined]
            assert self._phi_now is not None
            return self._phi_now
        return self.constraint._phi(p_a)

    def output(self) -> PlantOutput:  # type: ignore[override]
        """The SM plant's sensors, the end-effector position and velocity read from MuJoCo
        (the camera sees the simulator, not Pinocchio's kinematics of the mapped state)."""
        d, g = self.mj_data, self._ee_geom
        q, v = self.q, self.v
        ql = q.tolist()
        J6, oMf = self._sensor_frame()  # type: ignore[attr-defined]
        if not self._vel_now:  # not read by the contact reading of this evaluation
            mujoco.mj_objectVelocity(self.mj_model, d, _GEOM, g, self._vel6, 0)
        w = self._vel6.tolist()
        xp = self._ee_xpos
        if self._planar:
            att = self._unwrap([float(self._yaw(q, ql))])
            q_dem = np.array(att + self._angles(ql))
            qdot_m = v[3:].copy()
            phi_ef = float(self._phi_signs.dot(q_dem)) + self._phi0  # matmul's ddot
            x, y = xp[:2].tolist()
            p = np.array((phi_ef, x, y))
            pdot = np.array(((J6 @ v)[5], w[3], w[4]))
        else:
            Rb = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
            a0 = euler.rotation_to_zyx(Rb).tolist()  # (the DEM's base rates are not read)
            ang = euler.rotation_to_zyx(oMf.rotation).tolist()
            # ZYX rates of MuJoCo's angular velocity of the end-effector
            rates = np.linalg.solve(np.array(_zyx_rate_matrix(ang[0], ang[1])), self._vel6[:3])
            att = self._unwrap(a0)
            q_dem = np.array(att + self._angles(ql))
            qdot_m = v[6:].copy()
            p = np.array(ang + xp.tolist())
            pdot = np.array(rates.tolist() + w[3:6])
        if self.free_flight:  # phi of the placeholder constraint at Pinocchio's position
            nc = self._nc_out
            phi = self.constraint._phi(np.array(oMf.translation[:nc]))
        else:
            phi = self._phi_out(p[self._n_u:])
            f_n, f_t, slip = self._contact
            self.contact_log.append((self.t, self.gap(), f_n, f_t, slip))  # type: ignore
        # the frozen dataclass filled without its per-field __setattr__ (same object)
        out = _new_output(PlantOutput)
        out.__dict__.update(t=self.t, q_dem=q_dem, qdot_m=qdot_m, p=p, pdot=pdot, lam=self.lam,
                            phi=phi)
        return out
