"""In-memory description of a serial chain: a space manipulator (SM) or its DEM.

A chain has ``n + 1`` bodies (body 0 is the base of the SM, or the passive first link of the
DEM) joined by ``n`` revolute joints, and one end-effector frame rigidly attached to the last
body. Each body frame has its origin on the joint that moves it (the base frame is the base
link frame). Everything is SI: [kg], [m], [kg m^2].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InvalidInertiaError, InvalidModelError
from .memo import remember

Array = NDArray[np.float64]

#: relative tolerance of the triangle inequality and of positive definiteness checks
INERTIA_RTOL = 1e-9


def _frozen(a: ArrayLike, shape: tuple[int, ...], name: str) -> Array:
    arr = np.array(a, dtype=float, copy=True)
    if arr.shape != shape:
        raise InvalidModelError(name, f"expected shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidModelError(name, "contains non-finite values")
    arr.setflags(write=False)
    return arr


def check_inertia(link: str, mass: float, inertia: Array) -> None:
    """Raise :class:`InvalidInertiaError` unless ``mass > 0`` and ``inertia`` (about the
    centre of mass) is symmetric positive definite with principal moments obeying the
    triangle inequality ``I_a <= I_b + I_c``."""
    if not np.isfinite(mass) or mass <= 0.0:
        raise InvalidInertiaError(link, f"mass must be positive, got {mass!r} kg")
    if not np.isfinite(inertia).all():
        raise InvalidInertiaError(link, "inertia contains non-finite values")
    # on Python floats: the same numbers as numpy's abs/max on a 3 x 3, without its overhead
    (xx, xy, xz), (yx, yy, yz), (zx, zy, zz) = inertia.tolist()
    scale = max(abs(xx), abs(xy), abs(xz), abs(yx), abs(yy), abs(yz), abs(zx), abs(zy),
                abs(zz), 1e-300)
    if max(abs(xy - yx), abs(xz - zx), abs(yz - zy)) > 1e-9 * scale:
        raise InvalidInertiaError(link, "inertia matrix is not symmetric")
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    a, b, c = moments.tolist()
    if a <= INERTIA_RTOL * scale:
        raise InvalidInertiaError(
            link, f"inertia is not positive definite (principal moments {moments} kg m^2)"
        )
    if c > (a + b) * (1.0 + INERTIA_RTOL):
        raise InvalidInertiaError(
            link,
            f"principal moments {moments} kg m^2 violate the triangle inequality "
            f"({c:.6g} > {a:.6g} + {b:.6g})",
        )


@dataclass(frozen=True)
class Body:
    """A rigid body of the chain.

    Attributes:
        name: link name.
        mass: [kg], > 0.
        com: centre of mass in the body frame [m].
        inertia: inertia about the centre of mass, body-frame axes [kg m^2].
    """

    name: str
    mass: float
    com: Array
    inertia: Array

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "com", _frozen(self.com, (3,), f"link '{self.name}' com"))
        object.__setattr__(
            self, "inertia", _frozen(self.inertia, (3, 3), f"link '{self.name}' inertia")
        )
        check_inertia(self.name, self.mass, self.inertia)

    def scaled(self, mass: float, com: float, inertia: float) -> Body:
        """A copy with the mass, centre of mass and inertia times the factors (the
        products checked as the constructor checks them; the name carried over)."""
        m = float(self.mass * mass)
        I = _frozen(self.inertia * inertia, (3, 3), f"link '{self.name}' inertia")  # noqa: E741
        check_inertia(self.name, m, I)
        return _carried(self, mass=m, com=_frozen(self.com * com, (3,),
                                                  f"link '{self.name}' com"), inertia=I)


def _carried(obj: Any, **fields: Any) -> Any:
    """A copy of the validated frozen ``obj`` with ``fields`` (checked by the caller)
    replaced: the fields carried over are not checked again."""
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(fields)
    return new


@dataclass(frozen=True)
class Joint:
    """A revolute joint: placement of the joint frame in the parent body frame, and the
    rotation axis (unit vector) in the joint (= child body) frame.

    Attributes:
        name: joint name.
        rotation: (3, 3) rotation of the joint frame w.r.t. the parent body frame.
        translation: (3,) joint origin in the parent body frame [m].
        axis: (3,) unit rotation axis in the joint frame.
    """

    name: str
    rotation: Array
    translation: Array
    axis: Array

    def __post_init__(self) -> None:
        rot = _frozen(self.rotation, (3, 3), f"joint '{self.name}' rotation")
        if np.abs(rot @ rot.T - np.eye(3)).max() > 1e-9 or np.linalg.det(rot) < 0:
            raise InvalidModelError(f"joint '{self.name}'", "rotation is not a rotation matrix")
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(
            self, "translation", _frozen(self.translation, (3,), f"joint '{self.name}' origin")
        )
        axis = np.array(self.axis, dtype=float)
        norm = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
        if norm < 1e-12:
            raise InvalidModelError(f"joint '{self.name}'", f"axis {axis} is not a 3-vector")
        object.__setattr__(self, "axis", _frozen(axis / norm, (3,), f"joint '{self.name}' axis"))

    def moved(self, translation: ArrayLike) -> Joint:
        """A copy with another origin [m] in the parent frame (rotation and axis carried
        over)."""
        return _carried(self, translation=_frozen(translation, (3,),
                                                  f"joint '{self.name}' origin"))


#: :meth:`Chain.planar_angle_map` by rotations and axes
_ANGLE_MAPS: dict[tuple[object, ...], tuple[Array, float]] = {}


@dataclass(frozen=True)
class Chain:
    """A serial chain of ``n + 1`` bodies and ``n`` revolute joints, plus the end-effector.

    ``joints[i]`` connects ``bodies[i]`` (parent) to ``bodies[i + 1]`` (child). The
    end-effector frame is placed in the last body frame by ``ee_rotation``, ``ee_translation``.
    """

    name: str
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    ee_name: str = "end_effector"
    ee_rotation: Array = field(default_factory=lambda: np.eye(3))
    ee_translation: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "bodies", tuple(self.bodies))
        object.__setattr__(self, "joints", tuple(self.joints))
        if len(self.bodies) < 2:
            raise InvalidModelError(self.name, "a chain needs a base and at least one link")
        if len(self.joints) != len(self.bodies) - 1:
            raise InvalidModelError(
                self.name, f"{len(self.bodies)} bodies need {len(self.bodies) - 1} joints"
            )
        names = [b.name for b in self.bodies] + [self.ee_name]
        if len(set(names)) != len(names):
            raise InvalidModelError(self.name, f"duplicate link names in {names}")
        object.__setattr__(
            self, "ee_rotation", _frozen(self.ee_rotation, (3, 3), "end-effector rotation")
        )
        object.__setattr__(
            self, "ee_translation", _frozen(self.ee_translation, (3,), "end-effector origin")
        )

    @property
    def n(self) -> int:
        """Number of (active) revolute joints."""
        return len(self.joints)

    @property
    def total_mass(self) -> float:
        """M_t = sum of all masses [kg]."""
        return float(sum(b.mass for b in self.bodies))

    def axes_in_base(self) -> Array:
        """Joint axes expressed in the base frame at zero configuration, shape (n, 3)."""
        rot = np.eye(3)
        axes = []
        for joint in self.joints:
            rot = rot @ joint.rotation
            axes.append(rot @ joint.axis)
        return np.array(axes)

    @property
    def planar(self) -> bool:
        """True when every joint axis is the base z axis for all configurations: every joint
        rotation is about z and every axis is +-z, so the chain moves in the base x-y plane."""
        for joint in self.joints:
            if abs(abs(joint.axis[2]) - 1.0) > 1e-9:
                return False
            if abs(joint.rotation[2, 2] - 1.0) > 1e-9:
                return False
        return True

    def planar_angle_map(self) -> tuple[Array, float]:
        """(signs, phi_0) with the end-effector angle of a planar chain
        ``phi_ef = signs @ [q_b, q_m] + phi_0`` [rad]: continuous (no 2 pi wrap). ``q_b`` is the
        base (or passive-root) angle about z; ``phi_0`` the end-effector yaw at zero angles."""
        key = (tuple(j.rotation.tobytes() + j.axis.tobytes() for j in self.joints),
               self.ee_rotation.tobytes())
        got = _ANGLE_MAPS.get(key)
        if got is None:  # a function of the rotations and axes alone (a campaign's trials)
            rot = np.eye(3)
            for joint in self.joints:
                rot = rot @ joint.rotation
            rot = rot @ self.ee_rotation
            signs = np.array([1.0] + [float(np.sign(j.axis[2])) for j in self.joints])
            signs.setflags(write=False)
            got = (signs, float(np.arctan2(rot[1, 0], rot[0, 0])))
            remember(_ANGLE_MAPS, key, got)
        return got[0].copy(), got[1]

    def with_parts(self, name: str, bodies: tuple[Body, ...], joints: tuple[Joint, ...],
                   ee_translation: ArrayLike) -> Chain:
        """A copy with another name, bodies, joints and end-effector origin [m], the
        end-effector rotation carried over; the full check of the constructor unless the
        bodies and joints carry this chain's names in its order (which it has checked)."""
        bodies, joints = tuple(bodies), tuple(joints)
        if [b.name for b in bodies] != [b.name for b in self.bodies] or \
                [j.name for j in joints] != [j.name for j in self.joints]:
            return Chain(name, bodies, joints, self.ee_name, self.ee_rotation,
                         np.asarray(ee_translation, dtype=float))
        return _carried(self, name=name, bodies=bodies, joints=joints, ee_translation=_frozen(
            ee_translation, (3,), "end-effector origin"))

    def with_bodies(self, bodies: tuple[Body, ...]) -> Chain:
        """A copy with other bodies (same joints and end-effector)."""
        return Chain(self.name, bodies, self.joints, self.ee_name, self.ee_rotation,
                     self.ee_translation)
