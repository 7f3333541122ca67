"""Mount a fixed-base arm URDF on a spacecraft: the space manipulator (SM) URDF.

The spacecraft becomes the root link (a rigid body of the given mass and principal inertia
about its centre of mass, which is its frame origin, with a box visual for playback); the arm's
base frame is fixed to it at the mounting pose ``at``, ``rpy`` (URDF convention: fixed-axis
roll, pitch, yaw [rad]). A massless root link of the arm fixed to a single child (``world``,
``base``) is replaced by the mount, its fixed transform kept. The arm's links, joints, visuals
and collisions are kept as written; mesh file names (``package://...`` or relative) are
rewritten as absolute paths when the file is found, so the SM URDF loads from anywhere.

    >>> text = mount_arm("kinova.urdf", base_mass=150.0, base_inertia=(20, 25, 30),
    ...                  at=(0.5, 0, 0.4))                                  # doctest: +SKIP
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from lxml import etree
from numpy.typing import ArrayLike

from .description import check_inertia
from .errors import EndEffectorError, InvalidModelError, PinDemWarning
from .lock import lock_joints
from .urdf_io import MARKER, chain_from_urdf, read_xml, xml_comment_text
from .urdf_xml import is_xml


def _vector(name: str, value: ArrayLike, positive: bool = False) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidModelError(name, f"must be 3 finite numbers, got {value!r}")
    if positive and not np.all(arr > 0):
        raise InvalidModelError(name, f"must be positive, got {arr.tolist()}")
    return arr


def _fmt(values: ArrayLike) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.asarray(values, dtype=float))


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _matrix_rpy(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_rpy_matrix` (pitch in [-pi/2, pi/2])."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def _origin_matrix(element: etree._Element | None) -> np.ndarray:
    tf = np.eye(4)
    if element is None:
        return tf
    tf[:3, 3] = [float(x) for x in element.get("xyz", "0 0 0").split()]
    tf[:3, :3] = _rpy_matrix(np.array([float(x) for x in element.get("rpy", "0 0 0").split()]))
    return tf


def _massless(link: etree._Element) -> bool:
    mass = link.find("inertial/mass")
    return mass is None or float(mass.get("value", "0")) == 0.0


def _resolve_mesh(filename: str, urdf_dir: Path | None) -> str:
    """An absolute path for ``package://PKG/rest`` (PKG searched upwards from the URDF's
    folder, then in the folders of ``$ROS_PACKAGE_PATH``) or a relative file name; unchanged
    when the file is not found."""
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://"):].partition("/")
        ros = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
        up = [] if urdf_dir is None else [urdf_dir, *urdf_dir.parents]
        for folder in (*up, *ros):
            if folder.name == package and (folder / rest).is_file():
                return str((folder / rest).resolve())
            if (folder / package / rest).is_file():
                return str((folder / package / rest).resolve())
        return filename
    if urdf_dir is None:
        return filename
    if filename.startswith("file://"):
        return filename
    path = Path(filename)
    if not path.is_absolute() and (urdf_dir / path).is_file():
        return str((urdf_dir / path).resolve())
    return filename


def box_size_from_inertia(mass: float, inertia: np.ndarray) -> np.ndarray:
    """Edges (a, b, c) [m] of the homogeneous box with principal inertia ``inertia``."""
    ixx, iyy, izz = inertia
    sq = 6.0 / mass * np.array([iyy + izz - ixx, ixx + izz - iyy, ixx + iyy - izz])
    return np.sqrt(np.maximum(sq, 0.0))


def mount_arm(arm: str | os.PathLike[str], base_mass: float, base_inertia: ArrayLike,
              base_size: ArrayLike | None = None, at: ArrayLike = (0.0, 0.0, 0.0),
              rpy: ArrayLike = (0.0, 0.0, 0.0), ee: str | None = None,
              name: str | None = None, base_name: str = "spacecraft",
              comment: str | None = None, lock: Mapping[str, float] | None = None) -> str:
    """The SM URDF text of ``arm`` (a fixed-base arm URDF path or XML text) mounted on a
    spacecraft.

    Args:
        arm: URDF path or text of the arm (its root link is its base).
        base_mass: spacecraft mass [kg].
        base_inertia: principal moments (Ixx, Iyy, Izz) about the spacecraft centre of mass,
            in its frame [kg m^2].
        base_size: box visual edges [m] (default: the homogeneous box of that inertia).
        at: position of the arm's base frame in the spacecraft frame [m].
        rpy: its orientation, URDF roll, pitch, yaw [rad].
        ee: end-effector link; other massless leaf links without a visual on the last body
            are dropped, so that the SM's end-effector is unambiguous. When ``ee`` is the last
            moving body itself, a massless link ``<ee>_ee`` is added at its frame.
        name: robot name (default ``<arm name>_sm``).
        base_name: name of the spacecraft link.
        comment: an XML comment written at the top (escaped).
        lock: arm joints fixed before anything else, name -> value [rad or m] (see
            :mod:`pin_dem.lock`): written as fixed joints into the SM URDF.

    Raises:
        InvalidModelError: (and its subclasses) a bad arm or bad spacecraft data.
        LockError: a bad lock.
    """
    text = str(arm)
    urdf_dir = None if is_xml(text) else Path(text).resolve().parent
    tree = lock_joints(read_xml(arm), lock)  # a copy
    robot = tree.getroot()
    mass = float(base_mass)
    inertia = _vector("base inertia", base_inertia, positive=True)
    check_inertia(base_name, mass, np.diag(inertia))
    size = box_size_from_inertia(mass, inertia) if base_size is None else \
        _vector("base size", base_size, positive=True)
    mount = np.eye(4)
    mount[:3, 3] = _vector("mount position (at)", at)
    mount[:3, :3] = _rpy_matrix(_vector("mount orientation (rpy)", rpy))

    links = {lk.get("name"): lk for lk in robot.findall("link")}
    if base_name in links:
        raise InvalidModelError(f"link '{base_name}'", "already exists in the arm; choose "
                                "another spacecraft link name")
    joints = robot.findall("joint")
    child_of = {j.find("child").get("link"): j for j in joints if j.find("child") is not None}
    roots = [n for n in links if n not in child_of]
    if len(roots) != 1:
        raise InvalidModelError(robot.get("name", "arm"), f"expected one root link, found "
                                f"{roots}")
    root = roots[0]
    # a massless root fixed to one child (world, base) is replaced by the mount
    while True:
        out = [j for j in joints if j.find("parent") is not None
               and j.find("parent").get("link") == root]
        if not (_massless(links[root]) and len(out) == 1 and out[0].get("type") == "fixed"):
            break
        mount = mount @ _origin_matrix(out[0].find("origin"))
        robot.remove(links.pop(root))
        robot.remove(out[0])
        joints.remove(out[0])
        root = out[0].find("child").get("link")

    missing = []
    for mesh in robot.iter("mesh"):
        if mesh.get("filename"):
            mesh.set("filename", _resolve_mesh(mesh.get("filename"), urdf_dir))
            if mesh.get("filename").startswith("package://"):
                missing.append(mesh.get("filename"))
    if missing:
        package = missing[0][len("package://"):].partition("/")[0]
        warnings.warn(PinDemWarning(
            f"{len(missing)} mesh file(s) not found, kept as written ({missing[0]}"
            f"{', ...' if len(missing) > 1 else ''}): the SM URDF loads (meshes are only "
            f"drawn) but is not drawn with them; set ROS_PACKAGE_PATH to the folder that "
            f"holds the package '{package}' and mount again"), stacklevel=2)

    base = etree.Element("link", name=base_name)
    inertial = etree.SubElement(base, "inertial")
    etree.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    etree.SubElement(inertial, "mass", value=f"{mass:.17g}")
    etree.SubElement(inertial, "inertia", ixx=f"{inertia[0]:.17g}", ixy="0", ixz="0",
                     iyy=f"{inertia[1]:.17g}", iyz="0", izz=f"{inertia[2]:.17g}")
    visual = etree.SubElement(base, "visual")
    etree.SubElement(visual, "origin", xyz="0 0 0", rpy="0 0 0")
    etree.SubElement(etree.SubElement(visual, "geometry"), "box", size=_fmt(size))
    material = etree.SubElement(visual, "material", name=f"{base_name}_grey")
    etree.SubElement(material, "color", rgba="0.6 0.6 0.65 1")
    joint = etree.Element("joint", name=f"{base_name}_mount", type="fixed")
    etree.SubElement(joint, "parent", link=base_name)
    etree.SubElement(joint, "child", link=root)
    etree.SubElement(joint, "origin", xyz=_fmt(mount[:3, 3]), rpy=_fmt(_matrix_rpy(mount[:3, :3])))
    robot.insert(0, joint)
    robot.insert(0, base)
    robot.set("name", name or f"{robot.get('name', 'arm')}_sm")
    for old in robot.findall(MARKER):
        robot.remove(old)
    robot.append(etree.Element(MARKER, role="sm"))
    if comment:
        robot.insert(0, etree.Comment(f" {xml_comment_text(comment)} "))

    def render() -> str:
        return '<?xml version="1.0"?>\n' + etree.tostring(robot, pretty_print=True,
                                                           encoding="unicode")

    chain = chain_from_urdf(render(), ee=ee)  # validates the result (and ee)
    if ee is not None:
        _drop_other_frames(robot, chain.bodies[-1].name, ee)
        if ee == chain.bodies[-1].name:  # the body itself: give the SM a frame link there
            _add_frame(robot, ee, chain.ee_name)
        chain_from_urdf(render())  # the default end-effector is now ee (or still ambiguous)
    return render()


def _add_frame(robot: etree._Element, parent: str, name: str) -> None:
    """A massless link ``name`` fixed to ``parent`` at its frame."""
    if any(lk.get("name") == name for lk in robot.findall("link")):
        raise InvalidModelError(f"link '{name}'", f"already exists, so it cannot be added as "
                                f"the end-effector frame of '{parent}'; choose another --ee")
    robot.append(etree.Element("link", name=name))
    joint = etree.SubElement(robot, "joint", name=f"{name}_fixed", type="fixed")
    etree.SubElement(joint, "parent", link=parent)
    etree.SubElement(joint, "child", link=name)
    etree.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")


def _drop_other_frames(robot: etree._Element, last_body: str, ee: str) -> None:
    """Remove massless, visual-less leaf links fixed (through fixed joints) to ``last_body``,
    other than ``ee``."""
    joints = robot.findall("joint")
    children: dict[str, list[etree._Element]] = {}
    for j in joints:
        children.setdefault(j.find("parent").get("link"), []).append(j)
    links = {lk.get("name"): lk for lk in robot.findall("link")}
    stack, cluster = [last_body], []
    while stack:
        name = stack.pop()
        cluster.append(name)
        stack += [j.find("child").get("link") for j in children.get(name, [])
                  if j.get("type") == "fixed"]
    for name in cluster:
        link = links[name]
        if (name not in (ee, last_body) and not children.get(name) and _massless(link)
                and link.find("visual") is None):
            for j in joints:
                if j.find("child").get("link") == name:
                    robot.remove(j)
            robot.remove(link)
    if ee not in links:  # pragma: no cover - chain_from_urdf checked it
        raise EndEffectorError(f"end-effector '{ee}'", "not found")
