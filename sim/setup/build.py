"""Wire a scenario into objects: nominal model, perturbed plant, constraint, reference,
controller. The controller receives the nominal DEM only; the plant is the perturbed truth."""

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

from pin_dem import DEMModel, SMModel, chain_from_urdf, dem_to_sm
from pin_dem.control import (
    AdaptiveNNHinfController,
    CircleConstraint,
    Constraint,
    ContactController,
    ContactGains,
    Controller,
    HinfController,
    LawGains,
    LineConstraint,
    ModelBasedHinfController,
    NeuralNetwork,
    PDForceController,
    PlaneConstraint,
    PositionConstraint,
    QuinticReference,
)
from pin_dem.description import Chain
from pin_dem.errors import (
    ConstraintViolationError,
    PinDemError,
    ScenarioError,
    SingularConfigurationError,
)
from pin_dem.examples import repo_urdf_dir
from pin_dem.sim.plants import ConstrainedPlant, DEMPlant, SMPlant
from pin_dem.sim.setup.disturbance import make_disturbance
from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.setup.sections import ConstraintConfig
from pin_dem.sim.setup.uncertainty import perturb_dem
from pin_dem.task_coords import TaskCoordinates, TaskCoordinatesError
from pin_dem.task_space import hadamard_ratio
from pin_dem.urdf_io import urdf_role


@dataclass
class Setup:
    """Everything a run needs, built from a scenario."""

    scenario: Scenario
    nominal_chain: Chain
    plant_chain: Chain  # the DEM chain of the plant (uncertainty applied)
    nominal: DEMModel  # controller's model
    plant_dem: DEMModel  # the plant's DEM (truth), for diagnostics such as det J
    plant: ConstrainedPlant
    constraint: Constraint  # the nominal constraint (the controller's model, the task)
    reference: QuinticReference
    controller: Controller
    sm_chain: Chain | None = None
    plant_constraint: Constraint | None = None  # the real surface (None: the nominal one)
    #: the model part this setup's models are copies of (:func:`build`'s memo): the numbers
    #: of a setup nobody has changed yet are its part's (sim.loop.compiled.numbers)
    part: _Models | None = dataclasses.field(default=None, repr=False, compare=False)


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


def nominal_total_mass(sc: Scenario, nominal_chain: Chain) -> float:
    """The SM's total mass [kg] by the controller's (nominal) model: the DEM mapped back to its
    SM with the scenario's base mass (:func:`pin_dem.dem_to_sm`)."""
    return float(sum(b.mass for b in dem_to_sm(nominal_chain, sc.robot.sm_base_mass).bodies))


#: networks by ([network] section, n): frozen, with read-only arrays, so shared by the
#: controllers of every setup with that section (a campaign's trials, a gain sweep)
_NETWORKS: dict[tuple[object, int], NeuralNetwork] = {}


def _network(sc: Scenario, n: int) -> NeuralNetwork:
    """The network of ``[network]`` (eqs. 11-14) for n active joints: the hidden weights
    ``W`` (one row per neuron, or the single row for all) times ``input_scale`` per input."""
    key = (sc.network, n)
    got = _NETWORKS.get(key)
    if got is None:
        got = _make_network(sc, n)
        if len(_NETWORKS) > 64:
            _NETWORKS.clear()
        _NETWORKS[key] = got
    return got


def _make_network(sc: Scenario, n: int) -> NeuralNetwork:
    cfg = sc.network
    b = np.asarray(cfg.biases, dtype=float)
    if cfg.input_weight_rows:
        W = np.asarray(cfg.input_weight_rows, dtype=float)
        key = "network.input_weight_rows"
    else:
        w = np.asarray(cfg.input_weights, dtype=float) if cfg.input_weights \
            else NeuralNetwork.paper_default(n).weights[0][0]
        W = np.tile(w, (b.size, 1))
        key = "network.input_weights"
    if W.shape[1] != 5 * n:
        raise ScenarioError(key, f"needs 5 n = {5 * n} entries (x_e of eq. 14) per row, got "
                            f"{W.shape[1]}")
    if cfg.input_scale:
        scale = np.asarray(cfg.input_scale, dtype=float)
        if scale.size != 5 * n:
            raise ScenarioError("network.input_scale", f"needs 5 n = {5 * n} entries, got "
                                f"{scale.size}")
        W = W * scale
    return NeuralNetwork(weights=tuple(W for _ in range(n)), biases=tuple(b for _ in range(n)))


def _check_theta0(sc: Scenario, net: NeuralNetwork) -> None:
    """``controller.theta0`` in every weight must keep ||Theta(0)|| <= M_theta (eq. 22)."""
    c = sc.controller
    norm0 = abs(c.theta0) * math.sqrt(net.n_params)  # ||Theta(0)||, no overflow
    if not norm0 <= c.M_theta:
        raise ScenarioError("controller.theta0", f"{c.theta0:g} in each of the "
                            f"{net.n_params} weights makes ||Theta(0)|| = {norm0:.3g}, "
                            f"above controller.M_theta = {c.M_theta:g} (eq. 22 keeps "
                            "||Theta|| <= M_theta)")


def make_controller(sc: Scenario, nominal: DEMModel, constraint: Constraint,
                    nominal_chain: Chain | None = None) -> Controller:
    """The controller of ``sc.controller`` on the nominal model (``nominal_chain``: the
    nominal DEM chain, for the contact controller's total mass)."""
    c, dt = sc.controller, sc.sim.dt_control
    gains = LawGains(p=c.p, k0=c.k0, k_lambda=c.k_lambda, k0_held=c.k0_held or None)
    try:
        gains.k0_rows(constraint)
    except PinDemError as exc:
        raise ScenarioError("controller.k0_held", str(exc)) from exc
    n = nominal.n_active
    if c.kind == "contact":
        k = c.contact
        cg = ContactGains(k_i=k.k_i, integral_max=k.integral_max, lambda_min=k.lambda_min,
                          k_n=k.k_n, d_n=k.d_n, mu0=k.mu0, gamma_mu=k.gamma_mu,
                          mu_max=k.mu_max, slip_speed=k.slip_speed, coupled=k.coupled,
                          consistent=k.consistent, com=k.com)
        mass = nominal_total_mass(sc, nominal_chain) if (k.com and nominal_chain) else None
        if k.com and mass is None:
            raise ScenarioError("controller.contact.com", "needs the nominal DEM chain")
        net = _network(sc, n) if k.network else None
        if net is not None:
            _check_theta0(sc, net)
        return ContactController(nominal, constraint, net, gains, cg, total_mass=mass,
                                 Z=1.0 / c.Z_inv, M_theta=c.M_theta, dt=dt,
                                 Theta0=None if net is None else np.full(net.n_params,
                                                                         c.theta0))
    if c.kind == "adaptive_hinf":
        net = _network(sc, n)
        _check_theta0(sc, net)
        return AdaptiveNNHinfController(
            nominal, constraint, net, gains, Z=1.0 / c.Z_inv, M_theta=c.M_theta, dt=dt,
            variant=c.variant, Theta0=np.full(net.n_params, c.theta0))  # type: ignore[arg-type]
    if c.kind == "hinf_no_nn":
        return HinfController(nominal, constraint, gains, dt=dt,
                              variant=c.variant)  # type: ignore[arg-type]
    if c.kind == "model_based":
        return ModelBasedHinfController(nominal, constraint, gains, dt=dt)
    return PDForceController(nominal, constraint, k_p=c.kp, k_d=c.kd, k_lambda=c.k_lambda,
                             dt=dt)


def reference_lambda0(sc: Scenario) -> np.ndarray:
    """lambda^d(0) of the scenario's reference (zero while a ramp starts)."""
    lam = np.asarray(sc.reference.lambda_d, dtype=float)
    return np.zeros_like(lam) if sc.reference.lambda_ramp > 0 else lam


def make_mujoco_plant(sc: Scenario, nominal_chain: Chain, sm_chain: Chain,
                      constraint: Constraint, disturbance, q0: np.ndarray, v0: np.ndarray,
                      lam0: np.ndarray, n_base: int) -> ConstrainedPlant:
    """The MuJoCo plant (``[plant] kind = "mujoco"``), at rest on the surface.

    Start: the end-effector (sphere centre) on the constraint, at rest. With lambda^d(0) = 0
    (the paper's lambda_d = 0, or a pressing reference ramped in with
    ``reference.lambda_ramp``) it touches the surface at zero penetration, the contact force
    of that state is zero. With lambda^d(0) > 0 the whole SM starts pressed into the surface
    by the penetration whose contact force at rest gives lambda^d(0)
    (:meth:`MuJoCoPlant.preload`; the DEM state is unchanged, the centre of mass sits that
    far, micrometres, off the origin).
    """
    from pin_dem.sim.plants.mujoco_plant import (  # ScenarioError without it
        ContactSettings,
        MuJoCoPlant,
    )
    cfg = sc.plant.mujoco
    if cfg.timestep > sc.sim.dt_control / sc.sim.substeps * (1 + 1e-12):
        raise ScenarioError("plant.mujoco.timestep", "must be at most the control period")
    settings = ContactSettings(**dataclasses.asdict(cfg))
    nominal_sm = dem_to_sm(nominal_chain, sc.robot.sm_base_mass)
    sm = SMModel(sm_chain)
    plant = MuJoCoPlant(sm, constraint, settings, nominal_sm=nominal_sm,
                        disturbance=disturbance)
    qs, vs = sm.state_from_dem(q0, v0)
    plant.reset(qs, vs, attitude=q0[:n_base])
    if np.abs(v0).max() > 0 and np.abs(lam0).max() > 0:
        raise ScenarioError("initial.v", "a pre-loaded MuJoCo start (lambda_d(0) > 0) is at rest")
    plant.preload(lam0)
    return plant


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
    got = _CHAINS.get(key)
    if got is None:
        role = urdf_role(path)
        got = (role, chain_from_urdf(path) if role != "sm" else None, path.read_text())
        if len(_CHAINS) > 64:
            _CHAINS.clear()
        _CHAINS[key] = got
    return key, got


@dataclass(frozen=True)
class _Models:
    """The part of a setup fixed by the robot file and the ``[task]``, ``[initial]``,
    ``[uncertainty]`` and ``[constraint]`` sections (and ``sim.min_hadamard``), checked:
    the models are templates (each setup gets :meth:`DEMModel.owned_copy`), the chains and
    constraints are frozen (shared)."""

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
_MODELS: dict[tuple[object, ...], _Models] = {}


def _models(sc: Scenario, nominal_chain: Chain, text: str) -> _Models:
    """The nominal and plant models, the start state and the constraints of ``sc``, with
    every check of them (the errors :func:`build` raises)."""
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
    return _Models(nominal, plant_chain, plant_dem, q0, v0, p_a0, surface, plant_con,
                   constraint)


def make_reference(sc: Scenario, constraint: Constraint, p_a0: np.ndarray) -> QuinticReference:
    """The reference of ``[reference]`` from the start ``x1 = p_a0[x1_index]`` (frozen, with
    read-only arrays: shared by the setups of one model part and reference section)."""
    x1_0 = p_a0[list(constraint.x1_index)]
    dist = np.zeros(constraint.r)
    dist[: len(sc.reference.distance)] = sc.reference.distance
    lam_d = np.asarray(sc.reference.lambda_d, dtype=float)
    ramp = sc.reference.lambda_ramp
    if ramp > 0:
        lam_final = lam_d.copy()

        def lam_fn(t: float) -> np.ndarray:
            u = min(max(t / ramp, 0.0), 1.0)
            return lam_final * (u * u * (3.0 - 2.0 * u))

        lam_ref: object = lam_fn
    else:
        lam_ref = lam_d.copy()
    reference = QuinticReference(x1_start=x1_0, x1_end=x1_0 + dist, tf=sc.reference.t_f,
                                 lambda_d=lam_ref, m=constraint.m)  # type: ignore[arg-type]
    return reference


def build(sc: Scenario) -> Setup:
    """Build the nominal model, the plant (with uncertainty) and the controller."""
    path, st = _locate(sc.robot.dem)
    file_key, (role, nominal_chain, text) = _read_robot_keyed(path, st)
    if role == "sm":
        dem_file = f"{path.stem}_dem.urdf"
        raise ScenarioError("robot.dem", f"'{path}' is an SM URDF (the free-floating robot); "
                            "give its DEM (written by: pin-dem dem "
                            f"{shlex.quote(str(path))} -o {shlex.quote(dem_file)})")
    assert nominal_chain is not None  # parsed for every role but "sm"
    key = (file_key, sc.task, sc.initial, sc.uncertainty, sc.constraint, sc.sim.min_hadamard)
    parts = _MODELS.get(key)
    if parts is None:
        parts = _models(sc, nominal_chain, text)
        if len(_MODELS) > 64:
            _MODELS.clear()
        _MODELS[key] = parts
    nominal, plant_dem = parts.nominal.owned_copy(), parts.plant_dem.owned_copy()
    plant_chain, surface, plant_con = parts.plant_chain, parts.surface, parts.plant_con
    constraint = parts.constraint
    q0, v0, p_a0 = parts.q0.copy(), parts.v0.copy(), parts.p_a0
    n = nominal.n_active
    if sc.disturbance.kind != "none" and len(sc.disturbance.amplitude) != n:
        raise ScenarioError("disturbance.amplitude", f"needs {n} entries (one per active "
                            f"joint), got {len(sc.disturbance.amplitude)}")
    if sc.sensor.torque_limit and len(sc.sensor.torque_limit) != n:
        raise ScenarioError("sensor.torque_limit", f"needs {n} entries (one per active joint), "
                            f"got {len(sc.sensor.torque_limit)}")
    if len(sc.reference.distance) not in (constraint.r, surface.r):
        held = f" (or {surface.r}: the held orientation rows travel 0)" \
            if surface is not constraint else ""
        raise ScenarioError("reference.distance", f"needs n - m = {constraint.r} entries"
                            f"{held}, got {len(sc.reference.distance)}")
    if len(sc.reference.lambda_d) != constraint.m:
        raise ScenarioError("reference.lambda_d", f"needs m = {constraint.m} entries, got "
                            f"{len(sc.reference.lambda_d)}")
    disturbance = make_disturbance(sc.disturbance, n)
    sm_chain = None
    kind = sc.plant_kind
    plant: ConstrainedPlant
    if kind == "mujoco":
        if plant_con is not surface:
            raise ScenarioError("constraint.plant_tilt_rad", "a tilted or offset real surface "
                                "is not available on the MuJoCo plant")
        sm_chain = dem_to_sm(plant_chain, sc.robot.sm_base_mass * sc.uncertainty.mass)
        plant = make_mujoco_plant(sc, nominal_chain, sm_chain, surface, disturbance,
                                  q0, v0, reference_lambda0(sc), nominal.n_base)
    elif kind == "dem":
        com_mass = None
        if sc.plant.com_translation:  # m of the SM the plant's DEM stands for
            com_mass = dem_to_sm(plant_chain,
                                 sc.robot.sm_base_mass * sc.uncertainty.mass).total_mass
        plant = DEMPlant(plant_dem, plant_con, sc.sim.baumgarte, disturbance, com_mass)
        plant.reset(np.concatenate((q0, np.zeros(plant.nq - q0.size))),
                    np.concatenate((v0, np.zeros(plant.nv - v0.size))))
    else:
        sm_chain = dem_to_sm(plant_chain, sc.robot.sm_base_mass * sc.uncertainty.mass)
        sm = SMModel(sm_chain)
        plant = SMPlant(sm, plant_con, sc.sim.baumgarte, disturbance)
        qs, vs = sm.state_from_dem(q0, v0)
        plant.reset(qs, vs, attitude=q0[: nominal.n_base])
    reference = parts.refs.get(sc.reference)
    if reference is None:
        reference = make_reference(sc, constraint, p_a0)
        if len(parts.refs) > 64:
            parts.refs.clear()
        parts.refs[sc.reference] = reference
    controller = make_controller(sc, nominal, constraint, nominal_chain)
    return Setup(sc, nominal_chain, plant_chain, nominal, plant_dem, plant, constraint,
                 reference, controller, sm_chain,
                 plant_con if (plant_con is not surface or surface is not constraint) else None,
                 parts)

