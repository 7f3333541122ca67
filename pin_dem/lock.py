"""Locked joints: a joint of a URDF made fixed at a value before anything else reads it.

Locking joint ``j`` at ``value`` (rad for revolute and continuous joints, m for prismatic ones)
rewrites its URDF element: the type becomes ``fixed`` and the origin becomes the placement of
the child link at that value,

.. math::  {}^{p}T_{c} = T_{origin}\\, \\exp(value\\, \\hat s_j)

(a rotation about, or a translation along, the unit axis). Whatever hangs below (a hand, its
fingers, a tool) then belongs to the last moving body. This is what Pinocchio's
``buildReducedModel(model, joints, q_ref)`` does to a model (the tests check the two agree to
1e-12); it is done here on the URDF text because ``pin-dem mount`` writes a URDF that keeps the
arm's visuals for Pinocchio, MuJoCo and playback, and the lock must be in that file; the same
rewrite feeds :func:`~pin_dem.urdf_io.chain_from_urdf`, so both paths share one code.

A joint that mimics a locked joint (``<mimic joint="j" multiplier="k" offset="c"/>``) is
locked with it, at ``k value + c``; locking it explicitly is allowed only at that value.
"""

from __future__ import annotations

import copy
import difflib
from collections.abc import Iterable, Mapping

import numpy as np
import pinocchio as pin
from lxml import etree

from .errors import LockError

#: joint types that can be locked (one coordinate each)
LOCKABLE = ("revolute", "continuous", "prismatic")
#: joints the chain reader accepts as moving joints
SERIAL = ("revolute", "continuous")
_SLACK = 1e-12  # [rad] or [m], allowance on a limit and on a mimic relation


def parse_lock_option(text: str) -> tuple[str, float]:
    """``"JOINT"`` or ``"JOINT=VALUE"`` (the ``--lock`` option) as ``(joint, value)``.

    Raises:
        ValueError: an empty joint name or a VALUE that is not a finite number.
    """
    name, sep, raw = text.partition("=")
    name = name.strip()
    if not name:
        raise ValueError(f"expected JOINT or JOINT=VALUE, got {text!r}")
    try:
        value = float(raw) if sep else 0.0
    except ValueError:
        raise ValueError(f"the value of {name!r} must be a number [rad or m], got {raw!r}") \
            from None
    if not np.isfinite(value):
        raise ValueError(f"the value of {name!r} must be finite, got {raw!r}")
    return name, value


def lock_from_options(items: Iterable[tuple[str, float]] | None) -> dict[str, float]:
    """The lock mapping of repeated ``--lock`` options.

    Raises:
        LockError: a joint locked twice at different values.
    """
    lock: dict[str, float] = {}
    for name, value in items or ():
        if name in lock and lock[name] != value:
            raise LockError(name, f"locked twice, at {lock[name]!r} and {value!r}")
        lock[name] = value
    return lock


def lock_options(lock: Mapping[str, float]) -> str:
    """The command-line form of ``lock``: ``--lock a --lock b=0.02``."""
    return " ".join(f"--lock {name}" if value == 0.0 else f"--lock {name}={value!r}"
                    for name, value in lock.items())


def _limits(joint: etree._Element) -> tuple[float, float]:
    if joint.get("type") == "continuous":
        return -np.inf, np.inf
    limit = joint.find("limit")
    if limit is None:
        return -np.inf, np.inf
    lower, upper = limit.get("lower"), limit.get("upper")
    return (-np.inf if lower is None else float(lower), np.inf if upper is None else float(upper))


def _unit(joint_type: str | None) -> str:
    return "m" if joint_type == "prismatic" else "rad"


def _mimic(joint: etree._Element) -> tuple[str, float, float] | None:
    """(master, multiplier, offset) of a mimic joint, or None."""
    mimic = joint.find("mimic")
    if mimic is None or mimic.get("joint") is None:
        return None
    return (str(mimic.get("joint")), float(mimic.get("multiplier", "1")),
            float(mimic.get("offset", "0")))


def default_value(joint: etree._Element) -> float:
    """0 clipped to the joint's limits: the value a suggested lock uses."""
    lower, upper = _limits(joint)
    return float(min(max(0.0, lower), upper))


def _resolve(joints: dict[str, etree._Element], lock: Mapping[str, float]) -> dict[str, float]:
    """Every joint to lock with its value: ``lock`` plus the mimic joints of locked masters."""
    movable = sorted(n for n, j in joints.items() if j.get("type") != "fixed")
    for name in lock:
        if name not in joints:
            close = difflib.get_close_matches(name, movable, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f" (joints: {movable})"
            raise LockError(name, f"no such joint{hint}")
        kind = joints[name].get("type")
        if kind == "fixed":
            raise LockError(name, "is a fixed joint already")
        if kind not in LOCKABLE:
            raise LockError(name, f"is a '{kind}' joint; only one-coordinate joints "
                            f"({', '.join(LOCKABLE)}) can be locked")
    resolved = {name: float(value) for name, value in lock.items()}
    changed = True
    while changed:  # mimic joints of locked joints follow them (also mimics of mimics)
        changed = False
        for name, joint in joints.items():
            mimic = _mimic(joint)
            if mimic is None or joint.get("type") == "fixed":
                continue
            master, k, c = mimic
            if master not in resolved:
                if name in lock:
                    raise LockError(name, f"mimics joint '{master}', which still moves; lock "
                                    f"'{master}' instead (--lock {master}; its mimic joints "
                                    "follow it)")
                continue
            follow = k * resolved[master] + c
            if name in resolved:
                if abs(resolved[name] - follow) > _SLACK * (1.0 + abs(follow)):
                    raise LockError(name, f"mimics joint '{master}' locked at "
                                    f"{resolved[master]!r}, so it must be {follow!r} "
                                    f"(= {k!r} * {resolved[master]!r} + {c!r}), not "
                                    f"{resolved[name]!r}")
                continue
            resolved[name] = follow
            changed = True
    for name, value in resolved.items():
        lower, upper = _limits(joints[name])
        if not lower - _SLACK <= value <= upper + _SLACK:
            unit = _unit(joints[name].get("type"))
            how = "" if name in lock else " (it mimics a locked joint)"
            raise LockError(name, f"value {value!r} {unit}{how} is outside the joint's "
                            f"limits [{lower!r}, {upper!r}] {unit}")
    return resolved


def resolve_lock(tree: etree._ElementTree, lock: Mapping[str, float]) -> dict[str, float]:
    """Every joint ``lock`` fixes, with its value [rad or m]: ``lock`` itself and the mimic
    joints of locked joints (checked as in :func:`lock_joints`)."""
    return _resolve({str(j.get("name")): j for j in tree.getroot().findall("joint")}, lock)


def _origin(joint: etree._Element) -> pin.SE3:
    element = joint.find("origin")
    xyz = np.zeros(3) if element is None else \
        np.array([float(x) for x in element.get("xyz", "0 0 0").split()])
    rpy = np.zeros(3) if element is None else \
        np.array([float(x) for x in element.get("rpy", "0 0 0").split()])
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


def _locked_placement(joint: etree._Element, value: float) -> pin.SE3:
    axis_element = joint.find("axis")
    axis = np.array([1.0, 0.0, 0.0]) if axis_element is None else \
        np.array([float(x) for x in axis_element.get("xyz", "1 0 0").split()])
    norm = float(np.linalg.norm(axis))
    if axis.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
        raise LockError(str(joint.get("name")), f"axis {axis} is zero or not finite")
    axis = axis / norm
    if joint.get("type") == "prismatic":
        motion = pin.SE3(np.eye(3), value * axis)
    else:
        motion = pin.SE3(pin.AngleAxis(value, axis).matrix(), np.zeros(3))
    return _origin(joint) * motion


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{float(x):.17g}" for x in values)


def lock_joints(tree: etree._ElementTree, lock: Mapping[str, float] | None) -> etree._ElementTree:
    """A copy of the URDF ``tree`` with the joints of ``lock`` (name -> value [rad or m]) fixed
    at their values, and the mimic joints of locked joints at theirs.

    Raises:
        LockError: an unknown joint (with the closest name), a joint that is not revolute,
            continuous or prismatic, a value outside the joint's limits, a lock that
            contradicts a mimic relation.
    """
    out = copy.deepcopy(tree)
    if not lock:
        return out
    robot = out.getroot()
    joints = {str(j.get("name")): j for j in robot.findall("joint")}
    for name, value in resolve_lock(out, lock).items():
        joint = joints[name]
        placement = _locked_placement(joint, value)
        kind = joint.get("type")
        for child in list(joint):
            if child.tag not in ("parent", "child"):
                joint.remove(child)
        joint.set("type", "fixed")
        joint.insert(0, etree.Comment(f" locked by pin-dem at {value!r} {_unit(kind)} "
                                      f"(was {kind}) "))
        origin = etree.SubElement(joint, "origin")
        origin.set("xyz", _fmt(placement.translation))
        origin.set("rpy", _fmt(pin.rpy.matrixToRpy(placement.rotation)))
    return out


def suggest_lock(tree: etree._ElementTree) -> dict[str, float]:
    """Joints to lock so that the moving joints of ``tree`` form one serial chain of revolute
    (or continuous) joints: the chain is the root-to-leaf path with the most of them; every
    other moving joint, and every joint of another type or mimicking one on that path, is
    locked at 0 (clipped to its limits), except mimic joints, which follow their masters.
    Empty when there is nothing to lock. The caller checks that the suggestion works."""
    robot = tree.getroot()
    joints = robot.findall("joint")
    by_name = {str(j.get("name")): j for j in joints}
    children: dict[str, list[etree._Element]] = {}
    has_parent = set()
    for j in joints:
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            return {}
        children.setdefault(str(parent.get("link")), []).append(j)
        has_parent.add(str(child.get("link")))
    roots = [str(lk.get("name")) for lk in robot.findall("link")
             if lk.get("name") not in has_parent]
    if len(roots) != 1:
        return {}
    moving = [str(j.get("name")) for j in joints if j.get("type") != "fixed"]

    def keeps(j: etree._Element) -> bool:
        return j.get("type") in SERIAL and _mimic(j) is None

    paths: list[list[str]] = []
    stack: list[tuple[str, list[str]]] = [(roots[0], [])]
    seen: set[str] = set()
    while stack:
        link, path = stack.pop()
        if link in seen:  # a loop: not for this function to report
            return {}
        seen.add(link)
        below = children.get(link, [])
        if not below:
            paths.append(path)
        for j in reversed(below):
            stack.append((str(j.find("child").get("link")), path + [str(j.get("name"))]))
    best = max(sum(keeps(by_name[n]) for n in p) for p in paths)
    if best == 0:
        return {}
    candidates = []
    for path in paths:
        if sum(keeps(by_name[n]) for n in path) != best:
            continue
        locked = [n for n in moving if n not in path or not keeps(by_name[n])]
        masters = set(locked)
        locked = [n for n in locked if (_mimic(by_name[n]) or ("",))[0] not in masters]
        candidates.append(locked)
    chosen = min(candidates, key=len)
    return {name: default_value(by_name[name]) for name in chosen}
