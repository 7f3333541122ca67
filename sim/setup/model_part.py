"""The part of a setup that the robot file and the model sections fix: the nominal and plant
DEM models, the start state and the constraints, checked once per robot file version and
``[task]``, ``[initial]``, ``[uncertainty]``, ``[constraint]`` sections (and
``sim.min_hadamard``) and kept in this process (:func:`model_part`); a gain sweep or a
campaign over other keys builds it once. The models are templates: every setup gets copies
of its own (:meth:`pin_dem.DEMModel.owned_copy`); chains, constraints and references are
frozen and shared."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import shlex
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pin_dem import DEMModel, chain_from_urdf
from pin_dem.control import (
    CircleConstraint,
    Constraint,
    LineConstraint,
    PlaneConstraint,
    PositionConstraint,
    QuinticReference,
)
from pin_dem.description import Chain
from pin_dem.errors import ConstraintViolationError, ScenarioError, SingularConfigurationError
from pin_dem.examples import repo_urdf_dir
from pin_dem.memo import recall, remember
from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.setup.sections import ConstraintConfig
from pin_dem.sim.setup.uncertainty import perturb_dem
from pin_dem.task_coords import TaskCoordinates, TaskCoordinatesError
from pin_dem.task_space import hadamard_ratio
from pin_dem.urdf_io import urdf_role


def resolve_urdf(name: str) -> Path:
    """A committed URDF by name (``uarm_dem``) or a path."""
    return _locate(name)[0]


def _locate(name: str) -> tuple[Path, os.stat_result]:
    """(:func:`resolve_urdf` of ``name``, the file's stat): one stat per place looked at."""
    for p in (name, _shipped_path(name)):
        try:
            st = os.stat(p)
        except (OSError, ValueError):  # missing, or a name the OS refuses
            continue
        if stat.S_ISREG(st.st_mode):
            return (Path(p) if isinstance(p, str) else p), st
    raise ScenarioError("robot.dem", f"no URDF named {name!r} (looked in {_shipped_dir()})")


@functools.lru_cache(maxsize=256)
def _shipped_path(name: str) -> Path:
    """Where the shipped URDF ``name`` (``.urdf`` added unless given) would be."""
    return _shipped_dir() / (name if name.endswith(".urdf") else f"{name}.urdf")


@functools.cache
def _shipped_dir() -> Path:
    """:func:`pin_dem.examples.repo_urdf_dir`, found once per process (a campaign resolves
    the robot once per trial)."""
    return repo_urdf_dir()


def make_constraint(sc: Scenario, p_a0: np.ndarray, real: bool = False) -> Constraint:
    """The nominal constraint through the initial end-effector position ``p_a0`` [m], offset by
    ``-plant_offset_m`` along its unit normal; ``real=True``: the plant's surface (through
    ``p_a0``, turned by ``plant_tilt_rad``), see :class:`sim.setup.sections.ConstraintConfig`."""
    cfg = sc.constraint
    normal = np.asarray(cfg.normal, dtype=float)
    if cfg.plant_offset_m != 0.0 or cfg.plant_tilt_rad != 0.0:
        if normal.shape != p_a0.shape:
            raise ScenarioError("constraint.normal", f"needs {p_a0.size} entries")
        if cfg.point:
            raise ScenarioError("constraint.point", "plant_tilt_rad / plant_offset_m need the "
                                "constraint through the start point (no point)")
        unit = normal / np.linalg.norm(normal)
        if real and cfg.plant_tilt_rad != 0.0:
            normal = _tilted_normal(cfg, normal)
        elif not real:
            p_a0 = p_a0 - cfg.plant_offset_m * unit
    if cfg.point:
        point = np.asarray(cfg.point, dtype=float)
        if point.shape != p_a0.shape:
            raise ScenarioError("constraint.point", f"needs {p_a0.size} entries")
        if cfg.kind == "circle":
            raise ScenarioError("constraint.point", "not used by a circle (give radius)")
        p_a0 = point
    if normal.shape != p_a0.shape:
        raise ScenarioError("constraint.normal", f"needs {p_a0.size} entries for this robot")
    if cfg.kind == "line":
        if p_a0.size != 2:
            raise ScenarioError("constraint.kind", "a line needs a planar robot")
        return LineConstraint(point=p_a0, normal=normal, x1_index=cfg.x1_index)
    if cfg.kind == "plane":
        if p_a0.size != 3:
            raise ScenarioError("constraint.kind", "a plane needs a spatial robot")
        return PlaneConstraint(point=p_a0, normal=normal, x1_index=cfg.x1_index)
    if p_a0.size != 2:
        raise ScenarioError("constraint.kind", "a circle needs a planar robot")
    centre = p_a0 - cfg.radius * normal / np.linalg.norm(normal)
    return CircleConstraint.through(p_a0, centre, x1_index=cfg.x1_index)


def _tilted_normal(cfg: ConstraintConfig, normal: np.ndarray) -> np.ndarray:
    """The real surface's normal: a line's turned by ``plant_tilt_rad`` [rad] in its plane; a
    plane's turned by it about the axis ``a = unit(n x e_k)`` of the plane, ``e_k`` the unit
    vector of the first coordinate it moves along (``x1_index[0]``), so that the real plane
    rises or falls along that coordinate (Rodrigues' formula with ``a . n = 0``: ``n cos +
    (a x n) sin``)."""
    c, s_ = math.cos(cfg.plant_tilt_rad), math.sin(cfg.plant_tilt_rad)
    if normal.size == 2:
        return np.array([c * normal[0] - s_ * normal[1], s_ * normal[0] + c * normal[1]])
    x1 = cfg.x1_index or PlaneConstraint(point=np.zeros(3), normal=normal).x1_index
    e = np.zeros(3)
    e[x1[0]] = 1.0
    a = np.cross(normal, e)
    if not np.linalg.norm(a) > 1e-9 * np.linalg.norm(normal):
        raise ScenarioError("constraint.plant_tilt_rad", f"the plane's normal is along "
                            f"coordinate {x1[0]}, the first one it moves along "
                            "(constraint.x1_index): no tilt axis in the plane")
    a = a / np.linalg.norm(a)
    return c * normal + s_ * np.cross(a, normal)


#: parsed robot files by (device, inode, modification time, size): a campaign builds one
#: setup per trial from the same file (the chain is frozen, so sharing it is safe)
_CHAINS: dict[tuple[int, int, int, int], tuple[str | None, Chain | None, str]] = {}


def _read_robot(path: Path) -> tuple[str | None, Chain | None, str]:
    """(role marker, chain, text) of a DEM URDF, parsed once per file version (the file by
    device and inode: one stat, whatever name or link reaches it)."""
    return _read_robot_keyed(path)[1]


def _read_robot_keyed(path: Path, st: os.stat_result | None = None
                      ) -> tuple[tuple[int, int, int, int],
                                 tuple[str | None, Chain | None, str]]:
    """(the file's version key, :func:`_read_robot`); ``st``: the file's stat when the
    caller has it."""
    st = os.stat(path) if st is None else st
    key = (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)

    def read() -> tuple[str | None, Chain | None, str]:
        role = urdf_role(path)
        return role, chain_from_urdf(path) if role != "sm" else None, path.read_text()

    return key, recall(_CHAINS, key, read)


@dataclass(frozen=True)
class ModelPart:
    """The part of a setup fixed by the robot file and the ``[task]``, ``[initial]``,
    ``[uncertainty]`` and ``[constraint]`` sections (and ``sim.min_hadamard``), checked:
    the models of a kept part are templates (each setup gets :meth:`DEMModel.owned_copy`),
    the chains and constraints are frozen (shared)."""

    nominal: DEMModel
    plant_chain: Chain
    plant_dem: DEMModel
    q0: np.ndarray
    v0: np.ndarray
    p_a0: np.ndarray
    surface: Constraint
    plant_con: Constraint
    constraint: Constraint
    #: the references of this part by [reference] section (:func:`make_reference`)
    refs: dict[object, QuinticReference] = dataclasses.field(default_factory=dict)
    #: numbers of the template models, computed once per part (the compiled
    #: period's model parameters: sim.loop.compiled.numbers)
    numbers: dict[object, np.ndarray] = dataclasses.field(default_factory=dict)


#: checked model parts by (robot file version, task, initial, uncertainty, constraint,
#: min_hadamard): a gain sweep or a campaign over non-model keys builds them once
_PARTS: dict[tuple[object, ...], ModelPart] = {}
#: the keys of parts built once (kept the second time: :func:`model_part`)
_SEEN: dict[tuple[object, ...], bool] = {}


def _checked_part(sc: Scenario, nominal_chain: Chain, text: str) -> ModelPart:
    """The nominal and plant models, the start state and the constraints of ``sc``, with
    every check of them (the errors :func:`sim.setup.build.build` raises)."""
    try:
        task = TaskCoordinates(sc.task.controlled, sc.task.extra)
        nominal = DEMModel(nominal_chain, text, task=task)
    except TaskCoordinatesError as exc:
        raise ScenarioError(exc.key, str(exc).split(": ", 1)[1]) from exc
    q0 = np.asarray(sc.initial.q, dtype=float)
    if nominal.task_error is not None:  # e.g. seven joints and no [task] extra
        raise ScenarioError(nominal.task_error.key, str(nominal.task_error).split(": ", 1)[1])
    R_ref = None
    if nominal.base_rooted:  # orientation rows relative to the start: they start at zero
        if q0.shape != (nominal.nq,):
            raise ScenarioError("initial.q", f"needs {nominal.nq} entries, got {q0.size}")
        R_ref = nominal.ee_placement(q0).rotation
        nominal = nominal.with_task(task, R_ref)
    plant_chain = perturb_dem(nominal_chain, sc.uncertainty)
    plant_dem = DEMModel(plant_chain, task=task, orientation_ref=R_ref)
    v0 = np.zeros(nominal.nv) if not sc.initial.v else np.asarray(sc.initial.v, dtype=float)
    if q0.shape != (nominal.nq,):
        raise ScenarioError("initial.q", f"needs {nominal.nq} entries, got {q0.size}")
    if v0.shape != (nominal.nv,):
        raise ScenarioError("initial.v", f"needs {nominal.nv} entries, got {v0.size}")
    if not plant_dem.square:
        raise ScenarioError("robot.dem", f"the task Jacobian is {plant_dem.task_dim} x "
                            f"{plant_dem.nv}: the controllers need it square")
    J0 = plant_dem.task_jacobian(q0)
    det, ratio = hadamard_ratio(J0)
    if ratio < sc.sim.min_hadamard:
        raise SingularConfigurationError(q0, det, ratio, sc.sim.min_hadamard)
    p0 = plant_dem.task_vector(q0)
    # the surface acts on the end-effector position (the last rows of the paper's p, the
    # first three of a base-rooted p_a)
    pos = slice(plant_dem.n_u, plant_dem.n_u + 3) if plant_dem.base_rooted \
        else slice(plant_dem.n_u, None)
    p_a0 = p0[plant_dem.n_u:]
    pos0 = p0[pos]
    surface = make_constraint(sc, pos0)
    exact = sc.constraint.plant_offset_m == 0.0 and sc.constraint.plant_tilt_rad == 0.0
    plant_con = surface if exact else make_constraint(sc, pos0, real=True)
    constraint: Constraint = PositionConstraint(surface, nominal.n_active) \
        if plant_dem.base_rooted else surface
    phi0 = plant_con.phi(pos0)
    if np.abs(phi0).max() > 1e-9:  # a given constraint point off the initial end-effector
        raise ConstraintViolationError(phi0, 1e-9)
    tangent = plant_con.J_c(pos0) @ (J0[pos] @ v0)
    if np.abs(tangent).max() > 1e-9:
        raise ScenarioError("initial.v", f"the end-effector velocity leaves the constraint "
                            f"(d phi/dt = {tangent} at t = 0)")
    for a in (q0, v0, p_a0):
        a.setflags(write=False)
    return ModelPart(nominal, plant_chain, plant_dem, q0, v0, p_a0, surface, plant_con,
                   constraint)


def exact_key(*sections: object) -> str:
    """A memo key of scenario sections that tells every number apart: their repr, which
    spells each float exactly and keeps the sign of a zero (equal sections compare -0.0 equal
    to 0.0, yet sin, atan2 or a division give other bits for it)."""
    return repr(sections)


def model_part(sc: Scenario) -> tuple[Chain, ModelPart, bool]:
    """(the nominal DEM chain, the checked :class:`ModelPart` of ``sc``, whether the part is
    the caller's own). A part is kept from the second time its key (the robot file by
    version, the model sections) is seen: from then on it comes from the memo, its models
    templates to copy (``False``); before, it is built for this caller alone, who may take
    its models as they are (``True``: a campaign drawing new model numbers per trial pays
    no copy and fills no memo)."""
    path, st = _locate(sc.robot.dem)
    file_key, (role, nominal_chain, text) = _read_robot_keyed(path, st)
    if role == "sm":
        dem_file = f"{path.stem}_dem.urdf"
        raise ScenarioError("robot.dem", f"'{path}' is an SM URDF (the free-floating robot); "
                            "give its DEM (written by: pin-dem dem "
                            f"{shlex.quote(str(path))} -o {shlex.quote(dem_file)})")
    assert nominal_chain is not None  # parsed for every role but "sm"
    key = (file_key, exact_key(sc.task, sc.initial, sc.uncertainty, sc.constraint,
                               sc.sim.min_hadamard))
    part = _PARTS.get(key)
    if part is not None:
        return nominal_chain, part, False
    part = _checked_part(sc, nominal_chain, text)
    if key not in _SEEN:  # the first time: not kept
        remember(_SEEN, key, True, limit=256)
        return nominal_chain, part, True
    remember(_PARTS, key, part)
    return nominal_chain, part, False
