"""Arms with six and seven joints on the free-floating SM plant (ur5_press, kinova_press,
xarm7_press): short runs of the contact controller and of every baseline, and the scenario
errors of a missing task choice with their suggestion executed. The full runs (5 s) are
measured by ``pin-dem run <name>``; here 0.4 s keeps the suite short."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest

from pin_dem.errors import ScenarioError
from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

ARMS = ["ur5_press", "kinova_press", "xarm7_press"]


def _run_within_bounds(name: str, duration: float) -> tuple[Any, Any, dict[str, Any]]:
    """(scenario, result, metrics) of a shortened arm run, checked against the bounds every
    arm scenario must meet: ok, RMS tracking <= 1 mm, tool orientation error <= 5 mrad."""
    sc = load_scenario(name).replace(sim={"duration": duration})
    res = simulate(sc)
    assert res.status == "ok", res.reason
    m = compute_metrics(res)
    assert m["rms_tracking_error_m"] <= 1e-3
    assert m["max_orientation_error_rad"] <= 5e-3
    return sc, res, m


@pytest.mark.parametrize("name", ARMS)
def test_arm_presses_and_holds_the_tool(name: str) -> None:
    sc, res, m = _run_within_bounds(name, 0.4)
    assert m["min_lambda"] >= -1e-9  # strictly one-sided
    nominal = res.setup.nominal
    assert nominal.base_rooted and nominal.task_dim == nominal.nv
    L = res.log.trimmed()
    # the logged p is the task vector: its first rows are the base attitude q_b
    np.testing.assert_allclose(L["p"][:, :3], L["q_dem"][:, :3], atol=1e-12)


@pytest.mark.parametrize("controller", [{"kind": "adaptive_hinf", "variant": "coupled"},
                                        {"kind": "adaptive_hinf", "variant": "paper"},
                                        {"kind": "hinf_no_nn"}, {"kind": "model_based"},
                                        {"kind": "pd_force"}])
def test_baselines_run_on_ur5(controller: dict) -> None:
    """Every controller kind runs on the 6-joint arm (the shapes follow from p)."""
    sc = load_scenario("ur5_press").replace(controller=controller, sim={"duration": 0.1})
    res = simulate(sc)
    assert res.status == "ok", res.reason


def _suggestion(exc: ScenarioError) -> list[str]:
    m = re.search(r"e\.g\. extra = (\[.*?\])", str(exc))
    assert m, str(exc)
    return re.findall(r"'([^']+)'", m.group(1))


def test_seven_joints_without_extra_names_the_key_and_the_fix_works() -> None:
    sc = load_scenario("xarm7_press").replace(task={"extra": []},
                                              controller={"k0_held": [0.005, 0.5, 0.5]})
    with pytest.raises(ScenarioError) as info:
        build(sc)
    assert info.value.key == "task.extra"
    fixed = sc.replace(task={"extra": _suggestion(info.value)},
                       controller={"k0_held": [0.005, 0.5, 0.5, 0.5]},
                       sim={"duration": 0.02})
    assert simulate(fixed).status == "ok"


def test_wrong_task_choices_name_their_keys() -> None:
    sc = load_scenario("xarm7_press")
    with pytest.raises(ScenarioError) as info:
        build(sc.replace(task={"extra": ["elbow"]}))
    assert info.value.key == "task.extra"
    with pytest.raises(ScenarioError) as info:
        build(sc.replace(task={"controlled": ["x", "y", "yaw"]}))
    assert info.value.key == "task.controlled"
    with pytest.raises(ScenarioError) as info:
        build(sc.replace(controller={"k0_held": [1.0, 2.0]}))
    assert info.value.key == "controller.k0_held"
    with pytest.raises(ScenarioError) as info:
        build(sc.replace(network={"input_scale": [1.0, 2.0]}))
    assert info.value.key == "network.input_scale"


def test_network_input_scale_and_rows_are_the_same_hidden_layer() -> None:
    """input_weight_rows (a row per neuron) equal to the single row, times input_scale, give
    the network ``W diag(scale)``."""
    from pin_dem.sim.setup.build import _network
    sc = load_scenario("ur5_press")
    n, rows = 6, len(sc.network.biases)
    w = np.asarray(sc.network.input_weights, dtype=float)
    scale = np.linspace(0.5, 2.0, 5 * n)
    a = _network(sc.replace(network={"input_scale": scale.tolist()}), n)
    b = _network(sc.replace(network={"input_weight_rows": [(w * scale).tolist()] * rows}), n)
    for Wa, Wb in zip(a.weights, b.weights, strict=True):
        np.testing.assert_array_equal(Wa, Wb)
    np.testing.assert_array_equal(a.weights[0][0], w * scale)


def test_playback_of_an_arm_run(tmp_path) -> None:
    """pin-dem viz reads a 7-joint run (the logged p in the run's task coordinates): the
    reference point lies on the tool's path."""
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.viz.replay import load_replay

    res = simulate(load_scenario("xarm7_press").replace(sim={"duration": 0.1}))
    write_run(res, tmp_path / "xarm7")
    replay = load_replay(tmp_path / "xarm7")
    assert replay.ref.shape[1] == 3
    assert np.abs(replay.ref - replay.dem_ee).max() < 1e-5


MUJOCO_ARMS = ["ur5_press_mujoco", "ur5_press_mujoco_mu03", "kinova_press_mujoco",
               "kinova_press_mujoco_mu03", "xarm7_press_mujoco", "xarm7_press_mujoco_mu03",
               "ur5_press_mujoco_mu03_disturbed"]


@pytest.mark.slow
@pytest.mark.parametrize("name", MUJOCO_ARMS)
def test_arm_on_mujoco_presses_and_holds_the_tool(name: str) -> None:
    """1.2 s on MuJoCo (the force ramp and the start of the slide): ok, tracking and the tool's
    orientation within the issue's bounds, never off the surface, the force near lambda_d;
    with friction the adapted mu_hat has found the surface's mu = 0.3 to within 0.1 (the
    friction compensation uses the measured normal force)."""
    pytest.importorskip("mujoco")
    sc, res, m = _run_within_bounds(name, 1.2)
    assert m["contact_separation_count"] == 0
    assert m["max_force_error"] <= 0.5 * sc.reference.lambda_d[0]
    mu_hat = res.setup.controller.mu_hat
    if sc.plant.mujoco.friction > 0:
        assert abs(mu_hat - sc.plant.mujoco.friction) < 0.1, mu_hat
    else:
        assert mu_hat < 0.05, mu_hat


@pytest.mark.slow
def test_xarm7_holds_the_contact_to_the_end_of_the_slide() -> None:
    """The friction regressor slides along the position rows only: with the held wrist
    angles in it, xarm7_press (frictionless SM plant, gamma_mu = 2e4) lost the contact at
    2.88 s, where the in-plane speed vanishes."""
    res = simulate(load_scenario("xarm7_press").replace(sim={"duration": 3.2}))
    assert res.status == "ok", res.reason
    m = compute_metrics(res)
    assert m["rms_tracking_error_m"] <= 1e-5 and m["max_orientation_error_rad"] <= 2e-3


def test_disturbed_arm_on_the_sm_plant() -> None:
    """ur5_press_disturbed, 1.2 s (tau_d on from 1 s, the plant's model off by the paper's
    delta): ok, tracking below 1 mm, orientation below 5 mrad, strictly one-sided."""
    sc = load_scenario("ur5_press_disturbed").replace(sim={"duration": 1.2})
    assert sc.uncertainty.length == 1.1 and sc.disturbance.kind == "paper"
    res = simulate(sc)
    assert res.status == "ok", res.reason
    m = compute_metrics(res)
    assert m["rms_tracking_error_m"] <= 1e-3 and m["max_orientation_error_rad"] <= 5e-3
    assert m["min_lambda"] >= -1e-9 and m["peak_disturbance_nm"] > 0.0
