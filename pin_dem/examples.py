"""The robots shipped in ``urdf/``: the paper's UARM DEM and its SM, a spatial three-joint SM,
and a UR5 (example-robot-data) mounted on a spacecraft, each with its DEM.

Every committed URDF is produced by a recipe here; ``pin-dem urdf`` rewrites them and
``pin-dem urdf --check`` (run by the tests) fails when a committed file is stale.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yourdfpy

from .description import Body, Chain, Joint
from .errors import InvalidModelError
from .mapping import dem_to_sm, sm_to_dem
from .urdf_io import chain_from_urdf, chain_to_urdf, load_urdf

#: UARM-based DEM of section 4: masses [kg], inertias about the CoM [kg m^2], link lengths
#: [m] and centre-of-mass offsets [m] (first joint passive).
UARM = {
    "mass": (0.850, 0.850, 0.625),
    "inertia": (0.0075, 0.0075, 0.0060),
    "length": (0.203, 0.203, 0.203),
    "com": (0.096, 0.096, 0.077),
}
#: base mass [kg] chosen for the SM that the UARM DEM stands for (the paper gives none; any
#: m_1 > 0 gives an SM with exactly this DEM). 5 kg makes a light base whose attitude the arm
#: visibly disturbs, as in the paper's figures.
UARM_SM_BASE_MASS = 5.0


def _rod_inertia(izz: float) -> np.ndarray:
    """Planar links only use I_zz; the others are set rod-like (Ixx = Izz/10, Iyy = Izz)."""
    return np.diag([0.1 * izz, izz, izz])


def uarm_dem() -> Chain:
    """The paper's planar three-link DEM (UARM structure), links along body x, joints about z."""
    bodies = []
    joints = []
    for i in range(3):
        bodies.append(
            Body(f"link{i + 1}", UARM["mass"][i], np.array([UARM["com"][i], 0.0, 0.0]),
                 _rod_inertia(UARM["inertia"][i]))
        )
        if i < 2:
            joints.append(Joint(f"joint{i + 2}", np.eye(3), np.array([UARM["length"][i], 0.0, 0.0]),
                                np.array([0.0, 0.0, 1.0])))
    return Chain("uarm_dem", tuple(bodies), tuple(joints), "end_effector", np.eye(3),
                 np.array([UARM["length"][2], 0.0, 0.0]))


def uarm_sm() -> Chain:
    """The two-link free-floating SM equivalent to :func:`uarm_dem` (base mass 5 kg)."""
    return dem_to_sm(uarm_dem(), UARM_SM_BASE_MASS)


def _box(mass: float, a: float, b: float, c: float) -> np.ndarray:
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def spatial3_sm() -> Chain:
    """A 40 kg spacecraft (0.8 x 0.7 x 0.6 m box) with a yaw-pitch-pitch three-joint arm
    (0.1 m shoulder, two 0.5 m links), so that the DEM's 6-D task Jacobian is square."""
    y, z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    bodies = (
        Body("spacecraft", 40.0, np.zeros(3), _box(40.0, 0.8, 0.7, 0.6)),
        Body("shoulder", 2.0, np.array([0.0, 0.0, 0.05]), np.diag([0.004, 0.004, 0.003])),
        Body("upper_arm", 4.0, np.array([0.25, 0.0, 0.0]), np.diag([0.004, 0.0853, 0.0853])),
        Body("forearm", 3.0, np.array([0.25, 0.0, 0.0]), np.diag([0.003, 0.0640, 0.0640])),
    )
    joints = (
        Joint("shoulder_yaw", np.eye(3), np.array([0.2, 0.0, 0.3]), z),
        Joint("shoulder_pitch", np.eye(3), np.array([0.0, 0.0, 0.1]), y),
        Joint("elbow_pitch", np.eye(3), np.array([0.5, 0.0, 0.0]), y),
    )
    return Chain("spatial3_sm", bodies, joints, "end_effector", np.eye(3),
                 np.array([0.5, 0.0, 0.0]))


def example_robot_path(relative: str) -> Path:
    """A file of example-robot-data's ``robots/`` folder, e.g.
    ``example_robot_path("ur_description/urdf/ur10_robot.urdf")``."""
    import pinocchio  # noqa: F401  (cmeel prefix lives beside it)

    candidates: list[Path] = []
    try:
        import cmeel  # type: ignore[import-not-found]

        candidates.append(Path(cmeel.__file__).parent)
    except ImportError:
        pass
    import site
    import sys

    for site_dir in [*site.getsitepackages(), site.getusersitepackages(), *sys.path]:
        candidates.append(Path(site_dir) / "cmeel.prefix")
    rel = f"share/example-robot-data/robots/{relative}"
    for base in candidates:
        for root in (base, base.parent / "cmeel.prefix"):
            path = root / rel
            if path.is_file():
                return path
    raise InvalidModelError("example-robot-data", f"{relative} not found; pip install "
                            "example-robot-data")


def _ur5_path() -> Path:
    return example_robot_path("ur_description/urdf/ur5_robot.urdf")


def ur5_sm() -> Chain:
    """UR5 (example-robot-data) bolted on top of a 120 kg spacecraft (1.2 x 1.0 x 0.8 m box).

    The UR5's base link is fixed to the spacecraft, so the URDF reader merges the two into
    one base body; visuals and collisions are dropped. End-effector: ``tool0``.
    """
    urdf = load_urdf(_ur5_path())
    robot = urdf.robot
    links = [yourdfpy.Link(name=lk.name, inertial=lk.inertial) for lk in robot.links
             if lk.name != "world"]
    inertia = _box(120.0, 1.2, 1.0, 0.8)
    links.insert(0, yourdfpy.Link(
        name="spacecraft",
        inertial=yourdfpy.Inertial(origin=np.eye(4), mass=120.0, inertia=inertia)))
    joints = [j for j in robot.joints if j.child != "base_link" and j.parent != "world"]
    mount = np.eye(4)
    mount[:3, 3] = [0.3, 0.0, 0.4]
    joints.append(yourdfpy.Joint(name="spacecraft_mount", type="fixed", parent="spacecraft",
                                 child="base_link", origin=mount))
    merged = yourdfpy.URDF(robot=yourdfpy.Robot(name="ur5_sm", links=links, joints=joints),
                           build_scene_graph=False, load_meshes=False)
    text = merged.write_xml_string().decode()
    return chain_from_urdf(text, ee="tool0")


def _mounted(relative: str, name: str, ee: str) -> Chain:
    """An example-robot-data arm mounted (:func:`pin_dem.mount.mount_arm`) on a 150 kg
    spacecraft (principal inertia 20, 25, 30 kg m^2) at (0.5, 0, 0.4) m, as a chain (meshes
    dropped)."""
    from .mount import mount_arm
    text = mount_arm(example_robot_path(relative), base_mass=150.0, base_inertia=(20, 25, 30),
                     at=(0.5, 0.0, 0.4), ee=ee, name=name)
    return chain_from_urdf(text, ee=ee)


def kinova_sm() -> Chain:
    """Kinova j2s6s200 (six joints, example-robot-data) on a 150 kg spacecraft."""
    return _mounted("kinova_description/robots/kinova.urdf", "kinova_sm",
                    "j2s6s200_end_effector")


def xarm7_sm() -> Chain:
    """UFactory xArm7 (seven joints, example-robot-data) on a 150 kg spacecraft."""
    return _mounted("xarm_description/urdf/xarm7.urdf", "xarm7_sm", "link_eef")


#: the shipped arms' visual sources: example-robot-data file, spacecraft (mass [kg], principal
#: inertia [kg m^2], box edges [m] or None), mount position [m], end-effector; as the chains above
_VISUALS: dict[str, tuple[str, float, tuple[float, float, float],
                          tuple[float, float, float] | None, tuple[float, float, float], str]] = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", 120.0, (16.4, 20.8, 24.4),  # _box(120, ...)
            (1.2, 1.0, 0.8), (0.3, 0.0, 0.4), "tool0"),
    "kinova": ("kinova_description/robots/kinova.urdf", 150.0, (20.0, 25.0, 30.0), None,
               (0.5, 0.0, 0.4), "j2s6s200_end_effector"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", 150.0, (20.0, 25.0, 30.0), None,
              (0.5, 0.0, 0.4), "link_eef"),
}


def visual_urdf(name: str) -> str | None:
    """The SM URDF text of a shipped arm with its visuals (meshes as absolute paths), for
    playback: ``name`` is a shipped robot's name (``ur5_dem``, ``kinova_sm``, ...) or its
    stem (``ur5``); None for a robot without one (the planar and spatial examples). The
    spacecraft and the mount are those of the shipped SM, so the link frames are the SM
    chain's body frames."""
    key = name.removesuffix(".urdf").removesuffix("_dem").removesuffix("_sm")
    if key not in _VISUALS:
        return None
    from .mount import mount_arm

    relative, mass, inertia, size, at, ee = _VISUALS[key]
    return mount_arm(example_robot_path(relative), base_mass=mass, base_inertia=inertia,
                     base_size=size, at=at, ee=ee, name=f"{key}_sm")


@dataclass(frozen=True)
class Recipe:
    """How a committed URDF is made: a file name, a producer and the command that runs it."""

    filename: str
    make: Callable[[], Chain]
    command: str


def _via_urdf(make: Callable[[], Chain]) -> Chain:
    """The chain as re-read from its URDF text, as the CLI sees a committed file."""
    return chain_from_urdf(chain_to_urdf(make()))


RECIPES: tuple[Recipe, ...] = (
    Recipe("uarm_dem.urdf", uarm_dem, "pin-dem example uarm_dem -o urdf/uarm_dem.urdf"),
    Recipe("uarm_sm.urdf", lambda: dem_to_sm(_via_urdf(uarm_dem), UARM_SM_BASE_MASS),
           "pin-dem sm urdf/uarm_dem.urdf -m 5 -o urdf/uarm_sm.urdf"),
    Recipe("spatial3_sm.urdf", spatial3_sm,
           "pin-dem example spatial3_sm -o urdf/spatial3_sm.urdf"),
    Recipe("spatial3_dem.urdf", lambda: sm_to_dem(_via_urdf(spatial3_sm)),
           "pin-dem dem urdf/spatial3_sm.urdf -o urdf/spatial3_dem.urdf"),
    Recipe("ur5_sm.urdf", ur5_sm, "pin-dem example ur5_sm -o urdf/ur5_sm.urdf"),
    Recipe("ur5_dem.urdf", lambda: sm_to_dem(_via_urdf(ur5_sm)),
           "pin-dem dem urdf/ur5_sm.urdf -o urdf/ur5_dem.urdf"),
    Recipe("kinova_sm.urdf", kinova_sm, "pin-dem example kinova_sm -o urdf/kinova_sm.urdf"),
    Recipe("kinova_dem.urdf", lambda: sm_to_dem(_via_urdf(kinova_sm)),
           "pin-dem dem urdf/kinova_sm.urdf -o urdf/kinova_dem.urdf"),
    Recipe("xarm7_sm.urdf", xarm7_sm, "pin-dem example xarm7_sm -o urdf/xarm7_sm.urdf"),
    Recipe("xarm7_dem.urdf", lambda: sm_to_dem(_via_urdf(xarm7_sm)),
           "pin-dem dem urdf/xarm7_sm.urdf -o urdf/xarm7_dem.urdf"),
)

EXAMPLES: dict[str, Callable[[], Chain]] = {
    "uarm_dem": uarm_dem,
    "uarm_sm": uarm_sm,
    "spatial3_sm": spatial3_sm,
    "ur5_sm": ur5_sm,
    "kinova_sm": kinova_sm,
    "xarm7_sm": xarm7_sm,
}


def role_of(name: str) -> str:
    """"dem" or "sm" from a shipped robot's file or example name."""
    return "dem" if name.removesuffix(".urdf").endswith("_dem") else "sm"


def render(recipe: Recipe) -> str:
    """The URDF text of a recipe, with a header naming the command that regenerates it."""
    return chain_to_urdf(recipe.make(), comment=f"generated by: {recipe.command} (do not edit)",
                         role=role_of(recipe.filename))


def repo_urdf_dir() -> Path:
    """The shipped robots: the package data ``pin_dem/urdf`` (in a source checkout a symlink
    to the repository's top-level ``urdf/``), read through :mod:`importlib.resources`."""
    return Path(str(resources.files("pin_dem") / "urdf"))


def source_urdf_dir() -> Path | None:
    """The repository's top-level ``urdf/`` when pin_dem runs from a source checkout (the
    folder ``pin-dem urdf`` regenerates), else None (an installed wheel)."""
    root = Path(__file__).resolve().parent.parent
    if (root / "pyproject.toml").is_file() and (root / "urdf").is_dir():
        return root / "urdf"
    return None


def urdf_path(name: str) -> Path:
    """Path of a committed URDF, e.g. ``urdf_path("uarm_dem")``."""
    path = repo_urdf_dir() / (name if name.endswith(".urdf") else f"{name}.urdf")
    if not path.is_file():
        raise InvalidModelError(str(path), "no such committed URDF")
    return path
