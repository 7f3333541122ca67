"""The error messages of :func:`pin_dem.urdf_io.chain_from_urdf` that suggest a fix: the
``--lock`` options that turn a robot with grippers, fingers or mimic joints into a serial arm.

A suggestion is made only after it was tried (:func:`_works` reads the chain with it).
"""

from __future__ import annotations

from collections.abc import Mapping

from lxml import etree
from numpy.typing import ArrayLike

from .errors import (
    BranchingTreeError,
    EndEffectorError,
    InvalidModelError,
    MimicJointError,
    PinDemError,
    UnsupportedJointError,
)
from .lock import default_value, lock_joints, lock_options, resolve_lock, suggest_lock
from .urdf_read import read_chain


def with_hint(exc: InvalidModelError, tree: etree._ElementTree, locked: etree._ElementTree,
              lock: dict[str, float], ee: str | None,
              ee_offset: ArrayLike | None) -> InvalidModelError:
    """``exc`` (raised reading ``locked``, the URDF ``tree`` with ``lock`` applied) with the
    lock that would fix it, when one does: for a joint type, a mimic joint or a branch, the
    ``--lock`` options of the rest of the robot; for a missing end-effector, locking the last
    joint (a gripper's or a tool's)."""
    if isinstance(exc, (UnsupportedJointError, MimicJointError, BranchingTreeError)):
        return _with_lock_hint(exc, tree, locked, lock, ee, ee_offset)
    if isinstance(exc, EndEffectorError) and exc.last_joint is not None:
        last_joint = exc.last_joint
        extra = {last_joint: default_value(_joint_element(locked, last_joint))}
        hint = ""
        if _works(tree, {**lock, **extra}, ee, ee_offset):
            hint = (f", or, if '{last_joint}' moves a gripper or a tool, lock it with "
                    f"{lock_options(extra)} (lock={extra!r} in the API)")
        return EndEffectorError(exc.what, exc.reason + hint)
    return exc


def _joint_element(tree: etree._ElementTree, name: str) -> etree._Element:
    return next(j for j in tree.getroot().findall("joint") if j.get("name") == name)


def _works(tree: etree._ElementTree, lock: Mapping[str, float], ee: str | None,
           ee_offset: ArrayLike | None) -> bool:
    """Whether ``tree`` with ``lock`` reads as a chain (a suggestion is checked before it is
    made)."""
    try:
        read_chain(lock_joints(tree, lock), ee, ee_offset)
    except PinDemError:
        return False
    return True


def _with_lock_hint(exc: InvalidModelError, tree: etree._ElementTree,
                    locked: etree._ElementTree, lock: dict[str, float], ee: str | None,
                    ee_offset: ArrayLike | None) -> InvalidModelError:
    """``exc`` again, its message ending with the ``--lock`` options that give a serial chain
    (checked), and for a branch still moving below a locked joint, that joint's name."""
    notes = []
    if isinstance(exc, BranchingTreeError) and lock:
        joints = locked.getroot().findall("joint")
        by_name = {str(j.get("name")): j for j in joints}
        parent_joint = {str(j.find("child").get("link")): j for j in joints}
        for name in exc.joints:
            link = str(by_name[name].find("parent").get("link"))
            while link in parent_joint and parent_joint[link].get("type") == "fixed":
                above = parent_joint[link]
                if above.get("name") in lock:
                    notes.append(f"'{name}' still moves below the locked joint "
                                 f"'{above.get('name')}' (a lock fixes that joint only)")
                link = str(above.find("parent").get("link"))
    extra = suggest_lock(locked)
    hint = "; ".join(notes)
    if extra and _works(tree, {**lock, **extra}, ee, ee_offset):
        followers = sorted(set(resolve_lock(tree, {**lock, **extra})) - set(lock) - set(extra))
        also = f"; mimic joints follow: {', '.join(followers)}" if followers else ""
        hint += ("; " if hint else "") + (f"to keep the serial arm, lock the rest: "
                                          f"{lock_options(extra)} (lock={extra!r} in the API"
                                          f"{also})")
    if isinstance(exc, UnsupportedJointError):
        new: InvalidModelError = UnsupportedJointError(exc.joint, exc.joint_type, hint)
    elif isinstance(exc, MimicJointError):
        new = MimicJointError(exc.joint, exc.master, hint)
    else:
        assert isinstance(exc, BranchingTreeError)
        new = BranchingTreeError(exc.what, exc.reason + (f"; {hint}" if hint else ""),
                                 exc.joints)
    new.suggested_lock = extra if "lock=" in hint else None
    return new
