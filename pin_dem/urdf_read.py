"""URDF -> :class:`~pin_dem.description.Chain`: the checks Pinocchio would skip.

The tree must be a serial chain of revolute (or continuous) joints, masses positive, inertias
positive definite and physically realisable. Fixed joints are merged into their parent body
(parallel-axis theorem); a link with mass and zero inertia is a point mass; a link with neither
only carries a frame. The end-effector is a link fixed below the last moving body (see
:func:`read_chain`). The messages that suggest a ``--lock`` are added by
:mod:`pin_dem.urdf_hints`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yourdfpy
from lxml import etree
from numpy.typing import ArrayLike

from .description import Body, Chain, Joint, check_inertia
from .errors import (
    BranchingTreeError,
    EndEffectorError,
    InvalidInertiaError,
    InvalidModelError,
    KinematicLoopError,
    MimicJointError,
    UnsupportedJointError,
    URDFParseError,
)
from .urdf_xml import load_urdf

_MOVING = ("revolute", "continuous")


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


def read_chain(tree: etree._ElementTree, ee: str | None, ee_offset: ArrayLike | None) -> Chain:
    """The serial chain of a parsed URDF (joints already locked).

    The end-effector is the link ``ee`` of the last moving body's rigid cluster, by default
    the unique leaf link of that cluster (when there are several, the unique massless one),
    with the offset ``ee_offset`` [m] in that link's frame; its mass, if any, is merged into
    the last body.

    Raises:
        InvalidModelError: or a subclass naming the link, joint or end-effector at fault.
    """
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
