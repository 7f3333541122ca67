"""A run directory as frames to draw, subsampled to a display rate.

Per frame: body placements of the DEM and of the SM it stands for, end-effector, reference
point and contact force.

Everything is in the inertial frame (the DEM's passive joint = the SM's centre of mass at the
origin) in [m]; planar runs get z = 0. The SM state comes from the DEM coordinates
``qdem*`` through :meth:`pin_dem.SMModel.state_from_dem` (DEM plant: the SM is
``dem_to_sm(plant DEM, robot.sm_base_mass)``), or directly from ``q*`` for an SM plant.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pin_dem import DEMModel, SMModel, chain_from_urdf, dem_to_sm, sm_to_dem
from pin_dem.description import Chain
from pin_dem.errors import PinDemError
from pin_dem.sim.setup.build import make_constraint
from pin_dem.sim.setup.scenario import Scenario, scenario_from_dict
from pin_dem.task_coords import TaskCoordinates

Array = NDArray[np.float64]


class ReplayError(PinDemError):
    """A run directory that cannot be replayed (missing file, missing columns)."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


@dataclass(frozen=True)
class Replay:
    """Frames of a run, ``F`` of them at ``fps`` frames per simulated second.

    Attributes:
        name: scenario name; plant: "dem" or "sm"; planar: robot moves in the x-y plane.
        t: (F,) simulated time of each frame [s].
        dem_chain, sm_chain: the plant's DEM and the SM it stands for.
        dem_oMb, sm_oMb: body name -> (F, 4, 4) placement of the body frame [m].
        dem_ee, sm_ee: (F, 3) end-effector positions [m].
        sm_com: (F, 3) centre of mass of the SM [m] (the origin for a DEM plant).
        ref: (F, 3) reference point, the constraint lifted at x1^d(t) [m].
        force: (F, 3) contact force on the end-effector, J_c(p_a)^T lambda [N].
        constraint: kind ("line", "plane", "circle"), point [m], normal, radius [m],
            centre [m] (circle) of the contact constraint.
        robot: the scenario's ``robot.dem`` (a shipped name or a path).
    """

    name: str
    plant: str
    planar: bool
    fps: float
    t: Array
    dem_chain: Chain
    sm_chain: Chain
    dem_oMb: dict[str, Array]
    sm_oMb: dict[str, Array]
    dem_ee: Array
    sm_ee: Array
    sm_com: Array
    ref: Array
    force: Array
    constraint: dict[str, object]
    robot: str = ""

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Simulated time spanned by the frames [s]."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0


def read_trajectory(path: Path) -> dict[str, Array]:
    """trajectory.csv as column name -> (N,) array."""
    if not path.is_file():
        raise ReplayError(str(path), "no trajectory.csv (is this a run directory?)")
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    with path.open("rb") as fh:
        fh.seek(max(path.stat().st_size - 1, 0))
        if fh.read(1) != b"\n":  # every row written by a run ends with a newline
            raise ReplayError(str(path), "truncated CSV (the last row is incomplete)")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:  # a cut last row, a non-number
        raise ReplayError(str(path), f"truncated or malformed CSV ({exc})") from exc
    if data.shape[0] == 0:
        raise ReplayError(str(path), "trajectory.csv has no samples")
    if data.shape[1] != len(header) or "t" not in header:
        raise ReplayError(str(path), f"{data.shape[1]} columns of data for a header of "
                          f"{len(header)} names (truncated or malformed CSV)")
    return {name: data[:, i] for i, name in enumerate(header)}


def group(cols: dict[str, Array], prefix: str) -> Array:
    """Columns ``prefix0, prefix1, ...`` stacked as (N, k); (N, 0) when absent."""
    pat = re.compile(rf"^{re.escape(prefix)}(\d+)$")
    found = sorted((int(m.group(1)), name) for name in cols if (m := pat.match(name)))
    n = next(iter(cols.values())).size
    return np.column_stack([cols[name] for _, name in found]) if found else np.zeros((n, 0))


def frame_indices(t: Array, fps: float) -> NDArray[np.intp]:
    """Return the indices of the samples nearest to a uniform ``fps`` clock over ``t``."""
    if fps <= 0:
        raise ReplayError("fps", f"must be positive, got {fps}")
    n = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    clock = t[0] + np.arange(n) / fps
    idx = np.clip(np.searchsorted(t, clock), 0, t.size - 1)
    prev = np.clip(idx - 1, 0, t.size - 1)
    closer = np.abs(t[prev] - clock) < np.abs(t[idx] - clock)
    return np.asarray(np.where(closer, prev, idx), dtype=np.intp)


def body_placements(model: pin.Model, data: pin.Data, chain: Chain,
                    qs: Array) -> tuple[dict[str, Array], Array, Array]:
    """Return body-frame placements, end-effector positions and centres of mass per row."""
    ids = {b.name: model.getFrameId(b.name) for b in chain.bodies}
    ee = model.getFrameId(chain.ee_name)
    out = {name: np.zeros((qs.shape[0], 4, 4)) for name in ids}
    p_ee = np.zeros((qs.shape[0], 3))
    com = np.zeros((qs.shape[0], 3))
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(model, data, q)
        for name, fid in ids.items():
            out[name][k] = data.oMf[fid].homogeneous
        p_ee[k] = data.oMf[ee].translation
        com[k] = pin.centerOfMass(model, data, q)
    return out, p_ee, com


def _pad3(x: Array) -> Array:
    return np.pad(x, ((0, 0), (0, 3 - x.shape[1]))) if x.shape[1] < 3 else x


def load_replay(run_dir: str | Path, fps: float = 30.0) -> Replay:
    """Read a run directory (trajectory.csv, plant.urdf, config.json) into frames."""
    run = Path(run_dir)
    cols = read_trajectory(run / "trajectory.csv")
    cfg_path = run / "config.json"
    if not cfg_path.is_file():
        raise ReplayError(str(cfg_path), "no config.json")
    try:
        sc: Scenario = scenario_from_dict(json.loads(cfg_path.read_text())["scenario"])
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ReplayError(str(cfg_path), f"not a run's config.json (broken JSON or no "
                          f"'scenario' table: {exc})") from exc
    plant_chain = chain_from_urdf(run / "plant.urdf")
    kind = sc.plant_kind  # the MuJoCo plant logs the SM state in Pinocchio coordinates
    if kind in ("sm", "mujoco"):
        sm_chain, dem_chain = plant_chain, sm_to_dem(plant_chain)
    else:
        dem_chain, sm_chain = plant_chain, dem_to_sm(plant_chain, sc.robot.sm_base_mass)
    # the run's task coordinates (the layout of the logged p; R_ref does not move positions)
    dem = DEMModel(dem_chain, task=TaskCoordinates(sc.task.controlled, sc.task.extra))
    sm = SMModel(sm_chain)

    t_all = cols["t"]
    idx = frame_indices(t_all, fps)
    q_dem = group(cols, "qdem")[idx]
    if q_dem.shape[1] != dem.nq:
        raise ReplayError(str(run), f"expected {dem.nq} qdem columns, got {q_dem.shape[1]}")
    if kind in ("sm", "mujoco"):
        q_sm = group(cols, "q")[idx]
    else:
        zeros = np.zeros(dem.nv)
        q_sm = np.array([sm.state_from_dem(q, zeros)[0] for q in q_dem])
    dem_oMb, dem_ee, _ = body_placements(dem.model, dem.data, dem_chain, q_dem)
    sm_oMb, sm_ee, sm_com = body_placements(sm.model, sm.data, sm_chain, q_sm)
    if kind == "dem" and sc.plant.com_translation:  # q = [q_DEM, c]: both drawn at the CoM c
        c = _pad3(group(cols, "q")[idx, dem.nq:])
        for placements in (dem_oMb, sm_oMb):
            for M in placements.values():
                M[:, :3, 3] += c
        for points in (dem_ee, sm_ee, sm_com):
            points += c

    n_u = dem.n_u
    # the end-effector position rows of p (a base-rooted p_a holds the held angles after them)
    pos = slice(n_u, n_u + 3) if dem.base_rooted else slice(n_u, None)
    p_all = group(cols, "p")
    p_a = p_all[idx, pos]
    # the constraint through the DEM's initial end-effector (the MuJoCo plant may start
    # pressed into its surface by micrometres: its first measured p is not on the constraint)
    p_a0 = dem.ee_placement(q_dem[0]).translation[: p_a.shape[1]] if kind == "mujoco" \
        else p_all[0, pos]
    con = make_constraint(sc, p_a0)
    x1d = group(cols, "x1d_")[idx][:, : con.r]
    lam = group(cols, "lam")[idx]
    ref = np.array([con.lift(x) for x in x1d]) if x1d.shape[1] else p_a.copy()
    force = np.array([con.J_c(p).T @ lm for p, lm in zip(p_a, lam, strict=True)])
    info: dict[str, object] = {"kind": sc.constraint.kind, "point": _pad3(p_a0.reshape(1, -1))[0]}
    if sc.constraint.kind == "circle":
        info["center"] = _pad3(np.asarray(con.center).reshape(1, -1))[0]  # type: ignore[attr-defined]
        info["radius"] = float(con.radius)  # type: ignore[attr-defined]
    else:
        info["normal"] = _pad3(np.asarray(con.normal).reshape(1, -1))[0]  # type: ignore[attr-defined]
    return Replay(name=sc.name, plant=kind, planar=dem.planar, fps=float(fps),
                  t=t_all[idx], dem_chain=dem_chain, sm_chain=sm_chain, dem_oMb=dem_oMb,
                  sm_oMb=sm_oMb, dem_ee=dem_ee, sm_ee=sm_ee, sm_com=sm_com, ref=_pad3(ref),
                  force=_pad3(force), constraint=info, robot=sc.robot.dem)
