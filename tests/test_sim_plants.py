"""Constrained plants against independent references: the constraint is held, lambda is the
KKT multiplier computed by hand, energy balances, and on the free-floating SM the contact
impulse equals the change of linear momentum."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pin_dem import DEMModel, SMModel
from pin_dem.control import LineConstraint, PlaneConstraint
from pin_dem.examples import urdf_path
from pin_dem.integrators import rk4_step
from pin_dem.sim.plants import DEMPlant, SMPlant

Q0 = np.array([0.785, 1.6, 1.2])
DT = 1e-3


@pytest.fixture(scope="module")
def uarm() -> DEMModel:
    return DEMModel.from_urdf(urdf_path("uarm_dem"))


def _line_plant(dem: DEMModel, q0: np.ndarray = Q0) -> DEMPlant:
    p_a0 = dem.task_vector(q0)[1:]
    plant = DEMPlant(dem, LineConstraint.paper(p_a0))
    plant.reset(q0, np.zeros(3))
    return plant


def _torque(t: float) -> np.ndarray:
    return np.array([0.01 * np.sin(3.0 * t), -0.008 * np.cos(2.0 * t)])


def test_constraint_held(uarm):
    plant = _line_plant(uarm)
    worst = 0.0
    for k in range(1000):
        plant.step(_torque(k * DT), DT)
        worst = max(worst, abs(plant.constraint_value()[0]))
    # RK4 + Baumgarte at 1 ms: drift stays at round-off level, far below 1 um
    assert worst < 1e-10


def test_lambda_is_the_kkt_multiplier(uarm):
    rng = np.random.default_rng(3)
    plant = _line_plant(uarm)
    for _ in range(5):
        q = Q0 + 0.1 * rng.standard_normal(3)
        v = 0.3 * rng.standard_normal(3)
        tau = 0.05 * rng.standard_normal(2)
        ddq = plant.accel(0.0, q, v, tau)
        lam = plant.lam.copy()
        # independent: M, h from CRBA/RNEA; A = J_c J_a; drift from the task Jdot of pin_dem
        M = uarm.mass_matrix(q)
        h = uarm.inverse_dynamics(q, v, np.zeros(3))
        J = uarm.task_jacobian(q)[1:]
        Jdot = uarm.task_jacobian_dot(q, v)[1:]
        con = plant.constraint
        p_a = uarm.task_vector(q)[1:]
        Jc = con.J_c(p_a)
        A = Jc @ J
        phi = con.phi(p_a)
        gamma = Jc @ (Jdot @ v) + 2 * plant.alpha * (A @ v) + plant.alpha**2 * phi
        K = np.block([[M, -A.T], [A, np.zeros((1, 1))]])
        sol = np.linalg.solve(K, np.concatenate([uarm.B_tau @ tau - h, -gamma]))
        np.testing.assert_allclose(ddq, sol[:3], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(lam, sol[3:], rtol=1e-9, atol=1e-12)


def _energy_run(plant: DEMPlant, steps: int) -> tuple[float, float]:
    e0 = plant.kinetic_energy()
    work = 0.0
    for k in range(steps):
        tau = _torque(k * DT)
        v0 = plant.v[1:].copy()
        plant.step(tau, DT)
        # zero-order hold: the power tau.v is integrated by the trapezoid rule
        work += float(tau @ (0.5 * (v0 + plant.v[1:]))) * DT
    return work, plant.kinetic_energy() - e0


def test_energy_balance_with_frictionless_constraint(uarm):
    work, dke = _energy_run(_line_plant(uarm), 2000)
    assert abs(work) > 1e-4  # the test means something: torques do real work
    # trapezoid error O(dt^2) ~ 1e-7 relative; lambda does no work on A v = 0
    assert abs(work - dke) <= 1e-6 * abs(work)


def test_energy_balance_unconstrained(uarm):
    q, v = Q0.copy(), np.zeros(3)
    e0 = uarm.kinetic_energy(q, v)
    work = 0.0
    for k in range(2000):
        tau = _torque(k * DT)
        v_old = v[1:].copy()
        q, v = rk4_step(uarm.model, lambda t, qq, vv: uarm.forward_dynamics(qq, vv, tau),
                        k * DT, q, v, DT)
        work += float(tau @ (0.5 * (v_old + v[1:]))) * DT
    assert abs(work - (uarm.kinetic_energy(q, v) - e0)) <= 1e-6 * abs(work)


def test_sm_plant_contact_impulse_changes_momentum(uarm):
    sm = SMModel.from_urdf(urdf_path("uarm_sm"))
    q0, v0 = sm.state_from_dem(Q0, np.zeros(3))
    p_a0 = uarm.task_vector(Q0)[1:]
    con = LineConstraint.paper(p_a0)
    plant = SMPlant(sm, con)
    plant.reset(q0, v0)
    h0 = sm.centroidal_momentum(plant.q, plant.v)[0][:2]
    impulse = np.zeros(2)
    tau = np.array([0.02, -0.01])
    plant.accel(0.0, plant.q, plant.v, tau)
    f_prev = con.J_c(p_a0).T @ plant.lam
    for _ in range(500):
        plant.step(tau, DT)
        f = con._jacobian(np.zeros(2)).T @ plant.lam
        impulse += 0.5 * (f_prev + f) * DT
        f_prev = f
        assert abs(plant.constraint_value()[0]) < 1e-10
    dh = sm.centroidal_momentum(plant.q, plant.v)[0][:2] - h0
    assert np.linalg.norm(impulse) > 1e-5  # the contact force is really there
    np.testing.assert_allclose(dh, impulse, rtol=1e-5, atol=1e-9)


def test_sm_and_dem_plants_differ_by_the_com_drift(uarm):
    """The contact force is external to the SM and moves its centre of mass, which the pinned
    DEM plant (passive joint fixed at the CoM) cannot: under the same torques the two plants'
    end-effector paths differ by about the CoM drift, and by nothing more (the DEM plant with
    the CoM translation closes it: tests/test_com_plant.py)."""
    sm = SMModel.from_urdf(urdf_path("uarm_sm"))
    p_a0 = uarm.task_vector(Q0)[1:]
    dem_plant = DEMPlant(uarm, LineConstraint.paper(p_a0))
    dem_plant.reset(Q0, np.zeros(3))
    sm_plant = SMPlant(sm, LineConstraint.paper(p_a0))
    sm_plant.reset(*sm.state_from_dem(Q0, np.zeros(3)))
    for k in range(300):
        tau = _torque(k * DT)
        dem_plant.step(tau, DT)
        sm_plant.step(tau, DT)
    com = sm.center_of_mass(sm_plant.q)[:2]
    d = np.linalg.norm(dem_plant.output().p[1:] - sm_plant.output().p[1:])
    assert np.linalg.norm(com) > 1e-9  # the contact force did move the CoM
    assert d < 1.0 * np.linalg.norm(com)  # measured 0.76 |com|


def test_spatial_plane_plant_holds_the_plane():
    dem = DEMModel.from_urdf(urdf_path("spatial3_dem"))
    q0 = np.array([0.0, 0.0, 0.0, 0.3, -0.6, 1.4])
    p_a0 = dem.task_vector(q0)[3:]
    plant = DEMPlant(dem, PlaneConstraint(point=p_a0, normal=np.array([0.0, 0.0, 1.0])))
    plant.reset(q0, np.zeros(6))
    for _ in range(300):
        plant.step(np.array([0.05, -0.1, 0.08]), DT)
        assert abs(plant.constraint_value()[0]) < 1e-10
    out = plant.output()
    assert out.p.shape == (6,) and out.q_dem.shape == (6,)
    np.testing.assert_allclose(out.p[3:], dem.task_vector(plant.q)[3:], atol=1e-14)
    assert pin.__version__


def test_sm_plant_base_attitude_is_unwrapped(uarm):
    """The SM's base angle comes from its orientation (atan2, wraps at pi); the DEM
    coordinates the controller receives must stay continuous across it."""
    sm = SMModel.from_urdf(urdf_path("uarm_sm"))
    q_dem = np.array([np.pi - 0.01, 1.6, 1.2])
    p_a0 = uarm.task_vector(q_dem)[1:]
    plant = SMPlant(sm, LineConstraint.paper(p_a0))
    plant.reset(*sm.state_from_dem(q_dem, np.zeros(3)))
    assert abs(plant.output().q_dem[0] - (np.pi - 0.01)) < 1e-12
    q_next, v_next = sm.state_from_dem(np.array([np.pi + 0.01, 1.6, 1.2]), np.zeros(3))
    plant.q, plant.v = q_next, v_next  # as if the base had turned past pi in one step
    out = plant.output()
    assert abs(out.q_dem[0] - (np.pi + 0.01)) < 1e-12
    # the end-effector angle phi_ef = q_b + q_2 + q_3 is continuous too
    assert abs(out.p[0] - (np.pi + 0.01 + 2.8)) < 1e-12


def test_sm_plant_attitude_starts_on_the_dem_branch(uarm):
    sm = SMModel.from_urdf(urdf_path("uarm_sm"))
    q_dem = np.array([0.785 + 2 * np.pi, 1.6, 1.2])
    plant = SMPlant(sm, LineConstraint.paper(uarm.task_vector(q_dem)[1:]))
    plant.reset(*sm.state_from_dem(q_dem, np.zeros(3)), attitude=q_dem[:1])
    assert abs(plant.output().q_dem[0] - q_dem[0]) < 1e-12
    plant.reset(*sm.state_from_dem(q_dem, np.zeros(3)))  # default branch (-pi, pi]
    assert abs(plant.output().q_dem[0] - 0.785) < 1e-12


def test_plant_time_is_exact_with_substeps(uarm):
    plant = _line_plant(uarm)
    for _ in range(1000):
        plant.step(np.zeros(2), DT, substeps=3)
    assert plant.t == 1.0  # 3000 steps of 1/3 ms: t0 + k h, not a drifting running sum


def test_disturbance_enters_as_a_joint_torque(uarm):
    """eq. (1): tau_d adds to tau. A plant with a constant disturbance d and torque tau moves
    exactly as a plant without disturbance driven by tau + d."""
    d = np.array([0.004, -0.003])
    p_a0 = uarm.task_vector(Q0)[1:]
    a = DEMPlant(uarm, LineConstraint.paper(p_a0), disturbance=lambda t: d)
    b = DEMPlant(uarm, LineConstraint.paper(p_a0))
    for plant in (a, b):
        plant.reset(Q0, np.zeros(3))
    for k in range(300):
        tau = _torque(k * DT)
        a.step(tau, DT)
        b.step(tau + d, DT)
    np.testing.assert_array_equal(a.q, b.q)
    c = DEMPlant(uarm, LineConstraint.paper(p_a0))
    c.reset(Q0, np.zeros(3))
    for k in range(300):
        c.step(_torque(k * DT) - d, DT)
    assert np.abs(c.q - a.q).max() > 1e-4  # the sign matters


def test_measured_task_velocity_is_J_v(uarm):
    plant = _line_plant(uarm)
    for k in range(200):
        plant.step(_torque(k * DT), DT)
    out = plant.output()
    np.testing.assert_allclose(out.pdot, uarm.task_jacobian(plant.q) @ plant.v, atol=1e-15)
    np.testing.assert_allclose(out.p, uarm.task_vector(plant.q), atol=1e-15)
    dem3 = DEMModel.from_urdf(urdf_path("spatial3_dem"))
    q0 = np.array([0.1, -0.2, 0.05, 0.3, -0.6, 1.4])
    p3 = DEMPlant(dem3, PlaneConstraint(point=dem3.task_vector(q0)[3:],
                                        normal=np.array([0.0, 0.0, 1.0])))
    p3.reset(q0, np.zeros(6))
    for _ in range(100):
        p3.step(np.array([0.05, -0.1, 0.08]), DT)
    o3 = p3.output()
    np.testing.assert_allclose(o3.pdot, dem3.task_jacobian(p3.q) @ p3.v, atol=1e-13)
    # the SM plant measures the same task velocity as the DEM at the mapped state
    sm = SMModel.from_urdf(urdf_path("uarm_sm"))
    sp = SMPlant(sm, plant.constraint)
    sp.reset(*sm.state_from_dem(plant.q, plant.v))
    np.testing.assert_allclose(sp.output().pdot, out.pdot, atol=1e-12)
