""":class:`~pin_dem.description.Chain` -> URDF text, deterministic and loadable by yourdfpy and
Pinocchio, with the ``<pin_dem role=.../>`` marker (:mod:`pin_dem.urdf_xml`)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from .description import Chain
from .urdf_xml import MARKER

#: joint limit written for revolute joints [rad]; "continuous" would make Pinocchio use
#: (cos, sin) coordinates, and the paper's q are plain angles.
_LIMIT = 1.0e3
_LIMIT_TEXT = str(_LIMIT)
#: lxml's escapes in an attribute value (``&`` first)
_ESCAPES = (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ('"', "&quot;"), ("\n", "&#10;"),
            ("\t", "&#9;"), ("\r", "&#13;"))


@lru_cache(maxsize=1024)
def _attr(value: str) -> str:
    """``"value"`` as lxml writes an attribute (quoted, escaped)."""
    for raw, escaped in _ESCAPES:
        value = value.replace(raw, escaped)
    return f'"{value}"'


def _vec(a: NDArray[np.float64]) -> str:
    # str of a Python float is that of numpy's float64 (numpy 2: the shortest round trip)
    return " ".join(map(str, a.tolist()))


#: the gimbal-lock threshold of trimesh's ``euler_from_matrix``
_EPS = np.finfo(float).eps * 4.0


@lru_cache(maxsize=256)
def _rpy_of(rotation: bytes) -> str:
    M = np.frombuffer(rotation).reshape(3, 3)
    # trimesh.transformations.euler_from_matrix(M, "sxyz"), the angles yourdfpy writes, with
    # the same numpy operations
    cy = np.sqrt(M[0, 0] * M[0, 0] + M[1, 0] * M[1, 0])
    if cy > _EPS:
        ax, ay, az = (np.arctan2(M[2, 1], M[2, 2]), np.arctan2(-M[2, 0], cy),
                      np.arctan2(M[1, 0], M[0, 0]))
    else:
        ax, ay, az = np.arctan2(-M[1, 2], M[1, 1]), np.arctan2(-M[2, 0], cy), 0.0
    return f"{float(ax)!s} {float(ay)!s} {float(az)!s}"


def _rpy(rotation: NDArray[np.float64]) -> str:
    """Roll-pitch-yaw [rad] of a rotation as yourdfpy writes it, once per rotation."""
    return _rpy_of(np.ascontiguousarray(rotation, dtype=float).tobytes())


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

    The text is the one yourdfpy's ``URDF.write_xml`` and lxml's pretty printer give for
    the chain (``tests/test_urdf_write.py`` compares them), written directly: every number
    ``str(float)`` (the shortest text that reads back as the same double), rotations as
    yourdfpy's roll-pitch-yaw, ``-0.0`` as ``0.0``. Pinocchio parses this text for every
    model of a chain (:class:`pin_dem.rigid.RigidModel`): writing it costs a campaign trial
    a few microseconds, not the ~0.2 ms of building the yourdfpy objects.
    """
    if role is not None and role not in ("dem", "sm"):
        raise ValueError(f"role must be 'dem' or 'sm', got {role!r}")
    out = [f'<?xml version="1.0"?>\n<robot name={_attr(chain.name)}>\n']
    if comment:
        out.append(f"  <!-- {xml_comment_text(comment)} -->\n")
    for body in chain.bodies:
        (xx, xy, xz), (_, yy, yz), (_, _, zz) = body.inertia.tolist()
        out.append(
            f"  <link name={_attr(body.name)}>\n    <inertial>\n"
            f'      <origin xyz="{_vec(body.com)}" rpy="0.0 0.0 0.0"/>\n'
            f'      <mass value="{body.mass!s}"/>\n'
            f'      <inertia ixx="{xx!s}" ixy="{xy!s}" ixz="{xz!s}" iyy="{yy!s}" '
            f'iyz="{yz!s}" izz="{zz!s}"/>\n'
            "    </inertial>\n  </link>\n")
    out.append(f"  <link name={_attr(chain.ee_name)}/>\n")
    names = [b.name for b in chain.bodies]
    for i, joint in enumerate(chain.joints):
        out.append(
            f'  <joint name={_attr(joint.name)} type="revolute">\n'
            f"    <parent link={_attr(names[i])}/>\n    <child link={_attr(names[i + 1])}/>\n"
            f'    <origin xyz="{_vec(joint.translation)}" rpy="{_rpy(joint.rotation)}"/>\n'
            f'    <axis xyz="{_vec(joint.axis)}"/>\n'
            f'    <limit effort="{_LIMIT_TEXT}" velocity="{_LIMIT_TEXT}" lower="-{_LIMIT_TEXT}" '
            f'upper="{_LIMIT_TEXT}"/>\n  </joint>\n')
    out.append(
        f'  <joint name={_attr(chain.ee_name + "_fixed")} type="fixed">\n'
        f"    <parent link={_attr(names[-1])}/>\n    <child link={_attr(chain.ee_name)}/>\n"
        f'    <origin xyz="{_vec(chain.ee_translation)}" rpy="{_rpy(chain.ee_rotation)}"/>\n'
        "  </joint>\n")
    if role is not None:
        out.append(f'  <{MARKER} role="{role}"/>\n')
    out.append("</robot>\n")
    return "".join(out).replace("-0.0 ", "0.0 ").replace('-0.0"', '0.0"')
