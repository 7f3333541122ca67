"""Path-independent workspace scan: which starting configurations and directions of travel
keep det J away from zero along the paper's task, whatever the controller.

For ideal tracking with lambda = 0 the DEM's passive-joint momentum stays zero (the SM's
angular momentum about its centre of mass), so the configuration path is fixed by the task:

.. math::
    \\begin{bmatrix} J_a(q) \\\\ M_b(q) \\end{bmatrix} \\dot q =
    \\begin{bmatrix} L \\dot x_1^d(t) \\\\ 0 \\end{bmatrix},

with ``M_b`` the passive rows of M (their product with qdot is the momentum conjugate to
``q_b``). We integrate it with RK4 and record the smallest Hadamard ratio of J.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import QuinticReference
from pin_dem.dem import DEMModel
from pin_dem.task_space import hadamard_ratio

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PathScan:
    """Result of one ideal path: start q0 [rad], travel [m], smallest |det J| and Hadamard
    ratio along it, final q."""

    q0: Array
    distance: float
    min_abs_det: float
    min_ratio: float
    q_final: Array


def ideal_path(dem: DEMModel, q0: Array, L: Array, distance: float, t_f: float = 3.0,
               dt: float = 0.01, horizon: float | None = None) -> PathScan:
    """Integrate the momentum-free ideal path for x1^d from x1(0) to x1(0) + distance."""
    n_u, nb = dem.n_u, dem.n_base
    r = L.shape[1]
    ref = QuinticReference(x1_start=np.zeros(r), x1_end=np.full(r, float(distance)), tf=t_f)
    q = np.array(q0, dtype=float)
    horizon = t_f if horizon is None else horizon
    min_ratio, min_det = 1.0, np.inf

    def qdot(t: float, qq: Array) -> tuple[Array, float, float]:
        M = dem.mass_matrix(qq)
        J = dem.task_jacobian(qq)
        det, ratio = hadamard_ratio(J)
        _, x1dot, _, _ = ref.sample(t)
        A = np.vstack([J[n_u:], M[:nb]])
        rhs = np.concatenate([L @ x1dot, np.zeros(nb)])
        return np.linalg.solve(A, rhs), abs(det), ratio

    t = 0.0
    while t < horizon - 1e-12:
        k1, d, r = qdot(t, q)
        min_ratio, min_det = min(min_ratio, r), min(min_det, d)
        if r < 1e-4:
            break
        k2 = qdot(t + dt / 2, q + dt / 2 * k1)[0]
        k3 = qdot(t + dt / 2, q + dt / 2 * k2)[0]
        k4 = qdot(t + dt, q + dt * k3)[0]
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
    det, ratio = hadamard_ratio(dem.task_jacobian(q))
    return PathScan(np.array(q0, dtype=float), float(distance), float(min(min_det, abs(det))),
                    float(min(min_ratio, ratio)), q)


def scan(dem: DEMModel, L: Array, q_b: Array, q_m_grid: list[Array], distances: Array,
         t_f: float = 3.0) -> list[PathScan]:
    """Ideal paths for every start in ``q_b x q_m_grid`` and every distance; best first."""
    out = []
    for qb, qm in itertools.product(q_b, itertools.product(*q_m_grid)):
        q0 = np.concatenate([np.atleast_1d(qb), np.asarray(qm, dtype=float)])
        if hadamard_ratio(dem.task_jacobian(q0))[1] < 0.05:
            continue
        for d in distances:
            out.append(ideal_path(dem, q0, L, float(d), t_f))
    out.sort(key=lambda s: -s.min_abs_det)
    return out
