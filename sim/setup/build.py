"""Wire a scenario into objects: nominal model, perturbed plant, constraint, reference,
controller. The controller receives the nominal DEM only; the plant is the perturbed truth."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pin_dem import DEMModel, SMModel, dem_to_sm
from pin_dem.control import (
    AdaptiveNNHinfController,
    Constraint,
    ContactController,
    ContactGains,
    Controller,
    HinfController,
    LawGains,
    ModelBasedHinfController,
    NeuralNetwork,
    PDForceController,
    QuinticReference,
)
from pin_dem.description import Chain
from pin_dem.errors import PinDemError, ScenarioError
from pin_dem.memo import recall
from pin_dem.sim.plants import ConstrainedPlant, DEMPlant, SMPlant
from pin_dem.sim.setup.disturbance import make_disturbance
from pin_dem.sim.setup.model_part import ModelPart, exact_key, model_part
from pin_dem.sim.setup.model_part import make_constraint as make_constraint
from pin_dem.sim.setup.model_part import resolve_urdf as resolve_urdf
from pin_dem.sim.setup.scenario import Scenario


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
    #: the model part this setup's models are copies of (:mod:`sim.setup.model_part`): the numbers
    #: of a setup nobody has changed yet are its part's (sim.loop.compiled.numbers)
    part: ModelPart | None = dataclasses.field(default=None, repr=False, compare=False)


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
    return recall(_NETWORKS, (exact_key(sc.network), n), lambda: _make_network(sc, n))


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
    nominal_chain, parts, own = model_part(sc)
    nominal, plant_dem = (parts.nominal, parts.plant_dem) if own else \
        (parts.nominal.owned_copy(), parts.plant_dem.owned_copy())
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
    reference = recall(parts.refs, exact_key(sc.reference),
                       lambda: make_reference(sc, constraint, p_a0))
    controller = make_controller(sc, nominal, constraint, nominal_chain)
    return Setup(sc, nominal_chain, plant_chain, nominal, plant_dem, plant, constraint,
                 reference, controller, sm_chain,
                 plant_con if (plant_con is not surface or surface is not constraint) else None,
                 parts)

