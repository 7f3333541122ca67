"""The DEM plant (default): the DEM itself, end-effector on the constraint."""

from __future__ import annotations

import numpy as np

from pin_dem import euler
from pin_dem.dem import DEMModel

from .base import ConstrainedPlant, Disturbance, PlantOutput


class DEMPlant(ConstrainedPlant):
    """Constrained DEM; its state is in DEM coordinates ``q = [q_b, q_m]``."""

    def __init__(self, dem: DEMModel, constraint, baumgarte: float = 50.0,
                 disturbance: Disturbance | None = None) -> None:
        super().__init__(dem, constraint, baumgarte, disturbance)
        self.dem = dem

    @property
    def vector_space(self) -> bool:
        return True

    def output(self) -> PlantOutput:
        dem = self.dem
        # the frame of the sampling pass (or a sensor pass): measured task velocity from the
        # true frame velocity (what a camera would see)
        J6, oMf = self._sensor_frame()
        q, v = self.q, self.v  # read-only, replaced (never written) by step: no copies
        if dem.planar:
            J = self._J = J6.take(dem._rows, 0)
            pdot = J @ v
            p = dem.task_vector_from_placement(q, oMf)
        else:
            w_v = J6 @ v
            p = dem.task_vector_from_placement(q, oMf)
            E_inv = euler.rate_matrix_inverse(p[:3])
            pdot = np.concatenate((E_inv @ w_v[3:], w_v[:3]))
            self._J = np.vstack((E_inv @ J6[3:], J6[:3]))
        phi = self._phi_val if self._J6 is J6 else self.constraint._phi(p[dem.n_u:])
        return PlantOutput(self.t, q, v[self.nb:], p, pdot, self.lam, phi)

    def task_jacobian(self) -> np.ndarray:
        """J(q) = dp/dq of the plant's DEM at the last :meth:`output` (a diagnostic: det J)."""
        return self._J
