"""One exception hierarchy for pin-dem: every error a user can trigger derives from
:class:`PinDemError` and carries the offending data as attributes."""

from __future__ import annotations

from typing import Any

import numpy as np


class PinDemError(Exception):
    """Root of every error raised by pin_dem, control and sim."""


class InvalidModelError(PinDemError, ValueError):
    """A robot description (URDF or in-memory) is not a valid space manipulator.

    Attributes:
        what: short name of the offending element (link, joint, file).
        reason: human-readable reason.
        suggested_lock: joints whose lock (name -> value [rad or m]) gives a serial chain,
            when the message suggests one (checked to work), else None.
    """

    suggested_lock: dict[str, float] | None = None

    def __init__(self, what: str, reason: str) -> None:
        self.what = what
        self.reason = reason
        super().__init__(f"{what}: {reason}")


class URDFParseError(InvalidModelError):
    """The URDF could not be read (malformed XML, missing file, unknown element)."""


class BranchingTreeError(InvalidModelError):
    """The kinematic tree branches: a space manipulator must be a serial chain.

    Attributes:
        joints: the moving joints the body branches into.
    """

    def __init__(self, what: str, reason: str, joints: tuple[str, ...] = ()) -> None:
        self.joints = tuple(joints)
        super().__init__(what, reason)


class UnsupportedJointError(InvalidModelError):
    """A joint type other than revolute/continuous/fixed was found (``hint``: how to lock it
    away, when that gives a serial chain)."""

    def __init__(self, joint: str, joint_type: str, hint: str = "") -> None:
        self.joint = joint
        self.joint_type = joint_type
        super().__init__(
            f"joint '{joint}'",
            f"type '{joint_type}' is not supported (only revolute, continuous and fixed)"
            + (f"; {hint}" if hint else ""),
        )


class MimicJointError(InvalidModelError):
    """A moving joint mimics another (``<mimic joint=.../>``): not supported yet. Locking
    its master locks it too.

    Attributes:
        joint: the mimic joint.
        master: the joint it follows.
    """

    def __init__(self, joint: str, master: str, hint: str = "") -> None:
        self.joint = joint
        self.master = master
        super().__init__(
            f"joint '{joint}'",
            f"mimics joint '{master}'; mimic joints are not supported (they would move as "
            "independent joints)" + (f"; {hint}" if hint else ""),
        )


class LockError(InvalidModelError):
    """A joint lock cannot be applied: unknown joint, a value outside the joint's limits, a
    joint that is not a 1-DoF joint, or a lock inconsistent with a mimic relation.

    Attributes:
        joint: the joint named in the lock.
    """

    def __init__(self, joint: str, reason: str) -> None:
        self.joint = joint
        super().__init__(f"lock of joint '{joint}'", reason)


class InvalidInertiaError(InvalidModelError):
    """Non-positive mass, or inertia not symmetric positive definite or violating the
    triangle inequality of principal moments."""

    def __init__(self, link: str, reason: str) -> None:
        self.link = link
        super().__init__(f"link '{link}'", reason)


class EndEffectorError(InvalidModelError):
    """The end-effector frame is missing or ambiguous.

    Attributes:
        last_joint: when missing, the joint moving the last body (a gripper jaw, maybe).
    """

    def __init__(self, what: str, reason: str, last_joint: str | None = None) -> None:
        self.last_joint = last_joint
        super().__init__(what, reason)


class DuplicateNameError(URDFParseError):
    """Two links (or two joints) of a URDF share a name; Pinocchio would refuse the model."""

    def __init__(self, kind: str, name: str) -> None:
        self.kind = kind
        self.name = name
        super().__init__(f"{kind} '{name}'", f"the name is used by more than one {kind}")


class KinematicLoopError(InvalidModelError):
    """The joints close a kinematic loop: a space manipulator is an open serial chain."""


class ModelRoleError(InvalidModelError):
    """A URDF marked as one kind of model (SM or DEM) was loaded as the other."""


class PinDemWarning(UserWarning):
    """Something suspicious that may still be what the user meant (e.g. a URDF with no
    DEM marker loaded as a DEM)."""


class InfeasibleMappingError(PinDemError, ValueError):
    """An SM <-> DEM mapping has no physical solution for the given data."""


class DimensionError(PinDemError, ValueError):
    """An array has the wrong shape for the model it is used with."""

    def __init__(self, name: str, expected: tuple[int, ...], got: tuple[int, ...]) -> None:
        self.name = name
        self.expected = expected
        self.got = got
        super().__init__(f"{name}: expected shape {expected}, got {got}")


class NonSquareTaskJacobianError(PinDemError, ValueError):
    """Task-space dynamics need a square task Jacobian (planar: n = 2, spatial: n = 3)."""

    def __init__(self, rows: int, cols: int) -> None:
        self.rows = rows
        self.cols = cols
        super().__init__(
            f"the task Jacobian is {rows} x {cols}; task-space dynamics (eq. 3) need it square"
        )


class SingularConfigurationError(PinDemError, ArithmeticError):
    """The task Jacobian J is (near) singular at q: eq. (3) is undefined there.

    Attributes:
        q: the configuration [rad].
        det: det J at q.
        ratio: the scale-free Hadamard ratio |det J| / prod(row norms), in [0, 1].
    """

    def __init__(self, q: Any, det: float, ratio: float, tol: float) -> None:
        self.q = np.array(q, dtype=float, copy=True)
        self.det = float(det)
        self.ratio = float(ratio)
        self.tol = float(tol)
        super().__init__(
            f"task Jacobian singular at q = {np.array2string(self.q, precision=6)}: "
            f"det J = {self.det:.3e}, Hadamard ratio {self.ratio:.3e} < tol {self.tol:.1e}"
        )


class ConstraintError(PinDemError, ValueError):
    """A constraint model is ill-posed (rank-deficient J_c, unsolvable partition)."""


class ConstraintViolationError(PinDemError, ArithmeticError):
    """A state violates a holonomic constraint beyond the allowed tolerance."""

    def __init__(self, phi: Any, tol: float) -> None:
        self.phi = np.atleast_1d(np.asarray(phi, dtype=float)).copy()
        self.tol = float(tol)
        super().__init__(f"constraint violated: |phi| = {np.abs(self.phi).max():.3e} > {tol:.1e}")


class GainDesignError(PinDemError, ValueError):
    """H-infinity gain design inputs are invalid (e.g. R >= gamma^2 I)."""


class ScenarioError(PinDemError, ValueError):
    """A scenario file is invalid; ``key`` names the offending entry."""

    def __init__(self, key: str, reason: str) -> None:
        self.key = key
        self.reason = reason
        super().__init__(f"scenario key '{key}': {reason}")


class ScenarioFileError(ScenarioError):
    """A scenario file that cannot be read (missing, not TOML); ``key`` is its path."""

    def __init__(self, path: str, reason: str) -> None:
        self.key = self.path = path
        self.reason = reason
        PinDemError.__init__(self, f"scenario file '{path}': {reason}")


class SimulationDiverged(PinDemError, RuntimeError):
    """The simulation left its valid domain at time ``t`` [s]."""

    def __init__(self, t: float, reason: str, state: Any = None) -> None:
        self.t = float(t)
        self.reason = reason
        self.state = None if state is None else np.array(state, dtype=float, copy=True)
        super().__init__(f"simulation diverged at t = {self.t:.4f} s: {reason}")


class PartitionError(ConstraintError):
    """The partition p_a = [x1; x2] of eq. (6) is not solvable: d phi / d x2 is singular
    (or Newton's method for x2 = sigma(x1) did not converge) at ``point``."""

    def __init__(self, point: Any, reason: str) -> None:
        self.point = np.atleast_1d(np.asarray(point, dtype=float)).copy()
        self.reason = reason
        super().__init__(
            f"partition p_a = [x1; x2] not solvable at {np.array2string(self.point, precision=6)}: "
            f"{reason}"
        )


class ControllerError(PinDemError, RuntimeError):
    """A controller was used out of order (e.g. ``step`` before ``reset``) or its
    configuration is inconsistent with the model it drives."""


class ContactLost(PinDemError, RuntimeError):
    """The contact broke at time ``t`` [s]: a unilateral surface would have had to pull
    (bilateral plants: the multiplier ``lam`` fell below ``-tolerance``), or a compliant
    contact (MuJoCo plant) separated for longer than allowed.

    Attributes:
        t: time of the first offending sample [s].
        reason: human-readable reason (which test failed, by how much).
        lam: the multiplier (or normal force) at that sample, in multiplier units.
    """

    def __init__(self, t: float, reason: str, lam: Any = None) -> None:
        self.t = float(t)
        self.reason = reason
        self.lam = None if lam is None else np.atleast_1d(np.array(lam, dtype=float))
        super().__init__(f"contact lost at t = {self.t:.4f} s: {reason}")
