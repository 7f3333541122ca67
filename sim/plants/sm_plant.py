"""The free-floating SM plant: the real space manipulator (free-flyer or planar root) with the
constraint fixed in the inertial frame.

The contact force is external to the SM, so it moves the system's centre of mass (CoM):
``m c'' = J_c^T lambda``. The motion relative to the CoM is still the DEM's exactly (barycentric
split: a uniform fictitious field does no work on coordinates that keep the CoM fixed), so
this plant and the DEM plant with ``[plant] com_translation = true`` agree under any contact
force; the pinned DEM plant differs from it by the CoM's translation alone. The controller
still receives DEM-style measurements: base attitude and joint angles, joint rates, and the
end-effector pose and velocity in the inertial frame (camera).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from pin_dem import euler
from pin_dem.sim.plants.base import ConstrainedPlant, Disturbance, PlantOutput
from pin_dem.sm import SMModel


class SMPlant(ConstrainedPlant):
    """Constrained free-floating SM; its state is in Pinocchio SM coordinates."""

    def __init__(self, sm: SMModel, constraint, baumgarte: float = 50.0,
                 disturbance: Disturbance | None = None) -> None:
        super().__init__(sm, constraint, baumgarte, disturbance)
        self.sm = sm
        if sm.planar:
            self._phi_signs, self._phi0 = sm.chain.planar_angle_map()

        self._att_prev: np.ndarray | None = None

    @property
    def vector_space(self) -> bool:
        return False

    def com_positions(self, Q: np.ndarray) -> np.ndarray:
        """The system's CoM [m] (inertial frame, position rows) at logged SM states ``Q``
        (N, nq), from ``pinocchio.centerOfMass`` on the plant's SM model."""
        model, data, nc = self.model, self.model.createData(), self._nc
        return np.array([pin.centerOfMass(model, data, q)[:nc] for q in np.atleast_2d(Q)])

    def reset(self, q: np.ndarray, v: np.ndarray, t: float = 0.0,
              attitude: np.ndarray | None = None) -> None:
        """Set the state. ``attitude`` (the DEM's q_b at this state, e.g. 0.785 + 2 pi) is the
        branch the reported base attitude starts on; by default the one in (-pi, pi]."""
        super().reset(q, v, t)
        self._att_prev = None if attitude is None else np.array(attitude, dtype=float)

    def output(self) -> PlantOutput:
        sm = self.sm
        q_dem, v_dem = sm.dem_state(self.q, self.v)
        # the attitude read from the base orientation wraps at +-pi; the DEM's passive angles
        # do not: unwrap against the previous sample (yaw and roll; pitch stays in +-pi/2)
        nb = 1 if sm.planar else 3
        if self._att_prev is not None:
            q_dem[:nb] -= 2.0 * np.pi * np.round((q_dem[:nb] - self._att_prev) / (2.0 * np.pi))
        self._att_prev = q_dem[:nb].copy()
        J6, oMf = self._sensor_frame()  # the sampling pass's frame (or a sensor pass)
        w_v = J6 @ self.v
        if sm.planar:
            # continuous EE angle: the unwrapped base attitude plus the joint angles
            phi_ef = float(self._phi_signs @ q_dem) + self._phi0
            p = np.array([phi_ef, oMf.translation[0], oMf.translation[1]])
            pdot = np.array([w_v[5], w_v[0], w_v[1]])
        else:
            ang = euler.rotation_to_zyx(oMf.rotation)
            p = np.concatenate([ang, oMf.translation])
            pdot = np.concatenate((euler.rate_matrix_inverse(ang) @ w_v[3:], w_v[:3]))
        n_u = 1 if sm.planar else 3
        return PlantOutput(self.t, q_dem, v_dem[-self.n:], p, pdot, self.lam,
                           self.constraint._phi(p[n_u:]))
