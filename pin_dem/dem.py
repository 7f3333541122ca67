"""The Dynamically Equivalent Manipulator: a fixed-base chain whose first joint is passive and
sits at the SM's centre of mass (section 2), loaded in Pinocchio from its URDF.

Coordinates ``q = [q_b, q_m]`` (passive first). Planar DEM: ``q_b`` is one angle about z and
``p = [phi_ef, x_ef, y_ef]``. Spatial DEM: ``q_b`` are Z-Y-X Euler angles
(:mod:`pin_dem.euler`, Pinocchio's ``JointModelSphericalZYX``, whose velocity is the Euler
rates) and ``p = [yaw, pitch, roll, x, y, z]`` of the end-effector.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from . import euler, linalg
from .description import Chain
from .errors import (
    ModelRoleError,
    NonSquareTaskJacobianError,
    PinDemWarning,
    SingularConfigurationError,
)
from .rigid import Array, RigidModel
from .task_space import (
    TaskSpaceDynamics,
    TaskSpaceMass,
    hadamard_ratio,
    task_coriolis,
    task_inertia,
)
from .urdf_io import MARKER, read_xml

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: default threshold on the Hadamard ratio |det J| / prod(row norms) below which J is singular
SINGULAR_TOL = 1e-6


def revolute_zyx_twin(urdf: str) -> pin.Model:
    """Build the spatial DEM with its passive ZYX root as revolute joints RZ, RY, RX.

    The joints sit at the origin with massless bodies between them: same
    q = [yaw, pitch, roll, q_m], same v (Euler rates), same M(q) and forward dynamics as the
    ``JointModelSphericalZYX`` model.

    Pinocchio (4.1) builds the Coriolis matrix, the Jacobian time variation and the ABA
    derivatives from ``dJ = ov x J``, i.e. it assumes a constant joint motion subspace S; the
    SphericalZYX S depends on pitch and roll, so those three results are wrong for it (e.g.
    ``C v != rnea(q, v, 0)``), while CRBA/ABA/RNEA are right. Revolute joints have constant S,
    so the same algorithms are exact on this twin.
    """
    fixed = pin.buildModelFromXML(urdf)  # root link fixed to the universe (at the origin)
    root = pin.Model()
    parent = 0
    for axis, joint in zip("zyx", (pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()),
                           strict=True):
        parent = root.addJoint(parent, joint, pin.SE3.Identity(), f"passive_{axis}")
    frame = root.addFrame(pin.Frame("passive_root", parent, 0, pin.SE3.Identity(),
                                    pin.FrameType.OP_FRAME))
    twin = pin.appendModel(root, fixed, frame, pin.SE3.Identity())
    twin.gravity.linear[:] = 0.0
    return twin


class DEMModel(RigidModel):
    """A DEM with its passive root joint, and the task-space queries of eq. (3).

    Args:
        chain: the DEM chain (body 0 = first, passive link; its joint at the origin).
        urdf: the URDF text of ``chain`` (written from it when omitted).
        singular_tol: Hadamard-ratio threshold for :class:`SingularConfigurationError`.
    """

    def __init__(self, chain: Chain, urdf: str | None = None,
                 singular_tol: float = SINGULAR_TOL) -> None:
        self.planar = chain.planar
        root = pin.JointModelRZ() if self.planar else pin.JointModelSphericalZYX()
        super().__init__(chain, root, urdf)
        self.task_dim = 3 if self.planar else 6
        self.n_u = self.task_dim - self.n_active
        self.singular_tol = float(singular_tol)
        self.square = self.task_dim == self.nv
        if not self.planar:  # velocity-dependent terms and task kinematics on the exact twin
            self._vmodel = revolute_zyx_twin(self.urdf)
            self._vdata = self._vmodel.createData()
        self._vee = self._vmodel.getFrameId(chain.ee_name)
        if self.planar:
            # phi_ef = sum_i s_i q_i + phi_0 (continuous, no 2 pi wrap)
            self._phi_signs, self._phi0 = chain.planar_angle_map()
            #: [omega_z, v_x, v_y] of the LWA frame Jacobian (an index array: a list index
            #: is converted on every use)
            self._rows = np.array([5, 0, 1])

    @classmethod
    def from_urdf(cls, source: str | os.PathLike[str] | Chain, ee: str | None = None,
                  singular_tol: float = SINGULAR_TOL) -> DEMModel:
        """Load a DEM URDF (root link = the DEM's first link; the passive root joint, revolute
        about z for planar chains and spherical ZYX otherwise, is added here).

        A URDF marked as an SM (``<pin_dem role="sm"/>``, written by ``pin-dem sm``,
        ``pin-dem mount``) is refused: map it first (``pin-dem dem``). An unmarked URDF is
        loaded with a :class:`~pin_dem.errors.PinDemWarning`, since its root link may be a
        spacecraft rather than the DEM's passive first link. Continuous joints are loaded as
        revolute ones (the DEM's q are plain angles).

        Raises:
            ModelRoleError: for a URDF marked as an SM.
        """
        if not isinstance(source, Chain):
            tree = read_xml(source)
            marker = tree.getroot().find(MARKER)
            role = None if marker is None else marker.get("role")
            label = "URDF text" if str(source).lstrip().startswith("<") else str(source)
            if role == "sm":
                raise ModelRoleError(label, "is marked as a space-manipulator (SM) URDF; "
                                     "map it to its DEM first (pin-dem dem, or sm_to_dem)")
            if role is None:
                warnings.warn(f"{label}: no <pin_dem role=\"dem\"/> marker; loading it as a "
                              "DEM (its root link is taken as the passive first link; an SM "
                              "URDF must be mapped first with pin-dem dem)", PinDemWarning,
                              stacklevel=2)
            continuous = any(j.get("type") == "continuous" for j in tree.getroot().iter("joint"))
        chain, urdf = cls._read(source, ee)
        if not isinstance(source, Chain) and continuous:
            urdf = None  # written from the chain: revolute joints, one angle each
        return cls(chain, urdf, singular_tol)

    # ------------------------------------------------------------------------ task vector
    def _frame(self) -> pin.SE3:
        """The end-effector placement from the joint placements in the data (updated there;
        the returned SE3 is cheaper to read than ``data.oMf[...]``)."""
        return pin.updateFramePlacement(self._vmodel, self._vdata, self._vee)

    def _p_from_data(self, q: Array) -> Array:
        return self.task_vector_from_placement(q, self._frame())

    def task_vector_from_placement(self, q: Array, oMf: pin.SE3) -> Array:
        """p from q and an end-effector placement computed elsewhere (e.g. a plant's Data):
        planar ``[phi_ef, x, y]`` with the continuous angle sum, spatial ZYX angles and
        position."""
        if self.planar:
            phi = float(self._phi_signs @ q) + self._phi0
            x, y, _ = oMf.translation.tolist()  # one read of the translation (a copy each)
            return np.array((phi, x, y))
        return np.concatenate([euler.rotation_to_zyx(oMf.rotation), oMf.translation])

    def _J_from_data(self, p: Array) -> Array:
        J6 = pin.getFrameJacobian(self._vmodel, self._vdata, self._vee, _LWA)
        if self.planar:
            return J6.take(self._rows, 0)
        # [E^{-1} J_w; J_v] with the closed-form inverse of the ZYX rate matrix
        return np.vstack((euler.rate_matrix_inverse(p[:3]) @ J6[3:], J6[:3]))

    def task_vector(self, q: ArrayLike) -> Array:
        """Task vector p(q): end-effector orientation then position (eq. 3)."""
        qa = self._q(q)
        pin.forwardKinematics(self._vmodel, self._vdata, qa)
        return self._p_from_data(qa)

    def task_jacobian(self, q: ArrayLike) -> Array:
        """J(q) = dp/dq, shape (task_dim, nv)."""
        qa = self._q(q)
        pin.computeJointJacobians(self._vmodel, self._vdata, qa)
        if self.planar:  # p is not needed for the planar rows
            return self._J_from_data(None)  # type: ignore[arg-type]
        return self._J_from_data(self._p_from_data(qa))

    def task_jacobian_dot(self, q: ArrayLike, v: ArrayLike) -> Array:
        """dJ/dt along v."""
        qa, va = self._q(q), self._v(v)
        pin.computeJointJacobiansTimeVariation(self._vmodel, self._vdata, qa, va)
        p = self._p_from_data(qa)
        return self._Jdot_from_data(p, self._J_from_data(p), va)

    def _Jdot_from_data(self, p: Array, J: Array, v: Array) -> Array:
        dJ6 = pin.getFrameJacobianTimeVariation(self._vmodel, self._vdata, self._vee,
                                               _LWA)
        if self.planar:
            return dJ6[self._rows, :]
        rates = J[:3] @ v
        Edot = euler.rate_matrix_dot(p[:3], rates)
        # d/dt (E^{-1} J_w) = E^{-1} (dJ_w - Edot E^{-1} J_w)
        top = euler.rate_matrix_inverse(p[:3]) @ (dJ6[3:] - Edot @ J[:3])
        return np.vstack((top, dJ6[:3]))

    # ------------------------------------------------------------------------- eq. (3)
    def _require_square(self) -> None:
        if not self.square:
            raise NonSquareTaskJacobianError(self.task_dim, self.nv)

    def check_singular(self, q: Array, J: Array) -> float:
        """Return the Hadamard ratio of J; raise SingularConfigurationError below tolerance."""
        det, ratio = hadamard_ratio(J)
        if not np.isfinite(ratio) or ratio < self.singular_tol:
            raise SingularConfigurationError(q, det, ratio, self.singular_tol)
        return ratio

    def _checked_inverse(self, q: Array, J: Array) -> Array:
        """J^{-1} and the check of :meth:`check_singular` from one LU factorisation."""
        J_inv, det, ratio = linalg.inv_hadamard(J)
        if not (math.isfinite(ratio) and ratio >= self.singular_tol):
            raise SingularConfigurationError(q, det, ratio, self.singular_tol)
        return J_inv

    def _symmetric_mass(self, M: Array) -> Array:
        """CRBA's upper triangle mirrored into the full symmetric matrix (``M`` is CRBA's own
        fresh copy: written in place)."""
        return linalg.symmetrize_upper(M, self._tril)

    def task_jacobian_inverse(self, q: ArrayLike) -> tuple[Array, Array]:
        """(J, J^{-1}) at q from one Jacobian pass and one LU factorisation, with the
        singularity check of :meth:`check_singular`; for laws that need no inertia."""
        self._require_square()
        return self._task_jacobian_inverse(self._q(q))

    def _task_jacobian_inverse(self, q: Array) -> tuple[Array, Array]:
        """:meth:`task_jacobian_inverse` for a trusted float (nq,) q of a square DEM."""
        pin.computeJointJacobians(self._vmodel, self._vdata, q)
        J = self._J_from_data(None if self.planar else self._p_from_data(q))  # type: ignore[arg-type]
        return J, self._checked_inverse(q, J)

    def task_mass(self, q: ArrayLike) -> TaskSpaceMass:
        """M, p, J, J^{-1}, J^{-T}, M_ef at q (no velocity needed)."""
        self._require_square()
        qa = self._q(q).copy()
        M = self._symmetric_mass(pin.crba(self.model, self.data, qa))
        pin.computeJointJacobians(self._vmodel, self._vdata, qa)
        p = self._p_from_data(qa)
        J = self._J_from_data(p)
        J_inv = self._checked_inverse(qa, J)
        return TaskSpaceMass(qa, self.n_u, M, p, J, J_inv, J_inv.T.copy(), task_inertia(M, J_inv))

    def task_dynamics(self, q: ArrayLike, v: ArrayLike) -> TaskSpaceDynamics:
        """Everything of eq. (3) at (q, v): one CRBA, one Coriolis and one Jacobian pass."""
        self._require_square()
        qa, va = self._q(q).copy(), self._v(v).copy()
        M = self._symmetric_mass(pin.crba(self.model, self.data, qa))
        # computeCoriolisMatrix also leaves the joint Jacobians and their time variation in
        # the data (it is built from them): no separate computeJointJacobiansTimeVariation
        # pass. The Jdot finite-difference tests hold this to 1e-7.
        C = pin.computeCoriolisMatrix(self._vmodel, self._vdata, qa, va)  # a fresh copy
        p = self._p_from_data(qa)
        J = self._J_from_data(p)
        J_inv = self._checked_inverse(qa, J)
        Jdot = self._Jdot_from_data(p, J, va)
        return TaskSpaceDynamics(
            qa, self.n_u, M, p, J, J_inv, J_inv.T.copy(), task_inertia(M, J_inv),
            v=va, C=C, Jdot=Jdot, pdot=J @ va, C_ef=task_coriolis(M, C, J_inv, Jdot),
        )

    def joint_velocity_from_task(self, q: ArrayLike, pdot: ArrayLike) -> Array:
        """qdot = J^{-1} pdot: joint rates (base included) from a measured task velocity."""
        self._require_square()
        qa = self._q(q)
        J = self.task_jacobian(qa)
        self.check_singular(qa, J)
        return np.linalg.solve(J, np.asarray(pdot, dtype=float))
