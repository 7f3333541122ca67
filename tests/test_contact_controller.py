"""The contact controller (control/contact_controller.py) and the physics its scenarios rest on:
the dynamically consistent projection, the CoM prediction against the free-floating plant, the
MuJoCo contact impedance a sliding contact needs, and runs on the SM and MuJoCo plants."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from pin_dem.control import ContactController, ContactGains
from pin_dem.control.reduced_model import eliminate_passive
from pin_dem.errors import PinDemError, ScenarioError
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build, nominal_total_mass
from pin_dem.sim.setup.scenario import load_scenario

NO_UNCERTAINTY = {"mass": 1.0, "inertia": 1.0, "length": 1.0, "com": 1.0}


def test_gains_are_validated_with_their_names():
    with pytest.raises(PinDemError, match="k_i"):
        ContactGains(k_i=-1.0)
    with pytest.raises(PinDemError, match="mu0"):
        ContactGains(mu0=2.0, mu_max=1.0)
    with pytest.raises(PinDemError, match="slip_speed"):
        ContactGains(slip_speed=0.0)
    with pytest.raises(ScenarioError, match="controller.contact.lambda_min"):
        load_scenario("contact_sm").replace(controller={"contact": {"lambda_min": -1e-3}})


def test_consistent_projection_leaves_the_multiplier_alone():
    """A bracket term b moves the multiplier by -(J_c M~^-1 J_c^T)^-1 J_c M~^-1 b on the
    constrained model; through P = M~ L (L^T M~ L)^-1 it moves it by nothing and still gives
    L^T P = I (the reduced dynamics see k0 s~2 as in eq. 19), while the paper's T s~2 (eq. 19)
    moves it by a sizeable fraction of the tangential command."""
    setup = build(load_scenario("contact_sm"))
    ctrl = setup.controller
    assert isinstance(ctrl, ContactController)
    el = eliminate_passive(setup.nominal.task_mass(np.asarray(load_scenario(
        "contact_sm").initial.q)))
    c = setup.constraint
    L, Jc, T = c.L(np.zeros(1), None), c.J_c(np.zeros(2)), c.T
    Mi = np.linalg.inv(el.M_tilde)
    P = el.M_tilde @ L @ np.linalg.inv(L.T @ el.M_tilde @ L)
    leak = lambda b: np.linalg.solve(Jc @ Mi @ Jc.T, Jc @ Mi @ b)  # noqa: E731
    assert np.abs(leak(P)).max() < 1e-12
    np.testing.assert_allclose(L.T @ P, np.eye(1), atol=1e-12)
    np.testing.assert_allclose(L.T @ T, np.eye(1), atol=1e-12)
    assert np.abs(leak(T)).max() > 0.1


def test_com_prediction_follows_the_free_floating_plant():
    """The controller's c' = integral of J_c^T lambda / m (measured lambda, the nominal total
    mass) against the SM plant's own CoM velocity (pinocchio.centerOfMass), without model
    uncertainty: the same to 1.9e-5 relative (measured; the sampled lambda is held per period)."""
    sc = load_scenario("contact_sm").replace(uncertainty=NO_UNCERTAINTY,
                                             disturbance={"kind": "none"},
                                             sim={"duration": 1.5})
    # the Python loop: the check reads the plant's and the controller's objects after the run
    # (the compiled path leaves them at the start; its equality to this loop is tested apart)
    res = simulate(sc, backend="python")
    assert res.status == "ok", res.reason
    plant, ctrl = res.setup.plant, res.setup.controller
    data = plant.model.createData()
    pin.centerOfMass(plant.model, data, plant.q, plant.v)
    vcom = np.array(data.vcom[0])[:2]  # world axes
    predicted = np.array(ctrl.com_velocity)
    assert np.linalg.norm(vcom) > 1e-4  # the contact has moved the system
    assert np.linalg.norm(predicted - vcom) < 1e-4 * np.linalg.norm(vcom), (predicted, vcom)
    m = nominal_total_mass(sc, res.setup.nominal_chain)
    assert m == pytest.approx(sum(i.mass for i in plant.model.inertias), rel=1e-12)


def _open_loop_separations(solimp: tuple[float, ...] | None, friction: float = 0.5) -> int:
    """Samples out of contact in 0.4 s of a constant torque pushing 0.02 N into the surface
    with 0.02 N along it (sliding: friction 0.5 can hold 0.01 N) on the MuJoCo plant."""
    mj = load_scenario("contact_mujoco")
    default = type(mj.plant.mujoco)().solimp  # MuJoCo's own default impedance
    cfg = dataclasses.replace(mj.plant.mujoco, friction=friction,
                              solimp=default if solimp is None else solimp)
    sc = mj.replace(disturbance={"kind": "none"},
                    plant=dataclasses.replace(mj.plant, mujoco=cfg))
    setup = build(sc)
    el = eliminate_passive(setup.nominal.task_mass(np.asarray(sc.initial.q)))
    n_out = np.array([-1.0, -1.0]) / np.sqrt(2.0)  # the surface normal towards free space
    t_hat = np.array([1.0, -1.0]) / np.sqrt(2.0)
    tau = np.linalg.solve(el.J_tilde, -0.02 * n_out + 0.02 * t_hat)
    plant, apart = setup.plant, 0
    for _ in range(400):
        plant.step(tau, 1e-3)
        apart += plant._contact[0] == 0.0
    return apart


@pytest.mark.slow
def test_mujoco_default_impedance_cannot_slide_at_centinewtons():
    """Why the contact scenarios give the MuJoCo surface a compliant layer: with MuJoCo's
    default impedance (0.9 at zero penetration) its convex contact starts slip only by moving
    along the normal, and under a constant push a sliding sphere is off the surface much of
    the time (measured 169 of 400 samples); with the shipped layer (1e-4 rising to 0.95 over
    0.2 mm) it slides pressed (0 samples). No controller is involved."""
    assert _open_loop_separations(None) > 100
    assert _open_loop_separations(tuple(load_scenario("contact_mujoco").plant.mujoco.solimp)) \
        == 0


def _check_holds(res, tol_m: float = 1e-3) -> dict:
    from pin_dem.sim.evaluation.metrics import compute_metrics

    m = compute_metrics(res)
    assert res.status == "ok", res.reason
    assert m["rms_tracking_error_m"] < tol_m
    L = res.log.trimmed()
    assert abs(L["lam"][-1, 0] - L["lamd"][-1, 0]) < 0.1 * L["lamd"][-1, 0]
    return m


@pytest.mark.slow
def test_contact_sm_is_strictly_one_sided():
    """2 s of contact_sm (travel, force ramped in from a touch, the paper's delta and tau_d):
    lambda >= -1e-9 at every sample (the run would stop otherwise), tracking below 1 mm."""
    res = simulate(load_scenario("contact_sm").replace(sim={"duration": 2.0}))
    _check_holds(res)
    assert res.log.trimmed()["lam"].min() >= -1e-9


@pytest.mark.slow
@pytest.mark.parametrize("friction,cone", [(0.5, "elliptic"), (1.0, "pyramidal")])
def test_contact_mujoco_holds_a_frictional_surface(friction, cone):
    """2 s of contact_mujoco (past the force ramp, the disturbance on at 1 s): no separation
    after the touch, tracking below 1 mm, the force at lambda_d within 10 %."""
    mj = load_scenario("contact_mujoco")
    cfg = dataclasses.replace(mj.plant.mujoco, friction=friction, cone=cone)
    sc = mj.replace(plant=dataclasses.replace(mj.plant, mujoco=cfg), sim={"duration": 2.0})
    res = simulate(sc)
    _check_holds(res)
    assert res.setup.plant.contact_summary()["contact_separation_count"] == 0


@pytest.mark.slow
def test_contact_study_quick(tmp_path):
    """``pin-dem study contact`` on a tiny grid writes its summary, tables and figure."""
    from pin_dem.sim.studies.contact import run_study

    s = run_study(tmp_path, frictions=(0.5,), cones=("elliptic",), lambda_d=(0.02,),
                  distances=(0.1,), controllers=("contact", "paper"), spatial=False,
                  ablation=True, duration=0.15, show_progress=False)
    assert {r["controller"] for r in s["rows"]} == {"contact", "paper"}
    assert len(s["ablation"]) == 16  # the MuJoCo and the strict SM case
    assert (tmp_path / "contact.png").is_file() and (tmp_path / "contact.svg").is_file()
    table = (tmp_path / "contact.md").read_text()
    assert "| case | contact | paper |" in table and "Ablation" in table
    assert json.loads((tmp_path / "summary.json").read_text())["cases"] == 2
