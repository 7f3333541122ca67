"""Scenario files: every shipped TOML loads; bad input names its key."""

from __future__ import annotations

import pytest

from pin_dem.errors import (
    ConstraintViolationError,
    ScenarioError,
    SingularConfigurationError,
)
from pin_dem.sim.build import build
from pin_dem.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def test_shipped_scenarios_exist():
    for name in ("paper_nominal", "paper_disturbed", "paper_force", "spatial_plane",
                 "paper_nominal_sm", "paper_disturbed_sm"):
        assert name in SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_and_build(name):
    sc = load_scenario(name)
    assert sc.name == name
    setup = build(sc)
    assert setup.plant.rigid.n_active == setup.nominal.n_active


def test_paper_values():
    sc = load_scenario("paper_disturbed")
    c = sc.controller
    assert (c.gamma, c.p, c.k0, c.k_lambda, c.Z_inv) == (2.0, 1.5, 55.0, 0.5, 1.0)
    u = sc.uncertainty
    assert (u.mass, u.inertia, u.length, u.com) == (0.7, 1.2, 1.1, 0.8)
    assert sc.network.biases == (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
    assert sc.network.input_weights == (1, 1, 1, 1, -1, -1, -1, -1, -1, -1)
    assert sc.reference.t_f == 3.0 and sc.reference.lambda_d == (0.0,)
    assert sc.disturbance.t_on == 1.0 and sc.disturbance.amplitude == (0.02, 0.01)


def _base() -> dict:
    return {"name": "t", "initial": {"q": [0.785, 1.6, 1.2]}}


@pytest.mark.parametrize(
    "patch, key",
    [
        ({"controller": {"k00": 1.0}}, "controller.k00"),
        ({"bogus": 1}, "bogus"),
        ({"controller": {"k0": "fast"}}, "controller.k0"),
        ({"controller": {"k0": -1.0}}, "controller.k0"),
        ({"controller": {"kind": "magic"}}, "controller.kind"),
        ({"sim": {"dt_control": 0.01}}, "sim.dt_control"),
        ({"sim": {"substeps": 0}}, "sim.substeps"),
        ({"uncertainty": {"mass": 0.0}}, "uncertainty.mass"),
        ({"robot": {"plant": "rocket"}}, "robot.plant"),
        ({"reference": {"t_f": 0.0}}, "reference.t_f"),
        ({"disturbance": {"time_origin": "later"}}, "disturbance.time_origin"),
        ({"initial": {"q": []}}, "initial.q"),
        ({"initial": {"q": [0.1, "a", 0.2]}}, "initial.q[1]"),
        ({"disturbance": {"t_on": float("nan")}}, "disturbance.t_on"),
        ({"disturbance": {"decay": -1.0}}, "disturbance.decay"),
        ({"sim": {"duration": float("inf")}}, "sim.duration"),
        ({"sim": {"min_hadamard": -1.0}}, "sim.min_hadamard"),
    ],
)
def test_bad_values_name_their_key(patch, key):
    data = _base()
    for section, value in patch.items():
        if isinstance(value, dict):
            data.setdefault(section, {}).update(value)
        else:
            data[section] = value
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data)
    assert err.value.key == key
    assert key in str(err.value)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[controller\n")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(bad)


def test_wrong_sizes_are_errors():
    sc = scenario_from_dict({"name": "t", "initial": {"q": [0.1, 0.2]}})
    with pytest.raises(ScenarioError) as err:
        build(sc)
    assert err.value.key == "initial.q"
    sc = scenario_from_dict({**_base(), "constraint": {"normal": [1.0, 0.0, 0.0]}})
    with pytest.raises(ScenarioError) as err:
        build(sc)
    assert err.value.key == "constraint.normal"


def test_singular_start_is_a_clear_error():
    # q2 = 0: the first two DEM links aligned, det J = W1 W2 sin(q2) = 0
    sc = scenario_from_dict({"name": "t", "initial": {"q": [0.3, 0.0, 1.0]}})
    with pytest.raises(SingularConfigurationError) as err:
        build(sc)
    assert err.value.q[1] == 0.0


def test_end_effector_off_the_constraint_is_a_clear_error():
    sc = scenario_from_dict({**_base(), "constraint": {"point": [0.0, 0.0]}})
    with pytest.raises(ConstraintViolationError):
        build(sc)


@pytest.mark.parametrize(
    "patch, key",
    [
        ({"disturbance": {"kind": "paper", "amplitude": [0.1, 0.2, 0.3]}},
         "disturbance.amplitude"),
        ({"disturbance": {"kind": "paper", "amplitude": [0.1]}}, "disturbance.amplitude"),
        ({"reference": {"distance": [0.1, 0.1]}}, "reference.distance"),
        ({"reference": {"lambda_d": [0.0, 0.0]}}, "reference.lambda_d"),
        ({"initial": {"q": [0.785, 1.6, 1.2], "v": [0.0, 0.3, 0.0]}}, "initial.v"),
    ],
)
def test_sizes_and_initial_velocity_checked_at_build(patch, key):
    data = _base()
    for section, value in patch.items():
        data.setdefault(section, {}).update(value)
    with pytest.raises(ScenarioError) as err:
        build(scenario_from_dict(data))
    assert err.value.key == key


def test_initial_velocity_along_the_constraint_is_accepted():
    import numpy as np

    from pin_dem import DEMModel
    from pin_dem.examples import urdf_path

    dem = DEMModel.from_urdf(urdf_path("uarm_dem"))
    q0 = np.array([0.785, 1.6, 1.2])
    # a joint velocity whose end-effector velocity is along the line direction (1, -1)
    v0 = np.linalg.solve(dem.task_jacobian(q0), np.array([0.0, 0.01, -0.01]))
    sc = scenario_from_dict({"name": "t", "initial": {"q": list(q0), "v": list(v0)}})
    assert build(sc).plant.v[1] == pytest.approx(v0[1])
