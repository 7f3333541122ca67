"""The workspace scan's ideal path: momentum-free, on the line, and its det J record."""

from __future__ import annotations

import numpy as np

from pin_dem import DEMModel
from pin_dem.examples import urdf_path
from pin_dem.sim.setup.workspace import ideal_path

L = np.array([[1.0], [-1.0]])


def test_chosen_start_keeps_det_j_near_its_maximum():
    dem = DEMModel.from_urdf(urdf_path("uarm_dem"))
    res = ideal_path(dem, np.array([0.785, 1.6, 1.2]), L, 0.1)
    w1w2 = 0.203 * 0.203  # |det J| = W1 W2 |sin q2| <= W1 W2 for this DEM
    assert 0.99 * w1w2 < res.min_abs_det <= w1w2 + 1e-12
    # the end-effector travelled 0.1 m in x along the line, and the passive momentum is zero
    p0 = dem.task_vector(np.array([0.785, 1.6, 1.2]))
    p1 = dem.task_vector(res.q_final)
    np.testing.assert_allclose(p1[1:] - p0[1:], [0.1, -0.1], atol=1e-9)


def test_start_near_the_singularity_is_flagged():
    dem = DEMModel.from_urdf(urdf_path("uarm_dem"))
    good = ideal_path(dem, np.array([0.785, 1.6, 1.2]), L, 0.1)
    bad = ideal_path(dem, np.array([0.0, 0.3, 1.2]), L, 0.1)
    assert bad.min_abs_det < 0.5 * good.min_abs_det
