r"""Task coordinates ``p = [p_u; p_a]`` with ``dim p = nv`` for any number of active joints.

The reduction of section 2 needs a square task Jacobian. For a spatial DEM (3-D passive root,
Z-Y-X Euler angles ``q_b``) with ``n`` active joints:

- ``n = 3`` (the paper): ``p_u`` = end-effector ZYX angles, ``p_a`` = its position;
- otherwise: ``p_u = q_b`` (rows ``[I 0]`` of J) and ``p_a`` = the end-effector position,
  the orientation coordinates named in ``controlled`` (ZYX angles of ``R_ref^T R``, the
  orientation relative to a reference rotation) and the joints named in ``extra``:

.. math::
    p = [q_b;\ x, y, z;\ \alpha_{ZYX}(R_{ref}^T R)_{sel};\ q_{extra}], \qquad
    J = \begin{bmatrix} I_3 & 0 \\ J_v \\ (E^{-1} R_{ref}^T J_\omega)_{sel} \\ e_{extra}^T
        \end{bmatrix}

so ``len(controlled) + len(extra) = n``. The default of ``controlled`` is the position
(``n = 3``) or the whole pose (``n >= 6``); ``n >= 7`` needs ``n - 6`` joints in ``extra``
(the redundancy resolved by the user's choice), ``n = 4, 5`` a choice of orientation angles.
The planar DEM keeps the paper's ``p = [phi_ef, x, y]`` (``n = 2``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import PinDemError

POSITION = ("x", "y", "z")
ORIENTATION = ("yaw", "pitch", "roll")
COORDINATES = POSITION + ORIENTATION


class TaskCoordinatesError(PinDemError, ValueError):
    """The task coordinates cannot be formed: ``key`` names the missing or wrong choice
    (``task.controlled`` or ``task.extra``)."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(f"{key}: {message}")


@dataclass(frozen=True)
class TaskCoordinates:
    """The user's choice of p_a (empty tuples: the default for the number of joints).

    Attributes:
        controlled: end-effector coordinates of p_a, from ``x y z yaw pitch roll``.
        extra: names of active joints whose angles complete p_a (n >= 7).
    """

    controlled: tuple[str, ...] = ()
    extra: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "controlled", tuple(self.controlled))
        object.__setattr__(self, "extra", tuple(self.extra))
        bad = [c for c in self.controlled if c not in COORDINATES]
        if bad:
            raise TaskCoordinatesError("task.controlled", f"unknown coordinate {bad[0]!r} "
                                       f"(choose from {' '.join(COORDINATES)})")
        for key, names in (("task.controlled", self.controlled), ("task.extra", self.extra)):
            if len(set(names)) != len(names):
                raise TaskCoordinatesError(key, f"names repeat: {list(names)}")


@dataclass(frozen=True)
class TaskLayout:
    """The resolved layout of p for one model.

    Attributes:
        paper: True for the paper's p (p_u = end-effector orientation).
        orientation: indices (into the ZYX angles) of the controlled orientation rows.
        extra_v: velocity indices of the extra joints.
        names: a name per row of p (``q_b0 q_b1 q_b2 x y z yaw ... joint``).
    """

    paper: bool
    orientation: NDArray[np.intp]
    extra_v: NDArray[np.intp]
    names: tuple[str, ...]


def resolve(task: TaskCoordinates, planar: bool, n_active: int,
            joint_names: tuple[str, ...]) -> TaskLayout:
    """The layout of p for a DEM with ``n_active`` joints named ``joint_names``.

    Raises:
        TaskCoordinatesError: naming ``task.controlled`` or ``task.extra`` when no square
            layout follows from the choice (with the fix in the message).
    """
    n = n_active
    if planar:
        if task.controlled or task.extra:
            raise TaskCoordinatesError("task.controlled", "a planar DEM keeps the paper's "
                                       "p = [phi_ef, x, y]; remove the [task] keys")
        return TaskLayout(True, np.zeros(0, np.intp), np.zeros(0, np.intp),
                          ("phi_ef", "x", "y"))
    if n == 3 and task.controlled in ((), POSITION) and not task.extra:
        return TaskLayout(True, np.zeros(0, np.intp), np.zeros(0, np.intp),
                          ORIENTATION + POSITION)
    controlled = task.controlled or (COORDINATES if n >= 6 else ())
    if not controlled:
        raise TaskCoordinatesError(
            "task.controlled", f"{n} active joints: p_a needs {n} coordinates; name the "
            f"position and {n - 3} of yaw pitch roll, e.g. controlled = "
            f"{list(POSITION + ORIENTATION[3 - (n - 3):])}")
    missing = [c for c in POSITION if c not in controlled]
    if missing:
        raise TaskCoordinatesError("task.controlled", f"must hold the position x y z (the "
                                   f"constraint acts on it), {missing[0]!r} is missing")
    orient = [ORIENTATION.index(c) for c in ORIENTATION if c in controlled]
    need = n - 3 - len(orient)
    if len(task.extra) != need:
        if need <= 0:
            raise TaskCoordinatesError(
                "task.extra" if task.extra else "task.controlled",
                f"{n} active joints take {n} coordinates, the choice has "
                f"{3 + len(orient) + len(task.extra)}")
        example = list(joint_names[:need])
        raise TaskCoordinatesError(
            "task.extra", f"{n} active joints: p_a = the {3 + len(orient)} end-effector "
            f"coordinates plus {need} joint angle(s); name {need} of {list(joint_names)}, "
            f"e.g. extra = {example}")
    unknown = [j for j in task.extra if j not in joint_names]
    if unknown:
        raise TaskCoordinatesError("task.extra", f"no active joint {unknown[0]!r} (joints: "
                                   f"{list(joint_names)})")
    nb = 3
    extra_v = np.array([nb + joint_names.index(j) for j in task.extra], dtype=np.intp)
    names = ("q_b0", "q_b1", "q_b2") + POSITION + tuple(ORIENTATION[i] for i in orient) \
        + task.extra
    return TaskLayout(False, np.array(orient, dtype=np.intp), extra_v, names)
