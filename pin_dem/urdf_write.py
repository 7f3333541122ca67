""":class:`~pin_dem.description.Chain` -> URDF text, deterministic and loadable by yourdfpy and
Pinocchio, with the ``<pin_dem role=.../>`` marker (:mod:`pin_dem.urdf_xml`)."""

from __future__ import annotations

import numpy as np
import yourdfpy
from lxml import etree

from .description import Chain
from .urdf_xml import MARKER

#: joint limit written for revolute joints [rad]; "continuous" would make Pinocchio use
#: (cos, sin) coordinates, and the paper's q are plain angles.
_LIMIT = 1.0e3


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
