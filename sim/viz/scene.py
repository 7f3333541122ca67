"""The meshcat scene of a replay: the arm's meshes on the SM (:mod:`sim.viz.meshes`) or primitives.

The DEM (left) and the SM it stands for (right), each with its links (cylinders), joints
(spheres), end-effector, the constraint (line, plane or circle), the reference point and the
contact-force arrow.

Tree under ``/meshcat/pin_dem``::

    dem/<body>        animated body placement; children link, joint, ee (static geometry)
    sm/<body>         same for the SM; its base (body 0) is a box
    <side>/ref        animated reference point
    <side>/force      animated arrow placement at the end-effector; force/len is scaled along
                      its y axis to scale * |J_c^T lambda| [m]
    sm/com            animated centre of mass of the SM (= the DEM's passive joint)
    <side>/constraint static

The animation (:func:`write_animation`) has one keyframe per replay frame at the replay's
fps, so the browser plays it in real time; :meth:`Scene.apply` poses frame ``k`` directly
(live playback through a server).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import meshcat
import meshcat.geometry as g
import numpy as np
from meshcat.animation import Animation

from pin_dem.description import Chain
from pin_dem.sim.viz.meshes import Visual
from pin_dem.sim.viz.recording import RecordingWindow
from pin_dem.sim.viz.replay import Array, Replay

ROOT = "pin_dem"
COLORS = {"dem": 0x2f6db5, "sm": 0xd9822b, "base": 0x8a8f98, "joint": 0x30343a,
          "ee": 0x111111, "ref": 0x2ca02c, "constraint": 0x6b6b6b, "force": 0xd62728,
          "com": 0xe6b800}
#: share of the robot's reach taken by the longest force arrow
ARROW_SHARE = 0.35


def rotation_y_to(u: Array) -> Array:
    """Return the rotation taking the y axis onto ``u`` (meshcat cylinders are along y)."""
    u = np.asarray(u, dtype=float)
    n = np.linalg.norm(u)
    if n < 1e-15:
        return np.eye(3)
    u = u / n
    y = np.array([0.0, 1.0, 0.0])
    axis = np.cross(y, u)
    s, c = np.linalg.norm(axis), float(y @ u)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


def homogeneous(R: Array | None = None, p: Array | None = None) -> Array:
    """4x4 transform from a rotation and a translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def segment(a: Array, b: Array) -> Array:
    """Return the transform of a y-axis cylinder of height |b - a| spanning a -> b."""
    return homogeneous(rotation_y_to(b - a), 0.5 * (a + b))


def clip_line(p0: Array, d: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
    """End points of the line p0 + s d inside the axis-aligned box [lo, hi] (x, y only)."""
    s_lo, s_hi = -np.inf, np.inf
    for i in range(2):
        if abs(d[i]) < 1e-12:
            continue
        a, b = (lo[i] - p0[i]) / d[i], (hi[i] - p0[i]) / d[i]
        s_lo, s_hi = max(s_lo, min(a, b)), min(s_hi, max(a, b))
    if not np.isfinite(s_lo) or s_hi < s_lo:
        s_lo, s_hi = -1.0, 1.0
    return p0 + s_lo * d, p0 + s_hi * d


def _material(color: int, opacity: float = 1.0) -> g.Material:
    return g.MeshLambertMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)


@dataclass
class Scene:
    """Geometry sizes, layout and the per-frame poses of a :class:`Replay`."""

    replay: Replay
    size: float = 0.0  # characteristic link length [m]
    offsets: dict[str, Array] = field(default_factory=dict)  # side -> panel translation [m]
    centre: Array = field(default_factory=lambda: np.zeros(3))
    half_extent: tuple[float, float] = (1.0, 1.0)  # camera half width, half height [m]
    force_scale: float = 0.0  # arrow length per newton [m/N]
    visuals: list[Visual] = field(default_factory=list)  # the SM's own (URDF) geometry
    _last_dir: dict[str, Array] = field(default_factory=dict)

    def __post_init__(self) -> None:
        r = self.replay
        lengths = [float(np.linalg.norm(j.translation)) for c in (r.dem_chain, r.sm_chain)
                   for j in c.joints] + [float(np.linalg.norm(r.dem_chain.ee_translation))]
        self.size = float(np.mean([x for x in lengths if x > 1e-9] or [0.2]))
        fmax = float(np.linalg.norm(r.force, axis=1).max()) if r.n_frames else 0.0
        reach = self.size * (r.dem_chain.n + 1)
        self.force_scale = ARROW_SHARE * reach / fmax if fmax > 1e-9 else 0.0
        self._layout()

    # ------------------------------------------------------------------ layout
    def _points(self, side: str) -> Array:
        r = self.replay
        oMb = r.dem_oMb if side == "dem" else r.sm_oMb
        ee = r.dem_ee if side == "dem" else r.sm_ee
        pts = [T[:, :3, 3] for T in oMb.values()] + [ee, r.ref]
        if side == "sm":
            pts.append(r.sm_com)
            for v in self.visuals:  # the corners of the boxes (the spacecraft) at the start
                if v.kind == "box":
                    c = np.array([[sx, sy, sz, 2.0] for sx in (-1, 1) for sy in (-1, 1)
                                  for sz in (-1, 1)]) * np.array([*v.size, 1.0]) / 2.0
                    pts.append((r.sm_oMb[v.body][0] @ v.bMv @ c.T).T[:, :3])
        P = np.concatenate(pts)
        pad = self.size * 0.4
        return np.concatenate([P.min(0, keepdims=True) - pad, P.max(0, keepdims=True) + pad])

    def _layout(self) -> None:
        self.bounds = {s: self._points(s) for s in ("dem", "sm")}
        gap = self.size * 0.6
        self.offsets = {"dem": np.array([-gap / 2 - self.bounds["dem"][1, 0], 0.0, 0.0]),
                        "sm": np.array([gap / 2 - self.bounds["sm"][0, 0], 0.0, 0.0])}
        lo = np.minimum(*(self.bounds[s][0] + self.offsets[s] for s in self.bounds))
        hi = np.maximum(*(self.bounds[s][1] + self.offsets[s] for s in self.bounds))
        self.centre = 0.5 * (lo + hi)
        half_w, half_h = 0.5 * (hi[0] - lo[0]) * 1.05, 0.5 * (hi[1] - lo[1]) * 1.05
        aspect = 16 / 9
        self.half_extent = (max(half_w, half_h * aspect), max(half_h, half_w / aspect))

    # --------------------------------------------------------------- geometry
    def build(self, vis: meshcat.Visualizer) -> None:
        """Send the static geometry, the camera and the background, then pose frame 0."""
        r, s = self.replay, self.size
        root = vis[ROOT]
        root.set_transform(homogeneous(p=-self.centre))
        for side, chain in (("dem", r.dem_chain), ("sm", r.sm_chain)):
            sv = root[side]
            sv.set_transform(homogeneous(p=self.offsets[side]))
            meshes = side == "sm" and bool(self.visuals)
            if meshes:
                self._visuals(sv)
            for k, body in enumerate(chain.bodies):
                bv = sv[body.name]
                if not meshes:  # with meshes the URDF's geometry stands for links and base
                    self._primitives(bv, side, chain, k)
                if k == chain.n:
                    bv["ee"].set_object(g.Sphere(0.06 * s), _material(COLORS["ee"]))
                    lift = np.array([0, 0, 0.12 * s])
                    bv["ee"].set_transform(homogeneous(p=np.asarray(chain.ee_translation) + lift))
            sv["ref"].set_object(g.Sphere(0.1 * s), _material(COLORS["ref"], 0.85))
            self._constraint(sv["constraint"], side)
            arrow = sv["force"]["len"]
            arrow["shaft"].set_object(g.Cylinder(0.75, 0.035 * s), _material(COLORS["force"]))
            arrow["shaft"].set_transform(homogeneous(p=np.array([0, 0.375, 0.05 * s])))
            arrow["head"].set_object(g.Cylinder(0.25, radiusTop=0.0, radiusBottom=0.09 * s),
                                     _material(COLORS["force"]))
            arrow["head"].set_transform(homogeneous(p=np.array([0, 0.875, 0.05 * s])))
        root["sm"]["com"].set_object(g.Sphere(0.09 * s), _material(COLORS["com"]))
        vis["/Background"].set_property("top_color", [1.0, 1.0, 1.0])
        vis["/Background"].set_property("bottom_color", [0.93, 0.94, 0.96])
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        if r.planar:  # look down the z axis, orthographic
            w, h = self.half_extent
            vis["/Cameras/default/rotated"].set_object(
                g.OrthographicCamera(left=-w, right=w, top=h, bottom=-h, near=-100, far=100))
            vis["/Cameras/default/rotated/<object>"].set_property("position", [0.0, 0.0, 0.0])
            vis["/Cameras/default"].set_transform(homogeneous(p=np.array([0.0, 0.0, 1.0])))
        else:
            d = 1.0 * max(self.half_extent)
            vis["/Cameras/default/rotated/<object>"].set_property("position",
                                                                   [0.0, 0.6 * d, 2.0 * d])
        self.apply(vis, 0)

    def _primitives(self, bv: meshcat.Visualizer, side: str, chain: Chain, k: int) -> None:
        """Link ``k`` as a cylinder and its joint as a sphere (body 0 of the SM: a box)."""
        s = self.size
        end = chain.joints[k].translation if k < chain.n else chain.ee_translation
        if np.linalg.norm(end) > 1e-9:
            bv["link"].set_object(g.Cylinder(float(np.linalg.norm(end)), 0.06 * s),
                                  _material(COLORS[side]))
            bv["link"].set_transform(segment(np.zeros(3), np.asarray(end)))
        if k == 0 and side == "sm":  # the spacecraft base, centred on its CoM
            a = 0.55 * s
            bv["joint"].set_object(g.Box([a, a, 0.2 * a]), _material(COLORS["base"]))
            bv["joint"].set_transform(homogeneous(p=np.array([0, 0, -0.15 * s])))
        elif k == 0:  # the DEM's passive joint, at the system centre of mass
            bv["joint"].set_object(g.Sphere(0.14 * s), _material(COLORS["com"]))
        else:
            bv["joint"].set_object(g.Sphere(0.11 * s), _material(COLORS["joint"]))

    def _visuals(self, sv: meshcat.Visualizer) -> None:
        """The URDF visuals under their bodies (static in the body frame)."""
        loaded: dict[str, g.MeshGeometry] = {}
        for i, v in enumerate(self.visuals):
            rgba = v.rgba or (0.72, 0.74, 0.78, 1.0)
            color = int(255 * rgba[0]) << 16 | int(255 * rgba[1]) << 8 | int(255 * rgba[2])
            mat = _material(color, float(rgba[3]) if len(rgba) > 3 else 1.0)
            T = v.bMv
            if v.kind == "mesh":
                if v.path not in loaded:
                    ext = Path(v.path).suffix.lower()
                    loader = {".stl": g.StlMeshGeometry, ".dae": g.DaeMeshGeometry,
                              ".obj": g.ObjMeshGeometry}[ext]
                    loaded[v.path] = loader.from_file(v.path)
                geom: g.Geometry = loaded[v.path]
            elif v.kind == "box":
                geom = g.Box(list(v.size))
            elif v.kind == "cylinder":  # URDF cylinders run along z, meshcat's along y
                geom = g.Cylinder(v.size[1], v.size[0])
                T = T @ homogeneous(np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]))
            else:
                geom = g.Sphere(v.size[0])
            node = sv[v.body][f"visual{i}"]
            node.set_object(geom, mat)
            node.set_transform(T)

    def _constraint(self, cv: meshcat.Visualizer, side: str) -> None:
        info, s = self.replay.constraint, self.size
        lo, hi = self.bounds[side]
        p0 = np.asarray(info["point"], dtype=float)
        mat = _material(COLORS["constraint"], 0.9)
        if info["kind"] == "line":
            n = np.asarray(info["normal"], dtype=float)
            a, b = clip_line(p0, np.array([-n[1], n[0], 0.0]), lo, hi)
            cv.set_object(g.Cylinder(float(np.linalg.norm(b - a)), 0.025 * s), mat)
            cv.set_transform(segment(a, b) @ homogeneous(p=np.array([0, 0, -0.1 * s])))
        elif info["kind"] == "plane":
            n = np.asarray(info["normal"], dtype=float)
            side_len = float(np.max(hi - lo))
            cv.set_object(g.Box([side_len, 0.01 * s, side_len]),
                          _material(COLORS["constraint"], 0.35))
            cv.set_transform(homogeneous(rotation_y_to(n), p0))
        else:
            c = np.asarray(info["center"], dtype=float)
            rho = float(info["radius"])  # type: ignore[arg-type]
            th = np.linspace(0, 2 * np.pi, 97)
            pts = np.stack([c[0] + rho * np.cos(th), c[1] + rho * np.sin(th),
                            np.full_like(th, -0.1 * s)])
            cv.set_object(g.Line(g.PointsGeometry(pts.astype(np.float32)),
                                 g.LineBasicMaterial(color=COLORS["constraint"])))

    # ------------------------------------------------------------------ poses
    def arrow(self, side: str, k: int) -> tuple[Array, float]:
        """Placement of the force arrow and its length [m] at frame ``k``."""
        r = self.replay
        f = r.force[k]
        ee = (r.dem_ee if side == "dem" else r.sm_ee)[k]
        n = float(np.linalg.norm(f))
        if n > 1e-12:
            self._last_dir[side] = f / n
        u = self._last_dir.get(side, np.array([0.0, 1.0, 0.0]))
        return homogeneous(rotation_y_to(u), ee), max(self.force_scale * n, 1e-5)

    def poses(self, k: int) -> Iterator[tuple[str, Array]]:
        """(path under ``pin_dem``, 4x4 transform) of every animated node at frame ``k``."""
        r = self.replay
        for side, oMb in (("dem", r.dem_oMb), ("sm", r.sm_oMb)):
            for name, T in oMb.items():
                yield f"{side}/{name}", T[k]
            yield f"{side}/ref", homogeneous(p=r.ref[k])
            yield f"{side}/force", self.arrow(side, k)[0]
        yield "sm/com", homogeneous(p=r.sm_com[k] + np.array([0, 0, 0.3 * self.size]))

    def lengths(self, k: int) -> Iterator[tuple[str, float]]:
        """(path, arrow length [m]) of the scaled nodes at frame ``k``."""
        for side in ("dem", "sm"):
            yield f"{side}/force/len", self.arrow(side, k)[1]

    def apply(self, vis: meshcat.Visualizer, k: int) -> None:
        """Pose frame ``k`` on a live visualizer."""
        root = vis[ROOT]
        for path, T in self.poses(k):
            root[path].set_transform(T)
        for path, length in self.lengths(k):
            root[path].set_transform(np.diag([1.0, length, 1.0, 1.0]))


def write_animation(vis: meshcat.Visualizer, scene: Scene, repetitions: int = 1000) -> None:
    """Send the whole replay as one meshcat animation (keyframe k at time k / fps [s])."""
    r = scene.replay
    anim = Animation(default_framerate=r.fps)
    root = vis[ROOT]
    for k in range(r.n_frames):
        with anim.at_frame(root, k) as frame:
            for path, T in scene.poses(k):
                frame[path].set_transform(T)
            for path, length in scene.lengths(k):
                frame[path].set_property("scale", "vector3", [1.0, float(length), 1.0])
    vis.set_animation(anim, play=True, repetitions=repetitions)


LEGEND = """<div id="pin-dem-legend" style="position:fixed;left:10px;bottom:10px;z-index:10;
font:13px/1.4 sans-serif;background:rgba(255,255,255,.85);padding:6px 10px;border-radius:4px">
<b>{name}</b> ({plant} plant, {duration:.2f} s at {fps:g} fps) &mdash;
left: <span style="color:#2f6db5">DEM</span> (yellow: passive joint = system centre of mass),
right: <span style="color:#d9822b">SM</span> (grey base, yellow: centre of mass);
<span style="color:#2ca02c">reference</span>,
<span style="color:#d62728">contact force</span> ({scale:.3g} m/N), grey: constraint</div>
"""


def export_html(replay: Replay, visuals: list[Visual] | None = None) -> str:
    """Self-contained HTML page that plays the replay with no server (meshcat static_html);
    ``visuals``: the SM's URDF geometry (:mod:`sim.viz.meshes`), else primitives."""
    vis = meshcat.Visualizer(window=RecordingWindow())
    scene = Scene(replay, visuals=visuals or [])
    scene.build(vis)
    write_animation(vis, scene)
    html = vis.static_html()
    legend = LEGEND.format(name=replay.name, plant=replay.plant, duration=replay.duration,
                           fps=replay.fps, scale=scene.force_scale)
    head, sep, tail = html.rpartition("</body>")
    return head + legend + sep + tail
