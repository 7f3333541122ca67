"""Task-space dynamics of the DEM, eq. (3), and its partition into passive (u) and
controlled (a) task variables (section 2.1).

.. math::
    M_{ef} = J^{-T} M J^{-1}, \\qquad C_{ef} = J^{-T} (C - M J^{-1} \\dot J) J^{-1},

with ``p = [p_u; p_a]`` (orientation first, position last) and ``J^{-T}`` split by rows as p
and by columns as ``q = [q_b; q_m]``. ``J_bar_ua``, ``J_bar_aa`` are the blocks of
``J^{-T} B_tau`` that carry the active torques into the u and a rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _ro(*arrays: Array) -> None:
    for a in arrays:
        a.setflags(write=False)


@dataclass(frozen=True)
class TaskSpaceMass:
    """Configuration-only task-space quantities at q (no velocity needed).

    Attributes:
        q: configuration [rad].
        n_u: number of passive task variables (rows of p_u).
        M: joint-space inertia [kg m^2].
        p: task vector (orientation [rad], position [m]).
        J: task Jacobian dp/dq.
        J_inv, J_inv_T: J^{-1} and J^{-T}.
        M_ef: task-space inertia, eq. (3).
    """

    q: Array
    n_u: int
    M: Array
    p: Array
    J: Array
    J_inv: Array
    J_inv_T: Array
    M_ef: Array

    def __post_init__(self) -> None:
        _ro(self.q, self.M, self.p, self.J, self.J_inv, self.J_inv_T, self.M_ef)

    # --- blocks (views) ---------------------------------------------------------------
    @property
    def p_u(self) -> Array:
        """Passive task variables (end-effector orientation)."""
        return self.p[: self.n_u]

    @property
    def p_a(self) -> Array:
        """Controlled task variables (end-effector position) [m]."""
        return self.p[self.n_u:]

    @property
    def M_efuu(self) -> Array:
        return self.M_ef[: self.n_u, : self.n_u]

    @property
    def M_efua(self) -> Array:
        return self.M_ef[: self.n_u, self.n_u:]

    @property
    def M_efau(self) -> Array:
        return self.M_ef[self.n_u:, : self.n_u]

    @property
    def M_efaa(self) -> Array:
        return self.M_ef[self.n_u:, self.n_u:]

    @property
    def _n_b(self) -> int:
        """Columns of the passive (base) joints in J: all columns less the active ones (as many
        as the rows of p_a)."""
        return self.J.shape[1] - (self.J.shape[0] - self.n_u)

    @property
    def J_bar_ua(self) -> Array:
        """Block (u rows, active-joint columns) of J^{-T}: maps tau into the u rows of eq. (3)."""
        nb = self._n_b
        return self.J_inv_T[: self.n_u, nb:]

    @property
    def J_bar_aa(self) -> Array:
        """Block (a rows, active-joint columns) of J^{-T}: the input map of eq. (7)."""
        nb = self._n_b
        return self.J_inv_T[self.n_u:, nb:]

    @property
    def J_bar_uu(self) -> Array:
        nb = self._n_b
        return self.J_inv_T[: self.n_u, :nb]

    @property
    def J_bar_au(self) -> Array:
        nb = self._n_b
        return self.J_inv_T[self.n_u:, :nb]


@dataclass(frozen=True)
class TaskSpaceDynamics(TaskSpaceMass):
    """Full task-space dynamics at (q, v), eq. (3).

    Attributes (in addition to :class:`TaskSpaceMass`):
        v: joint velocity [rad/s].
        C: joint-space Coriolis matrix.
        Jdot: time derivative of J along v.
        pdot: task velocity J v.
        C_ef: task-space Coriolis matrix, eq. (3).
    """

    v: Array = None  # type: ignore[assignment]
    C: Array = None  # type: ignore[assignment]
    Jdot: Array = None  # type: ignore[assignment]
    pdot: Array = None  # type: ignore[assignment]
    C_ef: Array = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        super().__post_init__()
        _ro(self.v, self.C, self.Jdot, self.pdot, self.C_ef)

    @property
    def pdot_u(self) -> Array:
        return self.pdot[: self.n_u]

    @property
    def pdot_a(self) -> Array:
        return self.pdot[self.n_u:]

    @property
    def C_efuu(self) -> Array:
        return self.C_ef[: self.n_u, : self.n_u]

    @property
    def C_efua(self) -> Array:
        return self.C_ef[: self.n_u, self.n_u:]

    @property
    def C_efau(self) -> Array:
        return self.C_ef[self.n_u:, : self.n_u]

    @property
    def C_efaa(self) -> Array:
        return self.C_ef[self.n_u:, self.n_u:]


def task_inertia(M: Array, J_inv: Array) -> Array:
    """M_ef = J^{-T} M J^{-1}, eq. (3), symmetrised."""
    M_ef = J_inv.T @ M @ J_inv
    return 0.5 * (M_ef + M_ef.T)


def task_coriolis(M: Array, C: Array, J_inv: Array, Jdot: Array) -> Array:
    """C_ef = J^{-T} (C - M J^{-1} Jdot) J^{-1}, eq. (3)."""
    return J_inv.T @ (C - M @ J_inv @ Jdot) @ J_inv


def hadamard_ratio(J: Array) -> tuple[float, float]:
    """(det J, |det J| / prod of row norms): a scale-free distance to singularity in [0, 1]."""
    det = float(np.linalg.det(J))
    norms = np.prod(np.linalg.norm(J, axis=1))
    return det, (abs(det) / norms if norms > 0 else 0.0)
