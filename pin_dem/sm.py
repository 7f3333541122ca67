"""The free-floating space manipulator itself: its chain on a free-flyer root (spatial) or a
planar root (chains whose joint axes are all normal to one plane), zero gravity.

Pinocchio conventions: free-flyer ``q = [x, y, z, qx, qy, qz, qw, theta]``, planar
``q = [x, y, cos, sin, theta]``; base velocities are in the base (local) frame. A URDF
``continuous`` joint has two coordinates ``(cos theta, sin theta)`` in Pinocchio's q (and one
in v): :meth:`SMModel.joint_angles` and :meth:`SMModel.set_joint_angles` convert.
The DEM <-> SM state maps assume zero linear momentum with the centre of mass at the origin,
which is the DEM's inertial frame.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from . import euler
from .description import Chain
from .errors import DimensionError
from .rigid import Array, RigidModel


class SMModel(RigidModel):
    """A free-floating space manipulator loaded in Pinocchio."""

    def __init__(self, chain: Chain, urdf: str | None = None) -> None:
        self.planar = chain.planar
        root = pin.JointModelPlanar() if self.planar else pin.JointModelFreeFlyer()
        super().__init__(chain, root, urdf)
        self.n_base = 3 if self.planar else 6
        #: (first index in q, coordinates in q) of each active joint (2 for continuous)
        self._joint_q: list[tuple[int, int]] = []
        for joint in chain.joints:
            jm = self.model.joints[self.model.getJointId(joint.name)]
            self._joint_q.append((int(jm.idx_q), int(jm.nq)))

    def joint_angles(self, q: ArrayLike) -> Array:
        """Active joint angles [rad] (n,) from Pinocchio's q (continuous joints: atan2)."""
        qa = self._q(q)
        return np.array([qa[i] if k == 1 else np.arctan2(qa[i + 1], qa[i])
                         for i, k in self._joint_q])

    def set_joint_angles(self, q: Array, angles: ArrayLike) -> None:
        """Write active joint angles [rad] into Pinocchio's q in place."""
        a = np.asarray(angles, dtype=float)
        if a.shape != (self.n_active,):
            raise DimensionError("joint angles", (self.n_active,), a.shape)
        for (i, k), theta in zip(self._joint_q, a, strict=True):
            if k == 1:
                q[i] = theta
            else:
                q[i], q[i + 1] = np.cos(theta), np.sin(theta)

    @classmethod
    def from_urdf(cls, source: str | os.PathLike[str] | Chain, ee: str | None = None,
                  lock: Mapping[str, float] | None = None) -> SMModel:
        """Load an SM URDF (root link = the spacecraft base), with the joints of ``lock``
        (name -> value [rad or m]) fixed (see :mod:`pin_dem.lock`)."""
        chain, urdf = cls._read(source, ee, lock)
        return cls(chain, urdf)

    # ----------------------------------------------------------------------- queries
    def centroidal_momentum(self, q: ArrayLike, v: ArrayLike) -> tuple[Array, Array]:
        """(linear [kg m/s], angular [kg m^2/s]) momentum at the centre of mass, world axes."""
        h = pin.computeCentroidalMomentum(self.model, self.data, self._q(q), self._v(v))
        return np.array(h.linear), np.array(h.angular)

    def center_of_mass(self, q: ArrayLike) -> Array:
        """System centre of mass in the inertial frame [m]."""
        return np.array(pin.centerOfMass(self.model, self.data, self._q(q)))

    def base_attitude(self, q: ArrayLike) -> Array:
        """Base attitude: planar yaw [rad] (shape (1,)) or ZYX angles (shape (3,))."""
        qa = self._q(q)
        if self.planar:
            return np.array([np.arctan2(qa[3], qa[2])])
        R = pin.Quaternion(qa[3:7]).normalized().toRotationMatrix()
        return euler.rotation_to_zyx(R)

    def ee_position_from_com(self, q: ArrayLike) -> Array:
        """End-effector position relative to the system centre of mass [m] (3,)."""
        qa = self._q(q)
        com = np.array(pin.centerOfMass(self.model, self.data, qa))
        pin.updateFramePlacement(self.model, self.data, self.ee_frame)
        return np.array(self.data.oMf[self.ee_frame].translation) - com

    # ------------------------------------------------------------------- state maps
    def state_from_dem(self, q_dem: ArrayLike, v_dem: ArrayLike) -> tuple[Array, Array]:
        """SM state with the centre of mass at rest at the origin, base attitude and joints as
        the DEM's ``(q_dem, v_dem)``; the base translation and its velocity are what zero linear
        momentum requires."""
        qd = np.asarray(q_dem, dtype=float)
        vd = np.asarray(v_dem, dtype=float)
        nb = 1 if self.planar else 3  # DEM base coordinates: yaw, or ZYX angles
        if qd.shape != (nb + self.n_active,):
            raise DimensionError("q_dem", (nb + self.n_active,), qd.shape)
        if vd.shape != (nb + self.n_active,):
            raise DimensionError("v_dem", (nb + self.n_active,), vd.shape)
        q = self.neutral()
        v = np.zeros(self.nv)
        if self.planar:
            q[2], q[3] = np.cos(qd[0]), np.sin(qd[0])
            v[2] = vd[0]
            v[3:] = vd[1:]
            R = np.array([[q[2], -q[3]], [q[3], q[2]]])
        else:
            Rb = euler.zyx_to_rotation(qd[:3])
            q[3:7] = pin.Quaternion(Rb).coeffs()
            omega_world = euler.rate_matrix(qd[:3]) @ vd[:3]
            v[3:6] = Rb.T @ omega_world
            v[6:] = vd[3:]
        self.set_joint_angles(q, qd[1:] if self.planar else qd[3:])
        # place the CoM at the origin and cancel its velocity with the base translation
        pin.centerOfMass(self.model, self.data, q, v)
        com = np.array(self.data.com[0])
        vcom = np.array(self.data.vcom[0])
        if self.planar:
            q[:2] -= com[:2]
            v[:2] = -R.T @ vcom[:2]
        else:
            q[:3] -= com
            v[:3] = -Rb.T @ vcom
        return q, v

    def dem_state(self, q: ArrayLike, v: ArrayLike) -> tuple[Array, Array]:
        """DEM coordinates (q_b, q_m) and rates of an SM state (inverse of state_from_dem)."""
        qa, va = self._q(q), self._v(v)
        att = self.base_attitude(qa)
        angles = self.joint_angles(qa)
        if self.planar:
            return np.concatenate([att, angles]), np.concatenate([[va[2]], va[3:]])
        Rb = pin.Quaternion(qa[3:7]).normalized().toRotationMatrix()
        rates = np.linalg.solve(euler.rate_matrix(att), Rb @ va[3:6])
        return np.concatenate([att, angles]), np.concatenate([rates, va[6:]])
