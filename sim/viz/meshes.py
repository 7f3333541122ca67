"""The arm's own meshes for playback: the visuals of an SM URDF placed on the replay's bodies.

Each ``<visual>`` of a link rides on the chain body that link is fixed to: the walk from the
link up its parent joints, through the links the chain merged into a body (fixed joints, and
joints the chain does not move, taken at their zero position), composes the placement of the
visual in the body frame. The chain keeps the URDF's link frames as its body frames
(:func:`pin_dem.chain_from_urdf`), so the pose of a visual at frame k is
``oMb[body][k] @ bMv`` (``tests/test_viz_meshes.py`` checks it against Pinocchio's forward
kinematics of the visuals' own URDF).

Where the visuals come from (:func:`find_visuals`): a URDF given by the user (``pin-dem viz
--urdf``, e.g. the output of ``pin-dem mount``), else the shipped arm's
(:func:`pin_dem.examples.visual_urdf`); without one, or when its meshes are missing, the
playback draws the links as cylinders and says so in one line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

from pin_dem.errors import PinDemError
from pin_dem.mount import _origin_matrix, _resolve_mesh
from pin_dem.sim.viz.replay import Array, Replay
from pin_dem.urdf_xml import is_xml, read_xml

#: mesh formats meshcat's viewer loads
MESH_FORMATS = (".dae", ".stl", ".obj")


@dataclass(frozen=True)
class Visual:
    """One URDF visual on a chain body.

    Attributes:
        body: name of the chain body it rides on.
        bMv: (4, 4) placement in the body frame [m], the mesh scale included.
        kind: "mesh", "box", "cylinder" or "sphere" (URDF geometry).
        path: mesh file (kind "mesh").
        size: box edges [m]; (radius, length) of a cylinder along z [m]; (radius,) [m].
        rgba: URDF material colour, or None.
    """

    body: str
    bMv: Array
    kind: str
    path: str = ""
    size: tuple[float, ...] = ()
    rgba: tuple[float, ...] | None = None


def _floats(text: str | None, default: str) -> tuple[float, ...]:
    return tuple(float(x) for x in (text or default).split())


def _color(visual: etree._Element, named: dict[str, tuple[float, ...]]) -> tuple[float, ...] | None:
    mat = visual.find("material")
    if mat is None:
        return None
    col = mat.find("color")
    if col is not None and col.get("rgba"):
        return _floats(col.get("rgba"), "0.6 0.6 0.6 1")
    return named.get(mat.get("name", ""))


def visuals_from_urdf(source: str | Path, bodies: list[str]) -> tuple[list[Visual], list[str]]:
    """The visuals of ``source`` (URDF path or text) on the chain ``bodies``; also the mesh
    files that are missing or in a format meshcat cannot load (their visuals left out)."""
    text = str(source)
    urdf_dir = None if is_xml(text) else Path(text).resolve().parent
    robot = read_xml(source).getroot()
    parent_joint = {j.find("child").get("link"): j for j in robot.findall("joint")
                    if j.find("child") is not None}
    named = {m.get("name", ""): _floats(m.find("color").get("rgba"), "0.6 0.6 0.6 1")
             for m in robot.findall("material") if m.find("color") is not None}
    body_set = set(bodies)
    out: list[Visual] = []
    missing: list[str] = []
    for link in robot.findall("link"):
        if link.find("visual") is None:
            continue
        T, cur = np.eye(4), link.get("name")
        while cur not in body_set and cur in parent_joint:
            j = parent_joint[cur]
            T = _origin_matrix(j.find("origin")) @ T
            cur = j.find("parent").get("link")
        if cur not in body_set:
            continue  # not attached to the chain
        for vis in link.findall("visual"):
            geo = vis.find("geometry")
            if geo is None or len(geo) == 0:
                continue
            shape = geo[0]
            bMv = T @ _origin_matrix(vis.find("origin"))
            rgba = _color(vis, named)
            if shape.tag == "mesh":
                name = shape.get("filename", "")
                path = _resolve_mesh(name, urdf_dir).removeprefix("file://")
                if not Path(path).is_file() or Path(path).suffix.lower() not in MESH_FORMATS:
                    missing.append(name)
                    continue
                bMv = bMv @ np.diag([*_floats(shape.get("scale"), "1 1 1"), 1.0])
                out.append(Visual(cur, bMv, "mesh", path=path, rgba=rgba))
            elif shape.tag == "box":
                out.append(Visual(cur, bMv, "box", size=_floats(shape.get("size"), "0 0 0"),
                                  rgba=rgba))
            elif shape.tag == "cylinder":
                out.append(Visual(cur, bMv, "cylinder", rgba=rgba,
                                  size=(float(shape.get("radius", 0)),
                                        float(shape.get("length", 0)))))
            elif shape.tag == "sphere":
                out.append(Visual(cur, bMv, "sphere", size=(float(shape.get("radius", 0)),),
                                  rgba=rgba))
    return out, missing


def _shipped(robot: str) -> bool:
    """Whether ``robot.dem`` names a shipped robot (a bare name, or a file of the shipped
    ``urdf/`` folder): only then are the shipped arm's meshes its own."""
    from pin_dem.examples import repo_urdf_dir

    if not robot:
        return False
    path = Path(robot)
    if path.parent == Path(".") and path.suffix != ".urdf":
        return True
    return path.is_file() and path.resolve().parent == repo_urdf_dir().resolve()


def find_visuals(replay: Replay, urdf: str | None = None) -> tuple[list[Visual], str | None]:
    """The visuals to draw on the replay's SM and a one-line note when there are none (or
    some meshes are missing): ``urdf`` if given, else the shipped arm's.

    Raises:
        PinDemError: for a given ``urdf`` that does not exist or shares no link with the run.
    """
    bodies = [b.name for b in replay.sm_chain.bodies]
    if urdf is not None:
        if not is_xml(urdf) and not Path(urdf).is_file():
            raise PinDemError(f"--urdf {urdf}: no such file")
        source: str | None = urdf
    else:
        from pin_dem.examples import visual_urdf

        try:
            source = visual_urdf(replay.robot) if _shipped(replay.robot) else None
        except PinDemError as exc:  # example-robot-data not installed
            return [], f"no meshes for {replay.robot} ({exc}): links drawn as cylinders"
        if source is None:
            return [], (f"no meshes for {replay.robot or replay.name} (give the SM URDF with "
                        "its visuals, e.g. from pin-dem mount, with --urdf): links drawn as "
                        "cylinders")
    assert source is not None
    visuals, missing = visuals_from_urdf(source, bodies)
    if urdf is not None and not visuals and not missing:
        raise PinDemError(f"--urdf {urdf}: no visual on the run's bodies ({', '.join(bodies)})")
    if not visuals:
        return [], (f"{len(missing)} mesh file(s) not found ({missing[0] if missing else '-'}"
                    "): links drawn as cylinders")
    note = None
    if missing:
        note = f"{len(missing)} mesh file(s) not found or not loadable, left out ({missing[0]})"
    return visuals, note
