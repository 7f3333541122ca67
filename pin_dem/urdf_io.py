"""URDF <-> :class:`~pin_dem.description.Chain`, through yourdfpy.

Reading validates what Pinocchio would accept silently: the tree must be a serial chain of
revolute (or continuous) joints, link and joint names unique, masses positive, inertias
positive definite and physically realisable. Fixed joints are merged into their parent body
(parallel-axis theorem); a link with mass and zero inertia is a point mass; a link with
neither only carries a frame.

The end-effector is a link fixed below the last moving body: by default the unique leaf of
that rigid cluster (when there are several, the unique massless one), or the one named by
``ee``, with an optional offset in that link's frame. Its mass, if any, is merged into the
last body; its frame is the end-effector frame.

Files written here carry a marker element ``<pin_dem role="dem"/>`` (or ``"sm"``) that
Pinocchio and yourdfpy ignore, so that a DEM loader can tell an SM URDF from a DEM URDF.
"""

from __future__ import annotations

import io
import os
import shlex
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree
from numpy.typing import ArrayLike

from .description import Body, Chain, Joint, check_inertia
from .errors import (
    BranchingTreeError,
    DuplicateNameError,
    EndEffectorError,
    InvalidInertiaError,
    InvalidModelError,
    KinematicLoopError,
    MimicJointError,
    ModelRoleError,
    PinDemError,
    UnsupportedJointError,
    URDFParseError,
)
from .lock import default_value, lock_joints, lock_options, resolve_lock, suggest_lock

_MOVING = ("revolute", "continuous")
#: joint limit written for revolute joints [rad]; "continuous" would make Pinocchio use
#: (cos, sin) coordinates, and the paper's q are plain angles.
_LIMIT = 1.0e3


#: name of the marker element written into every URDF this module writes
MARKER = "pin_dem"


def _is_xml(text: str) -> bool:
    return text.lstrip().startswith("<")


def read_xml(source: str | os.PathLike[str]) -> etree._ElementTree:
    """Strictly parse a URDF path or XML string (no recover mode, no entities).

    Raises:
        URDFParseError: no such file, a directory, unreadable or malformed XML.
    """
    text = str(source)
    if not _is_xml(text):
        path = Path(text)
        if path.is_dir():
            raise URDFParseError(text, "is a directory, not a URDF file")
        if not path.exists():
            raise URDFParseError(text, "no such file")
    try:
        handle: str | io.BytesIO = io.BytesIO(text.encode()) if _is_xml(text) else text
        # strict well-formedness: on malformed XML yourdfpy falls back to lxml's recover mode
        # and silently drops what it cannot read (a truncated file loses its end-effector
        # offset, for instance)
        tree = etree.parse(handle, etree.XMLParser(recover=False, resolve_entities=False))
    except OSError as exc:
        raise URDFParseError(text, f"cannot be read: {exc.strerror or exc}") from exc
    except Exception as exc:  # lxml syntax errors
        raise URDFParseError("URDF", f"cannot be parsed: {exc}") from exc
    root = tree.getroot()
    if root.tag != "robot":
        raise URDFParseError("URDF", f"root element is <{root.tag}>, not <robot>")
    for tag in ("link", "joint"):
        seen: set[str] = set()
        for element in root.findall(tag):
            name = element.get("name")
            if name in seen:
                raise DuplicateNameError(tag, str(name))
            seen.add(str(name))
    return tree


def urdf_role(source: str | os.PathLike[str]) -> str | None:
    """The role ("dem" or "sm") written in a URDF's ``<pin_dem>`` marker, or None."""
    marker = read_xml(source).getroot().find(MARKER)
    return None if marker is None else marker.get("role")


_ROLE_NAMES = {"sm": "a space-manipulator (SM) URDF", "dem": "a DEM URDF"}


def check_role(source: str | os.PathLike[str], expected: str) -> None:
    """Refuse a URDF marked (``<pin_dem role=.../>``) as the other kind of model than
    ``expected`` ("sm" or "dem"); an unmarked URDF passes.

    Raises:
        ModelRoleError: for a URDF marked as the other kind.
    """
    role = urdf_role(source)
    if role is None or role == expected:
        return
    label = "URDF text" if _is_xml(str(source)) else str(source)
    hint = {"dem": "pin-dem dem reads an SM URDF (pin-dem sm maps a DEM back to an SM)",
            "sm": f"pin-dem sm reads a DEM URDF (pin-dem dem {shlex.quote(label)} writes the "
                  "DEM of this SM)"}.get(role, f"expected {_ROLE_NAMES[expected]}")
    raise ModelRoleError(label, f"is marked as {_ROLE_NAMES.get(role, role)} already "
                         f"(<{MARKER} role=\"{role}\"/>); {hint}")


def load_urdf(source: str | os.PathLike[str] | etree._ElementTree) -> yourdfpy.URDF:
    """Parse a URDF file path, XML string or parsed tree with yourdfpy (no meshes, no scene
    graph)."""
    tree = source if isinstance(source, etree._ElementTree) else read_xml(source)
    try:
        handle = io.BytesIO(etree.tostring(tree))
        return yourdfpy.URDF.load(
            handle, build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as exc:  # yourdfpy's own errors mean the same to a user
        raise URDFParseError("URDF", f"cannot be parsed: {exc}") from exc


def _inertial(link: yourdfpy.Link) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Mass [kg], com and inertia in the link frame, or None for a massless link."""
    inert = link.inertial
    if inert is None:
        return None
    mass = float(inert.mass if inert.mass is not None else 0.0)
    origin = np.eye(4) if inert.origin is None else np.asarray(inert.origin, dtype=float)
    inertia = np.zeros((3, 3)) if inert.inertia is None else np.asarray(inert.inertia, float)
    if mass < 0.0 or not np.isfinite(mass):
        raise InvalidInertiaError(link.name, f"mass must be positive, got {mass!r} kg")
    if not np.all(np.isfinite(inertia)) or not np.all(np.isfinite(origin)):
        raise InvalidInertiaError(link.name, "inertial origin or inertia is not finite")
    if mass == 0.0:
        if np.abs(inertia).max() > 0.0:
            raise InvalidInertiaError(link.name, "zero mass with a non-zero inertia")
        return None  # a frame-only link (e.g. a force-torque sensor frame)
    if np.abs(inertia).max() > 0.0:  # zero inertia with a mass: a point mass, accepted
        check_inertia(link.name, mass, inertia)
    rot = origin[:3, :3]
    return mass, origin[:3, 3].copy(), rot @ inertia @ rot.T


@dataclass
class _Cluster:
    """Links rigidly attached to one moving body, with their transforms in its frame."""

    links: list[tuple[str, np.ndarray]]
    outgoing: list[tuple[yourdfpy.Joint, np.ndarray]]


def _cluster(root: str, children: dict[str, list[yourdfpy.Joint]]) -> _Cluster:
    out = _Cluster(links=[], outgoing=[])
    stack = [(root, np.eye(4))]
    while stack:
        name, transform = stack.pop()
        out.links.append((name, transform))
        for joint in children.get(name, []):
            if joint.type == "fixed":
                stack.append((joint.child, transform @ np.asarray(joint.origin, float)))
            elif joint.type in _MOVING:
                out.outgoing.append((joint, transform))
            else:
                raise UnsupportedJointError(joint.name, joint.type)
    return out


def _merge(name: str, cluster: _Cluster, links: dict[str, yourdfpy.Link]) -> Body:
    parts = []
    for link_name, transform in cluster.links:
        data = _inertial(links[link_name])
        if data is not None:
            mass, com, inertia = data
            rot = transform[:3, :3]
            parts.append((mass, transform[:3, :3] @ com + transform[:3, 3], rot @ inertia @ rot.T))
    if not parts:
        raise InvalidInertiaError(name, "moving body has no mass (mass must be positive)")
    if len(parts) == 1 and np.abs(parts[0][2]).max() == 0.0:
        raise InvalidInertiaError(name, "moving body is a point mass (zero inertia): give "
                                  "it an inertia")
    mass = sum(p[0] for p in parts)
    com = np.sum([p[0] * p[1] for p in parts], axis=0) / mass
    inertia = np.zeros((3, 3))
    for m_k, c_k, i_k in parts:  # parallel-axis theorem about the merged centre of mass
        d = c_k - com
        inertia += i_k + m_k * (d @ d * np.eye(3) - np.outer(d, d))
    return Body(name, mass, com, inertia)


def _links_and_tree(robot: yourdfpy.Robot) -> tuple[dict[str, yourdfpy.Link],
                                                     dict[str, list[yourdfpy.Joint]], str]:
    """Links by name, child joints of each link, and the root link; loops are named."""
    links = {link.name: link for link in robot.links}
    children: dict[str, list[yourdfpy.Joint]] = {}
    parents: dict[str, yourdfpy.Joint] = {}
    for joint in robot.joints:
        if joint.type not in _MOVING + ("fixed",):
            raise UnsupportedJointError(joint.name, joint.type)
        if joint.mimic is not None and joint.type != "fixed":
            raise MimicJointError(joint.name, joint.mimic.joint)
        if joint.parent not in links or joint.child not in links:
            raise URDFParseError(f"joint '{joint.name}'", "refers to an unknown link")
        if joint.child in parents:
            raise KinematicLoopError(
                f"link '{joint.child}'",
                f"has two parent joints ('{parents[joint.child].name}' and '{joint.name}'): "
                "they close a kinematic loop; a space manipulator must be a serial chain")
        parents[joint.child] = joint
        children.setdefault(joint.parent, []).append(joint)
    roots = [name for name in links if name not in parents]
    if len(roots) != 1:
        if not roots:  # every link has a parent: the joints go round in a loop
            start = next(iter(links))
            seen: list[str] = []
            while start not in seen:
                seen.append(start)
                start = parents[start].parent
            loop = seen[seen.index(start):]
            raise KinematicLoopError(robot.name, f"the joints form a kinematic loop through "
                                     f"links {loop}; a space manipulator must be a serial chain")
        raise InvalidModelError(robot.name, f"expected one root link, found {roots} "
                                "(disconnected links)")
    return links, children, roots[0]


def _check_origin(joint: yourdfpy.Joint) -> np.ndarray:
    origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
    if not np.all(np.isfinite(origin[:3, 3])):
        raise InvalidModelError(f"joint '{joint.name}'",
                                f"origin xyz {origin[:3, 3]} is not finite")
    if not np.all(np.isfinite(origin[:3, :3])):
        raise InvalidModelError(f"joint '{joint.name}'", "origin rpy is not finite")
    return origin


def chain_from_urdf(source: str | os.PathLike[str], ee: str | None = None,
                    ee_offset: ArrayLike | None = None,
                    lock: Mapping[str, float] | None = None) -> Chain:
    """Read a serial chain from a URDF file path or XML string.

    Args:
        source: URDF path or XML text.
        ee: name of the end-effector link: any link (with or without mass) rigidly attached
            to the last moving body, or that body itself. By default the unique leaf link of
            that rigid cluster, or when there are several the unique massless one.
        ee_offset: (3,) end-effector offset in the ``ee`` link's frame [m] (default zero).
        lock: joints fixed before anything else, name -> value [rad or m] (see
            :mod:`pin_dem.lock`): grippers, fingers and tools then hang off the last moving
            body.

    Raises:
        InvalidModelError: or one of its subclasses (URDFParseError, DuplicateNameError,
            KinematicLoopError, BranchingTreeError, UnsupportedJointError, MimicJointError,
            LockError, InvalidInertiaError, EndEffectorError). A joint type, a mimic joint or
            a branch that locking would remove names the working ``--lock`` options
            (``exc.suggested_lock``).
    """
    tree = read_xml(source)
    lock = dict(lock or {})
    locked = lock_joints(tree, lock)
    try:
        return _read_chain(locked, ee, ee_offset)
    except (UnsupportedJointError, MimicJointError, BranchingTreeError) as exc:
        raise _with_lock_hint(exc, tree, locked, lock, ee, ee_offset) from None
    except EndEffectorError as exc:
        last_joint = exc.last_joint
        if last_joint is None:
            raise
        extra = {last_joint: default_value(_joint_element(locked, last_joint))}
        hint = ""
        if _works(tree, {**lock, **extra}, ee, ee_offset):
            hint = (f", or, if '{last_joint}' moves a gripper or a tool, lock it with "
                    f"{lock_options(extra)} (lock={extra!r} in the API)")
        raise EndEffectorError(exc.what, exc.reason + hint) from None


def _joint_element(tree: etree._ElementTree, name: str) -> etree._Element:
    return next(j for j in tree.getroot().findall("joint") if j.get("name") == name)


def _works(tree: etree._ElementTree, lock: Mapping[str, float], ee: str | None,
           ee_offset: ArrayLike | None) -> bool:
    """Whether ``tree`` with ``lock`` reads as a chain (a suggestion is checked before it is
    made)."""
    try:
        _read_chain(lock_joints(tree, lock), ee, ee_offset)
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


def _read_chain(tree: etree._ElementTree, ee: str | None, ee_offset: ArrayLike | None) -> Chain:
    urdf = load_urdf(tree)
    robot = urdf.robot
    links, children, root = _links_and_tree(robot)
    # a massless root fixed to a single child (e.g. "world") is dropped
    while _inertial(links[root]) is None and len(children.get(root, [])) == 1 and \
            children[root][0].type == "fixed":
        root = children[root][0].child

    bodies: list[Body] = []
    joints: list[Joint] = []
    name, cluster = root, _cluster(root, children)
    while True:
        bodies.append(_merge(name, cluster, links))
        if len(cluster.outgoing) > 1:
            names = [j.name for j, _ in cluster.outgoing]
            raise BranchingTreeError(f"body '{name}'", f"branches into joints {names}",
                                     tuple(names))
        if not cluster.outgoing:
            break
        joint, transform = cluster.outgoing[0]
        placement = transform @ _check_origin(joint)
        axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis)
        if not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
            raise InvalidModelError(f"joint '{joint.name}'",
                                    f"axis {axis} is zero or not finite (give a unit vector)")
        joints.append(Joint(joint.name, placement[:3, :3], placement[:3, 3], axis))
        name = joint.child
        cluster = _cluster(name, children)
    if not joints:
        raise InvalidModelError(robot.name, "the chain has no revolute joint")

    leaves = [(lname, tf) for lname, tf in cluster.links
              if lname != name and not children.get(lname)]
    if ee is not None:
        found = [(lname, tf) for lname, tf in cluster.links if lname == ee]
        if not found:
            raise EndEffectorError(
                f"end-effector '{ee}'", f"is not a link fixed to the last body '{name}' "
                f"(links there: {[lk for lk, _ in cluster.links]})"
            )
        ee_name, ee_tf = found[0]
    else:
        massless = [lf for lf in leaves if _inertial(links[lf[0]]) is None]
        if len(leaves) == 1:
            ee_name, ee_tf = leaves[0]
        elif len(massless) == 1:
            ee_name, ee_tf = massless[0]
        elif not leaves:
            raise EndEffectorError(
                robot.name, f"missing end-effector: no link fixed to the last body '{name}'; "
                f"name one with --ee (ee= in the API), e.g. --ee {name}", joints[-1].name
            )
        else:
            raise EndEffectorError(
                robot.name, f"ambiguous end-effector among leaf links "
                f"{sorted(lf[0] for lf in leaves)} of the last body '{name}': choose one with --ee "
                "LINK (ee= in the API)"
            )
    ee_tf = np.array(ee_tf, dtype=float)
    if ee_offset is not None:
        offset = np.asarray(ee_offset, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise EndEffectorError("end-effector offset",
                                   f"must be 3 finite numbers [m], got {ee_offset!r}")
        ee_tf[:3, 3] = ee_tf[:3, 3] + ee_tf[:3, :3] @ offset
    if ee_name == name or ee_offset is not None and np.any(np.asarray(ee_offset) != 0):
        ee_name = f"{ee_name}_ee"
    return Chain(robot.name, tuple(bodies), tuple(joints), ee_name, ee_tf[:3, :3], ee_tf[:3, 3])


def _origin(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    tf = np.eye(4)
    tf[:3, :3] = rotation
    tf[:3, 3] = translation
    return tf


def xml_comment_text(text: str) -> str:
    """``text`` made legal inside an XML comment: no ``--`` and no trailing ``-``.

    Each ``--`` becomes ``-''-``: the same word to a POSIX shell (an empty quoted string, also
    inside single quotes), so a command line such as ``pin-dem sm x.urdf --base-mass 5``,
    written as ``pin-dem sm x.urdf -''-base-mass 5``, can be pasted back as it stands.
    """
    while "--" in text:
        text = text.replace("--", "-''-")
    return text + " " if text.endswith("-") else text


def chain_to_urdf(chain: Chain, comment: str | None = None, role: str | None = None) -> str:
    """Write ``chain`` as URDF text (deterministic; loadable by yourdfpy and Pinocchio).

    The root link is ``chain.bodies[0]``; the caller's root joint (passive DEM joint,
    free-flyer or planar SM root) is added when loading the model. ``comment`` goes into an
    XML comment at the top (escaped, see :func:`xml_comment_text`); ``role`` ("dem" or "sm")
    into the ``<pin_dem role=.../>`` marker.
    """
    links = []
    for body in chain.bodies:
        inertial = yourdfpy.Inertial(
            origin=_origin(np.eye(3), np.asarray(body.com)),
            mass=body.mass,
            inertia=np.asarray(body.inertia),
        )
        links.append(yourdfpy.Link(name=body.name, inertial=inertial))
    links.append(yourdfpy.Link(name=chain.ee_name))
    joints = []
    for i, joint in enumerate(chain.joints):
        joints.append(
            yourdfpy.Joint(
                name=joint.name,
                type="revolute",
                parent=chain.bodies[i].name,
                child=chain.bodies[i + 1].name,
                origin=_origin(joint.rotation, joint.translation),
                axis=np.asarray(joint.axis),
                limit=yourdfpy.Limit(effort=_LIMIT, velocity=_LIMIT, lower=-_LIMIT, upper=_LIMIT),
            )
        )
    joints.append(
        yourdfpy.Joint(
            name=f"{chain.ee_name}_fixed",
            type="fixed",
            parent=chain.bodies[-1].name,
            child=chain.ee_name,
            origin=_origin(chain.ee_rotation, chain.ee_translation),
        )
    )
    urdf = yourdfpy.URDF(
        robot=yourdfpy.Robot(name=chain.name, links=links, joints=joints),
        build_scene_graph=False,
        load_meshes=False,
    )
    root = urdf.write_xml()
    if role is not None:
        if role not in ("dem", "sm"):
            raise ValueError(f"role must be 'dem' or 'sm', got {role!r}")
        root.getroot().append(etree.Element(MARKER, role=role))
    if comment:
        root.getroot().insert(0, etree.Comment(f" {xml_comment_text(comment)} "))
    text = etree.tostring(root, pretty_print=True, encoding="unicode")
    return '<?xml version="1.0"?>\n' + text.replace("-0.0 ", "0.0 ").replace('-0.0"', '0.0"')
