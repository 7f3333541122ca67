"""``pin-dem bench``: what a period and a query cost, against raw Pinocchio, MuJoCo and the
Robotics Toolbox, all measured in one run (ratios mean something on a busy machine).

Sections of the report (``--json FILE`` writes it whole, the console gets tables):

- ``queries``: every ``pin_dem`` dynamics query beside the raw Pinocchio calls it wraps.
- ``closed_loop``: microseconds per control period of every shipped scenario for every
  registered loop (:func:`register_loop`: ``python``, its clear twin ``python_reference``, the
  frozen pre-issue-11 loop ``baseline`` when run from a source checkout, and whatever a
  backend adds, e.g. a compiled one), with the ratio to ``python``.
- ``floor``: the raw Pinocchio calls one period of ``paper_disturbed`` needs (4 Runge-Kutta
  stages and the sampling instant of the plant, the controller's Jacobian), timed alone.
- ``external``: MuJoCo (mass matrix, forward dynamics, an RK4 step of the free-floating UR5
  SM) and roboticstoolbox-python (inertia, Coriolis, Jacobian, forward dynamics of the UARM
  DEM written as DH links), each checked against Pinocchio before it is timed.
- ``scaling``: cost per period of the constrained plant (RK4 step + sensors) against the
  number of joints (2 to 12, random spatial chains), beside its raw Pinocchio floor and
  MuJoCo's RK4 step of the same chain; a figure (PNG + SVG) under ``results/bench``.
- ``trials``: paper_disturbed trials (build + run) per second with 1 and 2 processes.

Timings are per-call CPU time of this thread (``time.thread_time``), best of the repeats:
on a shared machine wall time mostly measures the neighbours. Benchmarks are never
asserted in the tests (``--quick`` is the suite's smoke test).
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
import timeit
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pin_dem import DEMModel, SMModel
from pin_dem.examples import urdf_path
from pin_dem.integrators import rk4_step
from pin_dem.sim.loop.run import RunResult, simulate
from pin_dem.sim.setup.build import Setup, build
from pin_dem.sim.setup.scenario import load_scenario

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
REPO = Path(__file__).resolve().parent.parent.parent
SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
DEFAULT_DIR = Path("results") / "bench"


# ------------------------------------------------------------------------ loop registry
@dataclass(frozen=True)
class LoopEntry:
    """A way to run a built setup's closed loop (a ``simulate`` backend)."""

    name: str
    run: Callable[[Setup], RunResult]
    description: str
    #: untimed preparation (e.g. building a compiled period); returns the timed run
    prepare: Callable[[Setup], Callable[[], RunResult]] | None = None


LOOPS: dict[str, LoopEntry] = {}


def register_loop(name: str, run: Callable[[Setup], RunResult], description: str,
                  prepare: Callable[[Setup], Callable[[], RunResult]] | None = None) -> None:
    """Add a closed-loop entry to the benchmark (e.g. a compiled backend:
    ``register_loop("compiled", lambda s: simulate(s, backend="compiled"), "...")``);
    ``prepare(setup)``, when given, does the untimed work and returns the timed run."""
    LOOPS[name] = LoopEntry(name, run, description, prepare)


register_loop("python", simulate, "pin_dem.sim.loop.run.simulate (the fast Python path)")
register_loop("python_reference", lambda s: simulate(s, reference=True),
              "simulate(reference=True), the slow clear twin")


def _register_baseline() -> None:
    """The frozen pre-issue-11 loop, from ``benchmarks/baseline_loop.py`` of a source
    checkout (absent from an installed wheel)."""
    folder = REPO / "benchmarks"
    if not (folder / "baseline_loop.py").is_file():
        return
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    from baseline_loop import simulate_baseline  # type: ignore[import-not-found]

    register_loop("baseline", simulate_baseline,
                  "frozen copy of the loop before issue 11 (benchmarks/baseline_loop.py)")


_register_baseline()


def _register_compiled() -> None:
    """The compiled batch path (``[fast]`` extra), in CasADi's virtual machine and as
    generated C; absent when casadi is not installed (no Python fallback is timed under a
    compiled name)."""
    from pin_dem.sim.loop.compiled import available

    if available() is not None:
        return
    from pin_dem.sim.loop.compiled.loop import CompiledLoop, simulate_compiled

    def prepared(codegen: bool) -> Callable[[Setup], Callable[[], RunResult]]:
        def prepare(setup: Setup) -> Callable[[], RunResult]:
            # build the chunk functions (and generate and compile the C, cached) outside the
            # timing, for both: building a 1000-period mapaccum is ~30 ms of CasADi work
            loop = CompiledLoop.build(setup, codegen=codegen).prepare()
            return loop.run
        return prepare

    register_loop("compiled", lambda s: simulate_compiled(s),
                  "simulate(backend='compiled'): CasADi VM over mapaccum chunks "
                  "(period built before timing)", prepared(False))
    register_loop("compiled-c", lambda s: simulate_compiled(s, codegen=True),
                  "simulate(backend='compiled-c'): generated C, gcc -O3 (compiled before "
                  "timing)", prepared(True))


_register_compiled()


# ---------------------------------------------------------------------------- timing
def time_us(fn: Callable[[], object], repeat: int, budget: float) -> float:
    """Best over ``repeat`` batches of the CPU time per call [us]; each batch ~``budget`` s."""
    fn()
    timer = timeit.Timer(fn, timer=time.thread_time)
    one = max(min(timer.repeat(repeat=3, number=1)), 1e-7)
    number = max(1, int(budget / one))
    return min(timer.repeat(repeat=repeat, number=number)) / number * 1e6


# --------------------------------------------------------------------------- queries
JOINT_SPACE = ("mass_matrix", "coriolis_matrix", "forward_dynamics", "inverse_dynamics",
               "forward_dynamics_derivatives")
TASK_SPACE = ("task_vector", "task_jacobian", "task_jacobian_dot", "task_mass",
              "task_dynamics")
#: (label, class, URDF, queries)
QUERY_MODELS = (
    ("uarm_dem", DEMModel, "uarm_dem", JOINT_SPACE + TASK_SPACE),
    ("spatial3_dem", DEMModel, "spatial3_dem", JOINT_SPACE + TASK_SPACE),
    ("ur5_sm", SMModel, "ur5_sm", JOINT_SPACE),
    ("ur5_dem", DEMModel, "ur5_dem", JOINT_SPACE),
)


def _state(rigid: DEMModel | SMModel, seed: int = 0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    nb = 1 if rigid.planar else 3
    q_dem = rng.uniform(-0.8, 0.8, nb + rigid.n_active)
    v_dem = rng.uniform(-0.5, 0.5, nb + rigid.n_active)
    if isinstance(rigid, SMModel):
        q, v = rigid.state_from_dem(q_dem, v_dem)
    else:
        q, v = q_dem, v_dem
    tau = rng.uniform(-1.0, 1.0, rigid.n_active)
    return q, v, tau, rigid.B_tau @ tau, rng.uniform(-1.0, 1.0, rigid.nv)


def query_calls(rigid: DEMModel | SMModel) -> dict[str, tuple[Callable[[], object],
                                                              Callable[[], object]]]:
    """query -> (the pin_dem call, the raw Pinocchio calls it makes)."""
    q, v, tau, tau_full, a = _state(rigid)
    m, d = rigid.model, rigid.data
    vm, vd = rigid._vmodel, rigid._vdata  # the spatial DEM's exact twin (pin_dem.dem)
    out: dict[str, tuple[Callable[[], object], Callable[[], object]]] = {
        "mass_matrix": (lambda: rigid.mass_matrix(q), lambda: pin.crba(m, d, q)),
        "coriolis_matrix": (lambda: rigid.coriolis_matrix(q, v),
                            lambda: pin.computeCoriolisMatrix(vm, vd, q, v)),
        "forward_dynamics": (lambda: rigid.forward_dynamics(q, v, tau),
                             lambda: pin.aba(m, d, q, v, tau_full)),
        "inverse_dynamics": (lambda: rigid.inverse_dynamics(q, v, a),
                             lambda: pin.rnea(m, d, q, v, a)),
        "forward_dynamics_derivatives": (
            lambda: rigid.forward_dynamics_derivatives(q, v, tau),
            lambda: pin.computeABADerivatives(vm, vd, q, v, tau_full)),
    }
    if isinstance(rigid, DEMModel):
        dem, ee = rigid, rigid._vee

        def raw_jacobian() -> object:
            pin.computeJointJacobians(vm, vd, q)
            pin.updateFramePlacement(vm, vd, ee)
            return pin.getFrameJacobian(vm, vd, ee, _LWA)

        def raw_jacobian_dot() -> object:
            pin.computeJointJacobiansTimeVariation(vm, vd, q, v)
            pin.updateFramePlacement(vm, vd, ee)
            return pin.getFrameJacobianTimeVariation(vm, vd, ee, _LWA)

        def raw_task_mass() -> object:
            pin.crba(m, d, q)
            return raw_jacobian()

        def raw_task_dynamics() -> object:
            pin.crba(m, d, q)
            pin.computeCoriolisMatrix(vm, vd, q, v)
            pin.updateFramePlacement(vm, vd, ee)
            pin.getFrameJacobian(vm, vd, ee, _LWA)
            return pin.getFrameJacobianTimeVariation(vm, vd, ee, _LWA)

        out.update({
            "task_vector": (lambda: dem.task_vector(q),
                            lambda: pin.framesForwardKinematics(vm, vd, q)),
            "task_jacobian": (lambda: dem.task_jacobian(q), raw_jacobian),
            "task_jacobian_dot": (lambda: dem.task_jacobian_dot(q, v), raw_jacobian_dot),
        })
        if dem.square:
            out.update({
                "task_mass": (lambda: dem.task_mass(q), raw_task_mass),
                "task_dynamics": (lambda: dem.task_dynamics(q, v), raw_task_dynamics),
            })
    return out


def _zyx_inline(R: np.ndarray) -> tuple[float, float, float]:
    return (math.atan2(R[1, 0], R[0, 0]), math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
            math.atan2(R[2, 1], R[2, 2]))


def _E_inv_inline(yaw: float, pitch: float) -> np.ndarray:
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    return np.array([[sp * cy / cp, sp * sy / cp, 1.0], [-sy, cy, 0.0], [cy / cp, sy / cp, 0.0]])


def _E_dot_inline(yaw: float, pitch: float, dy: float, dp: float) -> np.ndarray:
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    return np.array([[0.0, -cy * dy, -sy * cp * dy - cy * sp * dp],
                     [0.0, -sy * dy, cy * cp * dy - sy * sp * dp], [0.0, 0.0, -cp * dp]])


def inline_calls(dem: DEMModel) -> dict[str, Callable[[], object]]:
    """The task-space queries written inline, as a user would without pin_dem: the same
    Pinocchio calls and the same equations (eq. 3) in plain numpy (``numpy.linalg.inv``,
    ``@``), no argument checks, no result objects, no singularity check. The comparator for
    the wrapper's own overhead: Pinocchio has no task-space query in these coordinates, so
    the bare Pinocchio calls leave out the math. Each returns what the query returns (the
    tests hold them equal)."""
    q, v, _, _, _ = _state(dem)
    m, d = dem.model, dem.data
    vm, vd, ee = dem._vmodel, dem._vdata, dem._vee
    planar = dem.planar
    rows = [5, 0, 1]

    def p_of(oMf: pin.SE3) -> np.ndarray:
        if planar:
            t = oMf.translation
            return np.array([dem._phi_signs @ q + dem._phi0, t[0], t[1]])
        return np.concatenate([_zyx_inline(oMf.rotation), oMf.translation])

    def J_of(oMf: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
        J6 = pin.getFrameJacobian(vm, vd, ee, _LWA)
        if planar:
            return J6[rows], J6
        ang = _zyx_inline(oMf.rotation)
        return np.vstack([_E_inv_inline(ang[0], ang[1]) @ J6[3:], J6[:3]]), J6

    def Jdot_of(oMf: pin.SE3, J: np.ndarray) -> np.ndarray:
        dJ6 = pin.getFrameJacobianTimeVariation(vm, vd, ee, _LWA)
        if planar:
            return dJ6[rows]
        ang = _zyx_inline(oMf.rotation)
        rates = J[:3] @ v
        Ei = _E_inv_inline(ang[0], ang[1])
        Edot = _E_dot_inline(ang[0], ang[1], rates[0], rates[1])
        return np.vstack([Ei @ (dJ6[3:] - Edot @ J[:3]), dJ6[:3]])

    def full_M() -> np.ndarray:
        M = pin.crba(m, d, q)
        return np.triu(M) + np.triu(M, 1).T

    def task_vector() -> object:
        pin.forwardKinematics(vm, vd, q)
        return p_of(pin.updateFramePlacement(vm, vd, ee))

    def task_jacobian() -> object:
        pin.computeJointJacobians(vm, vd, q)
        return J_of(pin.updateFramePlacement(vm, vd, ee))[0]

    def task_jacobian_dot() -> object:
        pin.computeJointJacobiansTimeVariation(vm, vd, q, v)
        oMf = pin.updateFramePlacement(vm, vd, ee)
        return Jdot_of(oMf, J_of(oMf)[0])

    def task_mass() -> object:
        M = full_M()
        pin.computeJointJacobians(vm, vd, q)
        oMf = pin.updateFramePlacement(vm, vd, ee)
        J = J_of(oMf)[0]
        J_inv = np.linalg.inv(J)
        return p_of(oMf), J, J_inv, J_inv.T @ M @ J_inv

    def task_dynamics() -> object:
        M = full_M()
        C = pin.computeCoriolisMatrix(vm, vd, q, v)
        oMf = pin.updateFramePlacement(vm, vd, ee)
        J = J_of(oMf)[0]
        J_inv = np.linalg.inv(J)
        Jdot = Jdot_of(oMf, J)
        return (p_of(oMf), J, J_inv, J_inv.T @ M @ J_inv, Jdot,
                J_inv.T @ (C - M @ J_inv @ Jdot) @ J_inv)

    out: dict[str, Callable[[], object]] = {"task_vector": task_vector,
                                            "task_jacobian": task_jacobian,
                                            "task_jacobian_dot": task_jacobian_dot}
    if dem.square:
        out.update({"task_mass": task_mass, "task_dynamics": task_dynamics})
    return out


def bench_queries(repeat: int, budget: float) -> list[dict[str, Any]]:
    """us per call of every query, pin_dem and raw Pinocchio, and their ratio; for the
    task-space queries also the same computation written inline (:func:`inline_calls`) and
    the ratio to it (the wrapper's own overhead)."""
    rows = []
    for label, cls, urdf, queries in QUERY_MODELS:
        rigid = cls.from_urdf(urdf_path(urdf))
        calls = query_calls(rigid)
        inline = inline_calls(rigid) if isinstance(rigid, DEMModel) else {}
        for query in queries:
            ours, raw = calls[query]
            ours_us, raw_us = time_us(ours, repeat, budget), time_us(raw, repeat, budget)
            row = {"model": label, "nv": rigid.nv, "query": query, "wrapper_us": ours_us,
                   "raw_us": raw_us, "overhead_us": ours_us - raw_us,
                   "ratio": ours_us / raw_us}
            if query in inline:
                inline_us = time_us(inline[query], repeat, budget)
                row.update({"inline_us": inline_us, "ratio_inline": ours_us / inline_us})
            rows.append(row)
    return rows


# ------------------------------------------------------------------------ closed loop
def _per_period(entry: LoopEntry, scenario: Any) -> float:
    """us per period of one run; NaN when the entry does not run this plant (the frozen
    baseline has no copy of the MuJoCo plant)."""
    from pin_dem.sim.loop.compiled import CompiledPathUnavailable

    # time the loop on the bilateral plant: a one-sided scenario may stop at its first
    # pulling sample (paper_force at 2 ms: an outcome, not a cost)
    setup = build(scenario.replace(contact={"unilateral": False}))
    try:
        run = entry.prepare(setup) if entry.prepare is not None else partial(entry.run, setup)
        t0 = time.thread_time()
        res = run()
    except (NotImplementedError, CompiledPathUnavailable):
        return math.nan
    cpu = time.thread_time() - t0
    # a run that ends in an outcome (degraded: beyond the tolerances; contact_lost: a real
    # contact, e.g. MuJoCo's, that separates) still costs what its logged periods cost; an
    # error or divergence is a broken benchmark
    if res.status not in ("ok", "degraded", "contact_lost"):
        raise RuntimeError(f"{entry.name} on {scenario.name}: {res.error}")
    return 1e6 * cpu / res.log.count


def _has_mujoco() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def bench_closed_loop(duration: float | None, repeat: int,
                      loops: list[str] | None = None) -> list[dict[str, Any]]:
    """us per period of each shipped scenario and registered loop (interleaved repeats)."""
    names = loops or list(LOOPS)
    rows = []
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        sc = load_scenario(path.stem)
        if duration is not None:
            sc = sc.replace(sim={"duration": duration})
        if sc.plant_kind == "mujoco" and not _has_mujoco():
            from pin_dem.install import install_hint

            print(f"  {path.stem}: skipped (MuJoCo plant: mujoco is not installed; "
                  f"{install_hint('mujoco')})", file=sys.stderr)
            continue
        best = {n: math.inf for n in names}
        for _ in range(repeat):
            for n in names:
                us = _per_period(LOOPS[n], sc)
                best[n] = us if math.isnan(us) else min(best[n], us)
        for n in names:
            if math.isnan(best[n]):
                continue  # not available for this plant
            rows.append({"scenario": path.stem, "loop": n, "us_per_period": best[n],
                         "ratio_to_python": best[n] / best["python"] if "python" in best
                         else None})
        print(f"  {path.stem}: " + ", ".join(f"{n} {best[n]:.1f} us" for n in names
                                               if not math.isnan(best[n])), file=sys.stderr)
    return rows


def bench_floor(repeat: int, budget: float) -> dict[str, float]:
    """The raw Pinocchio calls of one paper_disturbed period (see module doc) [us]."""
    setup = build(load_scenario("paper_disturbed"))
    plant, nominal = setup.plant, setup.nominal
    m, d, ee = plant.model, plant.data, plant.ee
    q, v = plant.q.copy(), plant.v + 0.1
    tau_full = np.zeros(plant.rigid.nv)
    A, gamma = np.ones((1, plant.rigid.nv)), np.zeros(1)
    vm, vd, vee = nominal._vmodel, nominal._vdata, nominal._vee

    def stage() -> None:
        pin.computeAllTerms(m, d, q, v)
        pin.updateFramePlacement(m, d, ee)
        pin.getFrameJacobian(m, d, ee, _LWA)
        pin.getFrameClassicalAcceleration(m, d, ee, _LWA)

    def kkt() -> None:
        pin.forwardDynamics(m, d, tau_full, A, gamma, 0.0)

    def controller() -> None:
        pin.computeJointJacobians(vm, vd, q)
        pin.updateFramePlacement(vm, vd, vee)
        pin.getFrameJacobian(vm, vd, vee, _LWA)

    stage_us, kkt_us = time_us(stage, repeat, budget), time_us(kkt, repeat, budget)
    ctrl_us = time_us(controller, repeat, budget)
    plant_us = 4 * stage_us + 5 * kkt_us  # the sampling stage is the next period's first
    return {"plant_stage_us": stage_us, "kkt_solve_us": kkt_us, "controller_us": ctrl_us,
            "plant_us": plant_us, "period_us": plant_us + ctrl_us}


# --------------------------------------------------------------------- MuJoCo (optional)
def mjcf_from_pinocchio(model: pin.Model, name: str = "robot") -> str:
    """An MJCF text of a Pinocchio chain of revolute joints under a free-flyer, planar or
    fixed root (zero gravity): same bodies, placements and inertias. Free-flyer and planar
    roots become MuJoCo's free joint and slide-slide-hinge; their base velocity coordinates
    differ from Pinocchio's (world vs local), the joint-space blocks do not."""
    children: dict[int, list[int]] = {}
    for i in range(1, model.njoints):
        children.setdefault(model.parents[i], []).append(i)

    def fmt(a: Any) -> str:
        return " ".join(f"{float(x):.17g}" for x in np.asarray(a).ravel())

    def body(i: int, depth: int) -> str:
        j = model.joints[i]
        kind = j.shortname()
        M = model.jointPlacements[i]
        quat = pin.Quaternion(M.rotation)
        ind = "  " * depth
        if kind == "JointModelFreeFlyer":
            joint = f'{ind}  <freejoint name="root"/>\n'
        elif kind == "JointModelPlanar":
            joint = (f'{ind}  <joint name="root_x" type="slide" axis="1 0 0"/>\n'
                     f'{ind}  <joint name="root_y" type="slide" axis="0 1 0"/>\n'
                     f'{ind}  <joint name="root_th" type="hinge" axis="0 0 1"/>\n')
        elif kind in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            axis = {"JointModelRX": "1 0 0", "JointModelRY": "0 1 0",
                    "JointModelRZ": "0 0 1"}[kind]
            joint = f'{ind}  <joint name="{model.names[i]}" type="hinge" axis="{axis}"/>\n'
        elif kind == "JointModelRevoluteUnaligned":
            axis = fmt(j.extract().axis)
            joint = f'{ind}  <joint name="{model.names[i]}" type="hinge" axis="{axis}"/>\n'
        else:
            raise ValueError(f"no MJCF for a {kind}")
        Y = model.inertias[i]
        I = np.asarray(Y.inertia)
        mass = max(float(Y.mass), 1e-9)
        full = [I[0, 0] + 1e-12, I[1, 1] + 1e-12, I[2, 2] + 1e-12, I[0, 1], I[0, 2], I[1, 2]]
        inertial = (f'{ind}  <inertial pos="{fmt(Y.lever)}" mass="{mass:.17g}" '
                    f'fullinertia="{fmt(full)}"/>\n')
        inner = "".join(body(c, depth + 1) for c in children.get(i, []))
        return (f'{ind}<body name="b{i}" pos="{fmt(M.translation)}" '
                f'quat="{quat.w:.17g} {quat.x:.17g} {quat.y:.17g} {quat.z:.17g}">\n'
                f"{joint}{inertial}{inner}{ind}</body>\n")

    tree = "".join(body(c, 2) for c in children.get(0, []))
    return (f'<mujoco model="{name}">\n  <option gravity="0 0 0" integrator="RK4" '
            f'timestep="0.001"/>\n  <worldbody>\n{tree}  </worldbody>\n</mujoco>\n')


def _arm_block(rigid: SMModel | DEMModel) -> slice:
    return slice(rigid.nv - rigid.n_active, rigid.nv)


def bench_mujoco(repeat: int, budget: float) -> dict[str, Any]:
    """MuJoCo against Pinocchio and pin_dem on the free-floating UR5 SM."""
    try:
        import mujoco
    except ImportError:
        from pin_dem.install import install_hint

        return {"available": False, "reason": f"mujoco is not installed "
                                              f"({install_hint('bench')})"}
    sm = SMModel.from_urdf(urdf_path("ur5_sm"))
    mj = mujoco.MjModel.from_xml_string(mjcf_from_pinocchio(sm.model, "ur5_sm"))
    md = mujoco.MjData(mj)
    q, v, tau, tau_full, _ = _state(sm)
    arm = _arm_block(sm)
    na = sm.n_active
    # same configuration: base pose (MuJoCo quaternion w first), joint angles; arm rates only
    md.qpos[:3] = q[:3]
    md.qpos[3:7] = [q[6], q[3], q[4], q[5]]
    md.qpos[7:] = q[7:]
    v0 = np.zeros(sm.nv)
    v0[arm] = v[arm]
    md.qvel[:] = v0
    md.qfrc_applied[:] = tau_full
    mujoco.mj_forward(mj, md)
    M_mj = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, md, M_mj)
    M_pin = sm.mass_matrix(q)
    err_M = float(np.abs(M_mj[-na:, -na:] - M_pin[arm, arm]).max() / np.abs(M_pin).max())
    md.qvel[:] = 0.0
    mujoco.mj_forward(mj, md)
    a_pin = sm.forward_dynamics(q, np.zeros(sm.nv), tau)
    err_a = float(np.abs(md.qacc[-na:] - a_pin[arm]).max() / np.abs(a_pin[arm]).max())
    md.qvel[:] = v0
    m, d = sm.model, sm.data
    h = 1e-3

    def mj_mass() -> None:
        mujoco.mj_kinematics(mj, md)
        mujoco.mj_comPos(mj, md)
        mujoco.mj_crb(mj, md)

    def mj_fd() -> None:
        mujoco.mj_forward(mj, md)

    qpos0, qvel0 = md.qpos.copy(), md.qvel.copy()

    def mj_rk4() -> None:
        md.qpos[:], md.qvel[:] = qpos0, qvel0
        mujoco.mj_step(mj, md)

    def ours_rk4() -> None:
        rk4_step(m, lambda t, qq, vv: sm.forward_dynamics(qq, vv, tau), 0.0, q, v0, h, False)

    def raw_rk4() -> None:  # RK4 on the Lie group with raw ABA and integrate (no dIntegrate)
        a1 = pin.aba(m, d, q, v0, tau_full)
        q2 = pin.integrate(m, q, 0.5 * h * v0)
        v2 = v0 + 0.5 * h * a1
        a2 = pin.aba(m, d, q2, v2, tau_full)
        q3 = pin.integrate(m, q, 0.5 * h * v2)
        v3 = v0 + 0.5 * h * a2
        a3 = pin.aba(m, d, q3, v3, tau_full)
        q4 = pin.integrate(m, q, h * v3)
        v4 = v0 + h * a3
        pin.aba(m, d, q4, v4, tau_full)

    rows = []
    for what, ours, raw, mjf in (
            ("mass_matrix", lambda: sm.mass_matrix(q), lambda: pin.crba(m, d, q), mj_mass),
            ("forward_dynamics", lambda: sm.forward_dynamics(q, v0, tau),
             lambda: pin.aba(m, d, q, v0, tau_full), mj_fd),
            ("rk4_step", ours_rk4, raw_rk4, mj_rk4)):
        o, r, j = (time_us(f, repeat, budget) for f in (ours, raw, mjf))
        rows.append({"query": what, "pin_dem_us": o, "pinocchio_us": r, "mujoco_us": j,
                     "pin_dem_over_mujoco": o / j, "pinocchio_over_mujoco": r / j})
    return {"available": True, "model": "ur5_sm (free-flyer + 6 revolute)", "nv": sm.nv,
            "mujoco": mujoco.__version__,
            "agreement": {"arm_mass_matrix_rel": err_M, "arm_accel_at_rest_rel": err_a},
            "notes": "mj_forward is MuJoCo's whole forward pass (collision, constraint "
                     "machinery included, nothing to collide here); mass matrix = "
                     "mj_kinematics + mj_comPos + mj_crb; rk4_step = mj_step with the RK4 "
                     "integrator against pin_dem.integrators.rk4_step (Munthe-Kaas RK4 on "
                     "the free-flyer, with dIntegrate) and a raw ABA RK4",
            "results": rows}


# ------------------------------------------------------- roboticstoolbox (optional)
def _uarm_dh(dem: DEMModel) -> Any:
    """The planar UARM DEM as standard DH links (a = link length, alpha = 0) with the same
    masses, centres of mass and inertias; None if the chain is not a planar x-axis chain."""
    import roboticstoolbox as rtb

    c = dem.chain
    lengths = [j.translation[0] for j in c.joints] + [c.ee_translation[0]]
    straight = all(np.allclose(j.rotation, np.eye(3)) and np.allclose(j.translation[1:], 0)
                   and np.allclose(j.axis, [0, 0, 1]) for j in c.joints)
    if not (c.planar and straight and np.allclose(c.ee_translation[1:], 0)):
        return None
    links = [rtb.RevoluteDH(a=float(a), alpha=0.0, m=b.mass,
                            r=(b.com - np.array([a, 0.0, 0.0])).tolist(), I=b.inertia,
                            Jm=0.0, G=1.0, B=0.0, Tc=[0.0, 0.0])
             for a, b in zip(lengths, c.bodies, strict=True)]
    robot = rtb.DHRobot(links, name=c.name, gravity=[0.0, 0.0, 0.0])
    return robot


def bench_rtb(repeat: int, budget: float) -> dict[str, Any]:
    """roboticstoolbox-python against Pinocchio and pin_dem on the UARM DEM as DH."""
    try:
        import roboticstoolbox  # noqa: F401
    except ImportError:
        from pin_dem.install import install_hint

        return {"available": False, "reason": f"roboticstoolbox-python is not installed "
                                              f"({install_hint('bench')})"}
    dem = DEMModel.from_urdf(urdf_path("uarm_dem"))
    robot = _uarm_dh(dem)
    if robot is None:
        return {"available": False, "reason": "the UARM DEM is not a planar x-axis chain"}
    q, v, tau, tau_full, _ = _state(dem)
    m, d = dem.model, dem.data
    M_r = np.asarray(robot.inertia(q))
    C_r = np.asarray(robot.coriolis(q, v))
    a_r = np.asarray(robot.accel(q, v, tau_full))
    J_r = np.asarray(robot.jacob0(q))
    M_p, C_p = dem.mass_matrix(q), dem.coriolis_matrix(q, v)
    a_p = dem.forward_dynamics(q, v, tau_full)
    J_p = pin.computeFrameJacobian(m, d, q, dem.ee_frame, _LWA)

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))

    agreement = {"inertia_rel": rel(M_r, M_p), "coriolis_times_v_rel": rel(C_r @ v, C_p @ v),
                 "accel_rel": rel(a_r.ravel(), a_p), "jacobian_rel": rel(J_r, J_p)}
    rows = []
    for what, ours, raw, rt in (
            ("inertia", lambda: dem.mass_matrix(q), lambda: pin.crba(m, d, q),
             lambda: robot.inertia(q)),
            ("coriolis", lambda: dem.coriolis_matrix(q, v),
             lambda: pin.computeCoriolisMatrix(m, d, q, v), lambda: robot.coriolis(q, v)),
            ("jacobian", lambda: dem.task_jacobian(q),
             lambda: pin.computeFrameJacobian(m, d, q, dem.ee_frame, _LWA),
             lambda: robot.jacob0(q)),
            ("forward_dynamics", lambda: dem.forward_dynamics(q, v, tau),
             lambda: pin.aba(m, d, q, v, tau_full), lambda: robot.accel(q, v, tau_full))):
        o, r, t = (time_us(f, repeat, budget) for f in (ours, raw, rt))
        rows.append({"query": what, "pin_dem_us": o, "pinocchio_us": r, "rtb_us": t,
                     "rtb_over_pin_dem": t / o, "rtb_over_pinocchio": t / r})
    import roboticstoolbox as rtb

    return {"available": True, "model": "uarm_dem (3 revolute, standard DH)",
            "roboticstoolbox": rtb.__version__, "agreement": agreement,
            "notes": "coriolis compares C v (the factorisations of C differ); jacobian: "
                     "pin_dem's is the task Jacobian [phi, x, y] (3 x 3), rtb's and raw "
                     "Pinocchio's the 6 x 3 frame Jacobian", "results": rows}


# ---------------------------------------------------------------------------- scaling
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
    """us per period against n (log scale), PNG + SVG."""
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
    return paths


# ----------------------------------------------------------------------------- trials
def _trial(args: tuple[str, float | None]) -> int:
    name, duration = args
    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    return simulate(build(sc)).log.count


def bench_trials(count: int, duration: float | None,
                 processes: tuple[int, ...] = (1, 2)) -> list[dict[str, Any]]:
    """paper_disturbed trials (build + simulate) per second, wall clock, per process count."""
    import multiprocessing as mp

    rows = []
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    for p in processes:
        with ProcessPoolExecutor(p, mp_context=ctx) as ex:
            list(ex.map(_trial, [("paper_disturbed", 0.01)] * p))  # warm the workers
            t0 = time.perf_counter()
            samples = sum(ex.map(_trial, [("paper_disturbed", duration)] * count))
            wall = time.perf_counter() - t0
        rows.append({"processes": p, "trials": count, "wall_s": wall,
                     "trials_per_s": count / wall, "samples": samples})
        print(f"  {p} process(es): {count / wall:.2f} trials/s", file=sys.stderr)
    return rows


# ------------------------------------------------------------------------------- main
def run(quick: bool = False, sections: tuple[str, ...] | None = None) -> dict[str, Any]:
    """The whole report (see module doc)."""
    sec = sections or ("queries", "closed_loop", "floor", "external", "scaling", "trials")
    repeat, budget = (2, 2e-3) if quick else (7, 5e-2)
    report: dict[str, Any] = {"meta": {
        "quick": quick, "python": platform.python_version(), "pinocchio": pin.__version__,
        "numpy": np.__version__, "machine": platform.machine(), "cpus": os.cpu_count(),
        "loadavg": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "statistic": "best over repeats of the CPU time (thread_time) per call or period",
        "loops": {e.name: e.description for e in LOOPS.values()}}}
    if "queries" in sec:
        print("queries ...", file=sys.stderr)
        report["queries"] = bench_queries(repeat, budget)
    if "closed_loop" in sec:
        print("closed loop ...", file=sys.stderr)
        report["closed_loop"] = bench_closed_loop(0.05 if quick else 1.0, 1 if quick else 5)
    if "floor" in sec:
        report["floor"] = bench_floor(repeat, budget)
    if "external" in sec:
        print("MuJoCo, roboticstoolbox ...", file=sys.stderr)
        report["external"] = {"mujoco": bench_mujoco(repeat, budget),
                              "rtb": bench_rtb(repeat, budget)}
    if "scaling" in sec:
        print("scaling ...", file=sys.stderr)
        report["scaling"] = bench_scaling([2, 6] if quick else list(range(2, 13)),
                                          repeat, budget)
    if "trials" in sec:
        print("trials ...", file=sys.stderr)
        report["trials"] = bench_trials(2 if quick else 8, 0.05 if quick else None)
    return report


def tables(report: dict[str, Any]) -> str:
    """The console tables of a report."""
    out = []
    if "queries" in report:
        out.append(f"{'model':<13} {'nv':>3} {'query':<29} {'pin_dem':>8} {'raw pin':>8} "
                   f"{'ratio':>6} {'inline':>8} {'ratio':>6}   [us per call; inline = the "
                   "same math in plain numpy]")
        out += [f"{r['model']:<13} {r['nv']:>3} {r['query']:<29} {r['wrapper_us']:>8.2f} "
                f"{r['raw_us']:>8.2f} {r['ratio']:>6.2f}"
                + (f" {r['inline_us']:>8.2f} {r['ratio_inline']:>6.2f}" if "inline_us" in r
                   else "") for r in report["queries"]]
    if "closed_loop" in report:
        out.append("")
        out.append(f"{'scenario':<20} {'loop':<18} {'us/period':>10} {'/ python':>9}")
        out += [f"{r['scenario']:<20} {r['loop']:<18} {r['us_per_period']:>10.1f} "
                f"{r['ratio_to_python']:>9.2f}" for r in report["closed_loop"]]
    if "floor" in report:
        f = report["floor"]
        out.append(f"\nfloor (raw Pinocchio calls of one paper_disturbed period): "
                   f"{f['period_us']:.1f} us (plant {f['plant_us']:.1f}, controller "
                   f"{f['controller_us']:.1f})")
    for key, col in (("mujoco", "mujoco_us"), ("rtb", "rtb_us")):
        ext = report.get("external", {}).get(key)
        if not ext:
            continue
        if not ext["available"]:
            out.append(f"\n{key}: not run ({ext['reason']})")
            continue
        out.append(f"\n{key} on {ext['model']}: agreement "
                   + ", ".join(f"{k} {v:.1e}" for k, v in ext["agreement"].items()))
        out.append(f"{'query':<18} {'pin_dem':>9} {'pinocchio':>10} {key:>9}  [us]")
        out += [f"{r['query']:<18} {r['pin_dem_us']:>9.2f} {r['pinocchio_us']:>10.2f} "
                f"{r[col]:>9.2f}" for r in ext["results"]]
    if "scaling" in report:
        out.append(f"\n{'n':>3} {'plant period':>13} {'pin floor':>10} {'mujoco rk4':>11}  [us]")
        out += [f"{r['n_joints']:>3} {r['plant_period_us']:>13.1f} "
                f"{r['pinocchio_floor_us']:>10.1f} {r.get('mujoco_rk4_step_us', math.nan):>11.1f}"
                for r in report["scaling"]]
    if "trials" in report:
        out.append("")
        out += [f"{r['processes']} process(es): {r['trials_per_s']:.2f} trials/s "
                f"({r['trials']} paper_disturbed trials)" for r in report["trials"]]
    return "\n".join(out)
