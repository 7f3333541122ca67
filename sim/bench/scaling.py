"""The ``scaling`` section: cost per period of the constrained plant (RK4 step + sensors)
against the number of joints (2 to 12, random spatial chains), beside its raw Pinocchio floor
and MuJoCo's RK4 step of the same chain; a figure (PNG + SVG) and its numbers
(``scaling.json``) under ``results/bench``."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pin_dem import DEMModel
from pin_dem.sim.bench.external import mjcf_from_pinocchio
from pin_dem.sim.bench.timing import time_us

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _random_spatial_dem(n: int, seed: int) -> DEMModel:
    """A DEM of a random spatial chain with n revolute joints (passive ZYX root first)."""
    from pin_dem.description import Body, Chain, Joint

    rng = np.random.default_rng(seed)

    def rot(axis_angle: np.ndarray) -> np.ndarray:
        return np.asarray(pin.exp3(axis_angle))

    def inertia(mass: float, size: float) -> np.ndarray:
        a, b, c = rng.uniform(0.3, 1.0, 3) * size
        R = rot(rng.normal(size=3))
        return R @ np.diag(mass / 12 * np.array([b * b + c * c, a * a + c * c,
                                                  a * a + b * b])) @ R.T

    bodies = [Body("link0", 2.0, rng.uniform(-0.05, 0.05, 3), inertia(2.0, 0.4))]
    joints = []
    for k in range(n):
        mass, length = float(rng.uniform(0.5, 3.0)), float(rng.uniform(0.2, 0.5))
        bodies.append(Body(f"link{k + 1}", mass, np.array([0.5 * length, 0.0, 0.0]),
                           inertia(mass, length)))
        joints.append(Joint(f"joint{k + 1}", rot(rng.uniform(-0.6, 0.6, 3)),
                            np.array([float(rng.uniform(0.2, 0.5)), 0.0, 0.0]),
                            rng.normal(size=3)))
    chain = Chain(f"random{n}", tuple(bodies), tuple(joints), "tip", np.eye(3),
                  np.array([0.2, 0.0, 0.0]))
    return DEMModel(chain)


def bench_scaling(joints: list[int], repeat: int, budget: float) -> list[dict[str, Any]]:
    """Plant period (RK4 step under a plane constraint + sensors) against n (module doc)."""
    try:
        import mujoco
    except ImportError:
        mujoco = None
    calls = {n: _scaling_calls(n, mujoco) for n in joints}
    best = {n: dict.fromkeys(calls[n], math.inf) for n in joints}
    # round robin over n: a slow spell of a shared machine hits every n alike
    for _ in range(repeat):
        for n in joints:
            for key, fn in calls[n].items():
                best[n][key] = min(best[n][key], time_us(fn, 1, budget))
    rows = []
    for n in joints:
        dem_nv = n + 3
        rows.append({"n_joints": n, "nv": dem_nv, **best[n]})
        print(f"  n = {n}: plant period {best[n]['plant_period_us']:.1f} us, Pinocchio floor "
              f"{best[n]['pinocchio_floor_us']:.1f} us", file=sys.stderr)
    return rows


def _scaling_calls(n: int, mujoco: Any) -> dict[str, Callable[[], object]]:
    """The timed calls of one n of :func:`bench_scaling`."""
    from pin_dem.control import PlaneConstraint
    from pin_dem.sim.plants import DEMPlant

    dem = _random_spatial_dem(n, seed=n)
    rng = np.random.default_rng(1)
    q0 = rng.uniform(-0.3, 0.3, dem.nq)
    p_a0 = dem.ee_placement(q0).translation  # the end-effector position (any n)
    plane = PlaneConstraint(point=p_a0, normal=np.array([0.0, 0.0, 1.0]))
    plant = DEMPlant(dem, plane)
    plant.reset(q0, np.zeros(dem.nv))
    tau = np.zeros(dem.n_active)
    plant.accel(plant.t, plant.q, plant.v, tau)

    def period() -> None:
        plant.output()
        plant.step(tau, 1e-3)

    m, d, ee = plant.model, plant.data, plant.ee
    q, v = q0, np.full(dem.nv, 0.1)
    A, gamma, tf = np.ones((1, dem.nv)), np.zeros(1), np.zeros(dem.nv)

    def floor() -> None:
        for _ in range(4):
            pin.computeAllTerms(m, d, q, v)
            pin.updateFramePlacement(m, d, ee)
            pin.getFrameJacobian(m, d, ee, _LWA)
            pin.getFrameClassicalAcceleration(m, d, ee, _LWA)
        for _ in range(5):
            pin.forwardDynamics(m, d, tf, A, gamma, 0.0)

    calls: dict[str, Callable[[], object]] = {
        "plant_period_us": period, "pinocchio_floor_us": floor,
        "mass_matrix_us": lambda: dem.mass_matrix(q), "crba_us": lambda: pin.crba(m, d, q)}
    if mujoco is not None:
        mj = mujoco.MjModel.from_xml_string(mjcf_from_pinocchio(dem._vmodel, f"r{n}"))
        md = mujoco.MjData(mj)
        md.qpos[:] = q0
        calls["mujoco_rk4_step_us"] = lambda: mujoco.mj_step(mj, md)
    return calls


def plot_scaling(rows: list[dict[str, Any]], folder: Path) -> list[Path]:
    """us per period against n (log scale), PNG + SVG, and the rows beside them
    (``scaling.json``, read by the ``speed`` section's report)."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["n_joints"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.plot(n, [r["plant_period_us"] for r in rows], "o-",
            label="pin-dem plant period (RK4 + constraint + sensors)")
    ax.plot(n, [r["pinocchio_floor_us"] for r in rows], "s--",
            label="its raw Pinocchio calls (floor)")
    if all("mujoco_rk4_step_us" in r for r in rows):
        ax.plot(n, [r["mujoco_rk4_step_us"] for r in rows], "^:",
                label="MuJoCo mj_step, RK4, unconstrained")
    ax.set_xlabel("active joints n (random spatial chains, ZYX passive root)")
    ax.set_ylabel("CPU time per 1 ms period [us]")
    ax.set_yscale("log")
    ticks = [t for t in (5, 10, 20, 50, 100, 200, 500, 1000)
             if min(ax.get_ylim()) <= t <= max(ax.get_ylim())]
    ax.set_yticks(ticks, [str(t) for t in ticks])
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    # below the axes: inside, it covers the lowest curve
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2,
              frameon=False)
    fig.tight_layout()
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / "scaling.png", folder / "scaling.svg"]
    for p in paths:
        fig.savefig(p, dpi=120)
    plt.close(fig)
    (folder / SCALING_JSON).write_text(json.dumps(rows, indent=2) + "\n")
    return paths


SCALING_JSON = "scaling.json"


def growth(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The cost growth of a plant period from the fewest to the most joints measured."""
    lo = min(rows, key=lambda r: r["n_joints"])
    hi = max(rows, key=lambda r: r["n_joints"])
    return {"n_from": lo["n_joints"], "n_to": hi["n_joints"],
            "plant_period_us": [lo["plant_period_us"], hi["plant_period_us"]],
            "factor": hi["plant_period_us"] / lo["plant_period_us"]}


def figure_reference(folder: Path) -> dict[str, Any]:
    """What the last ``scaling`` run left in ``folder``: its figures and the cost growth, or
    the command that makes them when they are missing."""
    paths = [folder / "scaling.png", folder / "scaling.svg"]
    data = folder / SCALING_JSON
    if not (all(p.is_file() for p in paths) and data.is_file()):
        return {"figures": None, "missing": f"pin-dem bench --only scaling --out {folder}"}
    return {"figures": [str(p) for p in paths], **growth(json.loads(data.read_text()))}


def table(rows: list[dict[str, Any]]) -> str:
    """The console table of :func:`bench_scaling`."""
    out = [f"{'n':>3} {'plant period':>13} {'pin floor':>10} {'mujoco rk4':>11}  [us]"]
    out += [f"{r['n_joints']:>3} {r['plant_period_us']:>13.1f} "
            f"{r['pinocchio_floor_us']:>10.1f} {r.get('mujoco_rk4_step_us', math.nan):>11.1f}"
            for r in rows]
    return "\n".join(out)

