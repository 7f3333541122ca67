"""Scenario files: every shipped TOML loads; bad input names its key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pin_dem.errors import (
    ConstraintViolationError,
    ScenarioError,
    ScenarioFileError,
    SingularConfigurationError,
)
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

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
    from pin_dem.sim.setup.build import _network
    assert sc.network.input_weights == ()  # the paper's row for n joints:
    np.testing.assert_array_equal(_network(sc, 2).weights[0],
                                  np.tile([1, 1, 1, 1, -1, -1, -1, -1, -1, -1], (7, 1)))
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
        # accepted, hanging or misreported before (hostile-input pass)
        ({"sim": {"min_hadamard": 2.0}}, "sim.min_hadamard"),  # was a "singular Jacobian"
        ({"sim": {"substeps": 100000000}}, "sim.substeps"),  # was a hang
        ({"sim": {"dt_control": 0.0007, "duration": 0.05}}, "sim.dt_control"),  # ended early
        ({"sensor": {"delay_periods": 50}, "sim": {"duration": 0.05}}, "sensor.delay_periods"),
        ({"seed": -1, "sensor": {"noise_q": 1e-4}}, "seed"),  # was numpy's ValueError
        ({"plant": {"kind": "mujoco", "mujoco": {"timestep": 0.0007}}},
         "plant.mujoco.timestep"),  # was a failed run
        ({"name": "../../escaped"}, "name"),
        ({"name": "/tmp/absolute"}, "name"),
        ({"name": ""}, "name"),
        ({"name": "a/b"}, "name"),
        ({"name": "a\\b"}, "name"),
        ({"name": ".."}, "name"),
        ({"name": ".hidden"}, "name"),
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
    with pytest.raises(ScenarioError, match="^scenario file '.*nope.toml': no such file"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[controller\n")
    # not "scenario key 'bad.toml'": the file is not a key
    with pytest.raises(ScenarioFileError, match=f"^scenario file '{bad}': invalid TOML"):
        load_scenario(bad)


def test_identifier_names_are_accepted():
    for name in ("paper_nominal", "sweep_mu0.1_tc0.02", "a-b+c", "run2"):
        assert scenario_from_dict({**_base(), "name": name}).name == name


def test_urdf_paths_are_relative_to_the_scenario_file(tmp_path, monkeypatch):
    """Defect: robot.dem = "my.urdf" was looked up in the working directory."""
    from pin_dem.examples import urdf_path

    folder = tmp_path / "project"
    (folder / "robots").mkdir(parents=True)
    (folder / "robots" / "arm_dem.urdf").write_text(urdf_path("uarm_dem").read_text())
    (folder / "arm_dem.urdf").write_text(urdf_path("uarm_dem").read_text())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    for dem in ("robots/arm_dem.urdf", "arm_dem.urdf", "./robots/../arm_dem.urdf"):
        toml = folder / "s.toml"
        toml.write_text(f'name = "s"\n[robot]\ndem = "{dem}"\n[initial]\n'
                        "q = [0.785, 1.6, 1.2]\n")
        sc = load_scenario(toml)
        assert Path(sc.robot.dem) == (folder / dem).resolve()
        build(sc)
    # a shipped robot's bare name stays a name
    toml.write_text('name = "s"\n[robot]\ndem = "uarm_dem"\n[initial]\nq = [0.785, 1.6, 1.2]\n')
    assert load_scenario(toml).robot.dem == "uarm_dem"
    # a missing relative path is reported as the path next to the scenario, not the cwd's
    toml.write_text('name = "s"\n[robot]\ndem = "gone/x.urdf"\n[initial]\nq = [0.1, 0.2, 0.3]\n')
    with pytest.raises(ScenarioError, match="robot.dem") as err:
        build(load_scenario(toml))
    assert str(folder / "gone" / "x.urdf") in str(err.value)


def test_an_sm_urdf_as_robot_dem_says_so_and_the_fix_works(tmp_path, monkeypatch):
    """Defect: reported as "initial.q: needs 12 entries"; the suggested command is run."""
    import shlex

    from pin_dem.examples import urdf_path
    from pin_dem.sim.cli.main import main

    monkeypatch.chdir(tmp_path)
    sm = tmp_path / "arm_sm.urdf"
    sm.write_text(urdf_path("uarm_sm").read_text())
    toml = tmp_path / "s.toml"
    toml.write_text('name = "s"\n[robot]\ndem = "arm_sm.urdf"\n[initial]\nq = [0.785, 1.6, 1.2]\n')
    with pytest.raises(ScenarioError, match="is an SM URDF") as err:
        build(load_scenario(toml))
    assert err.value.key == "robot.dem"
    command = str(err.value).split("written by: ")[1].rstrip(")")
    argv = shlex.split(command)
    assert argv[0] == "pin-dem" and main(argv[1:]) == 0
    toml.write_text(toml.read_text().replace("arm_sm.urdf", argv[-1]))
    assert build(load_scenario(toml)).nominal.nq == 3


def test_link_factors_of_the_wrong_length_are_refused_even_when_all_one():
    """Defect: the length was checked only when a factor differed from 1."""
    sc = scenario_from_dict({**_base(), "uncertainty": {"link_mass": [1.0, 1.0]}})
    with pytest.raises(ScenarioError, match="3") as err:
        build(sc)
    assert err.value.key == "uncertainty.link_mass"


def test_theta0_beyond_the_weight_bound_is_refused():
    """Defect: theta0 = 1e300 overflowed (a warning) and ran with weights 0."""
    for theta0 in (1e300, 50.0):
        sc = scenario_from_dict({**_base(), "controller": {"theta0": theta0}})
        with pytest.raises(ScenarioError, match="M_theta") as err:
            build(sc)
        assert err.value.key == "controller.theta0"
    build(scenario_from_dict({**_base(), "controller": {"theta0": 0.5}}))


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


def test_replace_merges_nested_tables():
    """``replace(plant={"mujoco": {...}})`` changes the keys it names and keeps the others of
    the nested table (it used to reset them to their defaults)."""
    sc = load_scenario("contact_mujoco")
    new = sc.replace(plant={"mujoco": {"friction": 1.0}},
                     controller={"contact": {"k_i": 5.0}})
    assert new.plant.mujoco.friction == 1.0
    assert new.plant.mujoco.solimp == sc.plant.mujoco.solimp != type(sc.plant.mujoco)().solimp
    assert new.plant.kind == "mujoco" and new.controller.kind == "contact"
    assert new.controller.contact.k_i == 5.0
    assert new.controller.contact.lambda_min == sc.controller.contact.lambda_min
