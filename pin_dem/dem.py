"""The Dynamically Equivalent Manipulator: a fixed-base chain whose first joint is passive and
sits at the SM's centre of mass (section 2), loaded in Pinocchio from its URDF.

Coordinates ``q = [q_b, q_m]`` (passive first). Planar DEM: ``q_b`` is one angle about z and
``p = [phi_ef, x_ef, y_ef]``. Spatial DEM: ``q_b`` are Z-Y-X Euler angles
(:mod:`pin_dem.euler`, Pinocchio's ``JointModelSphericalZYX``, whose velocity is the Euler
rates) and, with three active joints, ``p = [yaw, pitch, roll, x, y, z]`` of the end-effector;
with more, ``p = [q_b; x, y, z; orientation; extra joints]`` (:mod:`pin_dem.task_coords`).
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
from .rigid import Array, RigidModel, parsed_model
from .task_coords import TaskCoordinates, TaskCoordinatesError, TaskLayout, resolve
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
    got = _TWINS.get(urdf)
    if got is None:
        got = _twin(parsed_model(urdf, None))  # root link fixed to the universe (the origin)
        if len(_TWINS) >= 32:
            _TWINS.clear()
        _TWINS[urdf] = got
    return pin.Model(got)  # a copy: the caller may change its own


#: twins built in this process, by URDF text (:func:`revolute_zyx_twin`)
_TWINS: dict[str, pin.Model] = {}


def _twin(fixed: pin.Model) -> pin.Model:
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
        task: the choice of p_a (:mod:`pin_dem.task_coords`; default per number of joints).
        orientation_ref: R_ref (3 x 3) of the orientation rows of a base-rooted layout
            (default identity): the angles are those of ``R_ref^T R``, so a start at R_ref
            sits at zero, far from the ZYX angles' +-pi cut and gimbal lock.

    When no square layout follows from ``task`` (e.g. seven joints and no ``extra``), the model
    keeps ``p = [yaw, pitch, roll, x, y, z]`` for its joint-space and kinematic queries and
    the task-space dynamics raise the :class:`~pin_dem.task_coords.TaskCoordinatesError`
    naming the missing key.
    """

    def __init__(self, chain: Chain, urdf: str | None = None,
                 singular_tol: float = SINGULAR_TOL, task: TaskCoordinates | None = None,
                 orientation_ref: ArrayLike | None = None) -> None:
        self.planar = chain.planar
        root = pin.JointModelRZ() if self.planar else pin.JointModelSphericalZYX()
        super().__init__(chain, root, urdf)
        self.task = task or TaskCoordinates()
        self.task_error: TaskCoordinatesError | None = None
        try:
            self.layout: TaskLayout | None = resolve(
                self.task, self.planar, self.n_active, tuple(j.name for j in chain.joints))
        except TaskCoordinatesError as exc:
            if task is not None and (task.controlled or task.extra):
                raise  # an explicit choice that cannot work: say so now
            self.layout, self.task_error = None, exc
        self._R_ref = np.eye(3) if orientation_ref is None else np.array(
            orientation_ref, dtype=float).reshape(3, 3)
        self._R_ref_T = self._R_ref.T.copy()
        #: p = [q_b; position; orientation; extra joints] (not the paper's p)
        self.base_rooted = self.layout is not None and not self.layout.paper
        self.task_dim = self.nv if self.base_rooted else (3 if self.planar else 6)
        if self.base_rooted:
            self.n_u = self.n_base
        elif self.layout is None:  # no square layout: p = [ZYX angles; position]
            self.n_u = 3
        else:
            self.n_u = self.task_dim - self.n_active
        self.singular_tol = float(singular_tol)
        self.square = self.task_dim == self.nv
        if not self.planar:  # velocity-dependent terms and task kinematics on the exact twin
            self._vmodel = revolute_zyx_twin(self.urdf)
            self._vdata = pin.Data(self._vmodel)
        self._vee = self._vmodel.getFrameId(chain.ee_name)
        if self.planar:
            # phi_ef = sum_i s_i q_i + phi_0 (continuous, no 2 pi wrap)
            self._phi_signs, self._phi0 = chain.planar_angle_map()
            #: [omega_z, v_x, v_y] of the LWA frame Jacobian (an index array: a list index
            #: is converted on every use)
            self._rows = np.array([5, 0, 1])

    @classmethod
    def from_urdf(cls, source: str | os.PathLike[str] | Chain, ee: str | None = None,
                  singular_tol: float = SINGULAR_TOL, task: TaskCoordinates | None = None,
                  orientation_ref: ArrayLike | None = None) -> DEMModel:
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
        return cls(chain, urdf, singular_tol, task, orientation_ref)

    def with_task(self, task: TaskCoordinates | None = None,
                  orientation_ref: ArrayLike | None = None) -> DEMModel:
        """The same DEM with other task coordinates (a new model; this one is unchanged)."""
        return type(self)(self.chain, self.urdf, self.singular_tol, task, orientation_ref)

    def owned_copy(self) -> DEMModel:
        """A copy of this model with Pinocchio models and Data of its own (a change to one
        reaches no other), sharing what no query writes (the frozen chain, the URDF text, the
        task layout, R_ref); the numbers are this model's, bit for bit."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)  # copy.copy without its reduce protocol
        new.model = pin.Model(self.model)
        new.data = pin.Data(new.model)
        if self._vmodel is self.model:
            new._vmodel, new._vdata = new.model, new.data
        else:
            new._vmodel = pin.Model(self._vmodel)
            new._vdata = pin.Data(new._vmodel)
        return new

    @property
    def orientation_ref(self) -> Array:
        """R_ref of the orientation rows (a copy)."""
        return self._R_ref.copy()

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
        position, or the base-rooted layout of :mod:`pin_dem.task_coords`."""
        if self.planar:
            phi = float(self._phi_signs @ q) + self._phi0
            x, y, _ = oMf.translation.tolist()  # one read of the translation (a copy each)
            return np.array((phi, x, y))
        if self.base_rooted:
            lay = self.layout
            assert lay is not None
            ang = euler.rotation_to_zyx(self._R_ref_T @ oMf.rotation)
            return np.concatenate((q[:3], oMf.translation, ang[lay.orientation],
                                   q[lay.extra_v]))
        return np.concatenate([euler.rotation_to_zyx(oMf.rotation), oMf.translation])

    @staticmethod
    def ee_pose_from_placement(oMf: pin.SE3) -> Array:
        """The camera's end-effector pose ``[yaw, pitch, roll, x, y, z]`` (inertial frame)."""
        return np.concatenate([euler.rotation_to_zyx(oMf.rotation), oMf.translation])

    def task_from_pose(self, q: ArrayLike, pose: ArrayLike, pose_rate: ArrayLike,
                       qdot_m: ArrayLike) -> tuple[Array, Array]:
        """(p, pdot) from what is measured: q = [q_b, q_m], the camera's pose
        ``[yaw, pitch, roll, x, y, z]`` and its rate, the joint rates.

        The paper's layout is the pose itself. The base-rooted one needs qdot_b: it is
        solved from the angular rows, ``omega = J_wb qdot_b + J_wm qdot_m`` (3 equations, 3
        unknowns, regular away from the root's gimbal lock; the angular rows see neither link
        lengths nor a translation of the centre of mass).
        """
        pose, rate = np.asarray(pose, dtype=float), np.asarray(pose_rate, dtype=float)
        if not self.base_rooted:
            return pose.copy(), rate.copy()
        lay = self.layout
        assert lay is not None
        qa = self._q(q)
        qdm = np.asarray(qdot_m, dtype=float)
        omega = euler.rate_matrix(pose[:3]) @ rate[:3]  # world angular velocity
        pin.computeJointJacobians(self._vmodel, self._vdata, qa)
        Jw = pin.getFrameJacobian(self._vmodel, self._vdata, self._vee, _LWA)[3:]
        qdot_b = np.linalg.solve(Jw[:, :3], omega - Jw[:, 3:] @ qdm)
        ang = euler.rotation_to_zyx(self._R_ref_T @ euler.zyx_to_rotation(pose[:3]))
        ang_rate = euler.rate_matrix_inverse(ang) @ (self._R_ref_T @ omega)
        v = np.concatenate((qdot_b, qdm))
        p = np.concatenate((qa[:3], pose[3:], ang[lay.orientation], qa[lay.extra_v]))
        pdot = np.concatenate((qdot_b, rate[3:], ang_rate[lay.orientation], v[lay.extra_v]))
        return p, pdot

    def _J_from_data(self, p: Array) -> Array:
        J6 = pin.getFrameJacobian(self._vmodel, self._vdata, self._vee, _LWA)
        if self.planar:
            return J6.take(self._rows, 0)
        if self.base_rooted:
            return self._J_base(J6)
        # [E^{-1} J_w; J_v] with the closed-form inverse of the ZYX rate matrix
        return np.vstack((euler.rate_matrix_inverse(p[:3]) @ J6[3:], J6[:3]))

    def _orientation_angles(self) -> Array:
        """All three ZYX angles of R_ref^T R at the data's frame placement (updated by the
        task-vector pass before every use)."""
        return euler.rotation_to_zyx(self._R_ref_T @ self._vdata.oMf[self._vee].rotation)

    def _J_base(self, J6: Array) -> Array:
        """[I 0; J_v; (E^{-1} R_ref^T J_w)_sel; e_extra^T] (module doc of task_coords)."""
        lay = self.layout
        assert lay is not None
        J = np.zeros((self.nv, self.nv))
        J[:3, :3] = np.eye(3)
        J[3:6] = J6[:3]
        k = 6 + lay.orientation.size
        if lay.orientation.size:
            Jr = euler.rate_matrix_inverse(self._orientation_angles()) @ (self._R_ref_T @ J6[3:])
            J[6:k] = Jr[lay.orientation]
        J[np.arange(k, self.nv), lay.extra_v] = 1.0
        return J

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
        if self.base_rooted:
            return self._Jdot_base(dJ6, v)
        rates = J[:3] @ v
        Edot = euler.rate_matrix_dot(p[:3], rates)
        # d/dt (E^{-1} J_w) = E^{-1} (dJ_w - Edot E^{-1} J_w)
        top = euler.rate_matrix_inverse(p[:3]) @ (dJ6[3:] - Edot @ J[:3])
        return np.vstack((top, dJ6[:3]))

    def _Jdot_base(self, J6_dot: Array, v: Array) -> Array:
        """dJ/dt of the base-rooted layout: zero rows for q_b and the extra joints, dJ_v,
        and d/dt (E^{-1} R_ref^T J_w) = E^{-1} (R_ref^T dJ_w - Edot E^{-1} R_ref^T J_w)."""
        lay = self.layout
        assert lay is not None
        Jd = np.zeros((self.nv, self.nv))
        Jd[3:6] = J6_dot[:3]
        if lay.orientation.size:
            ang = self._orientation_angles()
            J6 = pin.getFrameJacobian(self._vmodel, self._vdata, self._vee, _LWA)
            E_inv = euler.rate_matrix_inverse(ang)
            Jw_ref = self._R_ref_T @ J6[3:]
            Edot = euler.rate_matrix_dot(ang, E_inv @ (Jw_ref @ v))
            top = E_inv @ (self._R_ref_T @ J6_dot[3:] - Edot @ (E_inv @ Jw_ref))
            Jd[6:6 + lay.orientation.size] = top[lay.orientation]
        return Jd

    # ------------------------------------------------------------------------- eq. (3)
    def _require_square(self) -> None:
        if self.task_error is not None:
            raise self.task_error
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
