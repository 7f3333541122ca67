"""The MuJoCo plant against independent references: free flight against Pinocchio's SM
(same torques, same RK4 step), mass matrices against Pinocchio's free-flyer model, the contact
impulse against the change of linear momentum, Coulomb friction on the cone, and the outcomes
of the paper's cases on a surface that only pushes."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from pin_dem import SMModel, chain_from_urdf, dem_to_sm
from pin_dem.errors import ScenarioError
from pin_dem.examples import urdf_path
from pin_dem.integrators import rk4_step
from pin_dem.rigid import RigidModel
from pin_dem.sim.evaluation.contact_events import contact_events, contact_summary
from pin_dem.sim.setup.scenario import load_scenario, scenario_from_dict

mujoco = pytest.importorskip("mujoco")

from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.plants.mujoco_plant import ContactSettings, MuJoCoPlant  # noqa: E402


def _sm_chain(dem: str, base_mass: float = 5.0):
    return dem_to_sm(chain_from_urdf(urdf_path(dem)), base_mass)


def _torque(k: int, n: int) -> np.ndarray:
    t = 1e-3 * k
    return np.array([0.05 * np.sin(3.0 * t + i) - 0.02 * np.cos(5.0 * t * (i + 1))
                     for i in range(n)])


def _perturbed_sm(dem: str):
    from pin_dem.sim.setup.scenario import UncertaintyConfig
    from pin_dem.sim.setup.uncertainty import perturb_dem

    delta = UncertaintyConfig(mass=0.7, inertia=1.2, length=1.1, com=0.8)
    return dem_to_sm(perturb_dem(chain_from_urdf(urdf_path(dem)), delta), 5.0 * 0.7)


@pytest.mark.parametrize("dem, q_dem, v_dem, perturbed", [
    ("uarm_dem", [0.785, 1.6, 1.2], [0.1, -0.3, 0.5], False),  # Pinocchio's planar root
    ("uarm_dem", [0.785, 1.6, 1.2], [0.1, -0.3, 0.5], True),  # delta written into the spec
    ("spatial3_dem", [0.2, -0.1, 0.3, 0.4, 0.9, -0.5], [0.05, 0.1, -0.1, 0.3, -0.2, 0.4],
     False),
])
def test_free_flight_matches_pinocchio_sm(dem, q_dem, v_dem, perturbed):
    """1 s of free flight, the same torque history (held per 1 ms period) and RK4 at 1 ms in
    both: the end-effector paths agree far below the issue's 1e-6 m (both integrate the same
    ODE to fourth order; the coordinates differ: MuJoCo's quaternion and world linear
    velocity vs Pinocchio's planar/free-flyer root with base-frame velocities)."""
    sm = SMModel(_perturbed_sm(dem) if perturbed else _sm_chain(dem))
    plant = MuJoCoPlant(sm, None, ContactSettings(timestep=1e-3), nominal_sm=_sm_chain(dem))
    q, v = sm.state_from_dem(np.array(q_dem), np.array(v_dem))
    plant.reset(q, v)
    model, data = sm.model, sm.model.createData()
    h, worst = 1e-3, 0.0
    for k in range(1000):
        tau = _torque(k, sm.n_active)
        plant.step(tau, h)
        tf = sm.tau_full(tau)
        q, v = rk4_step(model, lambda t_, q_, v_: pin.aba(model, data, q_, v_, tf), k * h, q, v,
                        h, False)
        p_ref = sm.ee_placement(q).translation
        p_mj = plant.mj_data.geom_xpos[plant._ee_geom]
        worst = max(worst, float(np.linalg.norm(p_ref - p_mj)))
    assert worst < 1e-9, worst
    # the sensors (MuJoCo's end-effector position and velocity) against Pinocchio's
    out = plant.output()
    nc = 2 if sm.planar else 3
    np.testing.assert_allclose(out.p[-nc:], sm.ee_placement(q).translation[:nc], atol=1e-9)
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    v_ee = pin.getFrameVelocity(model, data, sm.ee_frame, pin.LOCAL_WORLD_ALIGNED).linear
    assert np.linalg.norm(v_ee) > 1e-3  # it moves
    np.testing.assert_allclose(out.pdot[-nc:], v_ee[:nc], atol=1e-9)
    # and the state maps back exactly
    q_back, v_back = plant.from_mujoco(plant.mj_data.qpos, plant.mj_data.qvel)
    np.testing.assert_allclose(np.asarray(plant.q), q_back, atol=0)
    assert float(np.linalg.norm(plant.q - q)) < 1e-9


@pytest.mark.parametrize("dem, perturbed", [("uarm_dem", False), ("spatial3_dem", False),
                                            ("uarm_dem", True), ("spatial3_dem", True)])
def test_mass_matrix_matches_pinocchio_free_flyer(dem, perturbed):
    """MuJoCo's joint-space inertia M_mj against Pinocchio's free-flyer SM at random states.
    MuJoCo's free-joint velocity is [v_world, omega_base, qdot], Pinocchio's
    [v_base, omega_base, qdot] with v_base = R^T v_world, i.e. v_pin = T v_mj,
    T = diag(R^T, I, I); equal kinetic energies give M_mj = T^T M_pin T. ``perturbed``: the
    spec is imported from the nominal URDF and the paper's delta written into it (masses,
    centres of mass, inertias, link vectors), as the MuJoCo plant of a disturbed scenario."""
    nominal = _sm_chain(dem)
    chain = _perturbed_sm(dem) if perturbed else nominal
    sm = SMModel(chain)
    ff = RigidModel(chain, pin.JointModelFreeFlyer())
    plant = MuJoCoPlant(sm, None, ContactSettings(), nominal_sm=nominal)
    if perturbed:  # the spec edits matter: the nominal model is far from this one
        assert abs(plant.mj_model.body_mass.sum() - chain.total_mass) < 1e-12
        assert abs(nominal.total_mass - chain.total_mass) > 0.1
    rng = np.random.default_rng(7)
    n = chain.n
    for _ in range(20):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)  # (x, y, z, w)
        q_pin = np.concatenate([rng.normal(size=3), quat, rng.uniform(-3, 3, n)])
        qpos = np.concatenate([q_pin[:3], [quat[3]], quat[:3], q_pin[7:]])
        M_mj = plant.mass_matrix_mujoco(qpos)
        M_pin = pin.crba(ff.model, ff.data, q_pin)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        R = pin.Quaternion(quat).toRotationMatrix()
        T = np.eye(6 + n)
        T[:3, :3] = R.T
        np.testing.assert_allclose(M_mj, T.T @ M_pin @ T, rtol=0, atol=1e-10)


def test_state_maps_round_trip_and_energy():
    """to_mujoco / from_mujoco invert each other; kinetic energy is the same in both."""
    sm = SMModel(_sm_chain("spatial3_dem"))
    plant = MuJoCoPlant(sm, None, ContactSettings())
    q, v = sm.state_from_dem(np.array([0.2, -0.1, 0.3, 0.4, 0.9, -0.5]),
                             np.array([0.05, 0.1, -0.1, 0.3, -0.2, 0.4]))
    qpos, qvel = plant.to_mujoco(q, v)
    q2, v2 = plant.from_mujoco(qpos, qvel)
    np.testing.assert_allclose(q2, q, atol=1e-15)
    np.testing.assert_allclose(v2, v, atol=1e-15)
    M = plant.mass_matrix_mujoco(qpos)
    assert abs(0.5 * qvel @ M @ qvel - sm.kinetic_energy(q, v)) < 1e-14


def _press(duration: float, **mj) -> object:
    sc = load_scenario("paper_force_mujoco")
    return sc.replace(sim={"duration": duration}, plant={"kind": "mujoco", "mujoco": {
        **sc.plant.mujoco.__dict__, **mj}})


def test_pressing_contact_force_matches_momentum_change():
    """The contact force read with mj_contactForce (lambda = f_n / |J_c|) is the only external
    force on the free-floating SM: its impulse equals the change of the system's linear
    momentum (Pinocchio, from the logged states). lambda >= 0 throughout (a one-sided surface;
    a wiring check of the sign convention) and lambda(0) = lambda_d(0) (the pre-loaded start)."""
    res = simulate(_press(0.5))
    assert res.status == "ok", res.error
    L = res.log.trimmed()
    lam, t = L["lam"][:, 0], L["t"][:, 0]
    assert lam.min() >= 0.0
    assert abs(lam[0] - res.scenario.reference.lambda_d[0]) < 1e-9
    sm = res.setup.plant.sm
    P = np.array([sm.centroidal_momentum(q, v)[0][:2] for q, v in zip(L["q"], L["v"],
                                                                       strict=True)])
    Jc = np.array([-1.0, -1.0])
    f = lam[:, None] * Jc[None, :]
    impulse = np.concatenate([[np.zeros(2)], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t)[:, None],
                                                       axis=0)])
    err = np.abs(P - P[0] - impulse).max()
    scale = np.abs(impulse).max()
    assert scale > 1e-3  # the test means something: 0.5 s of ~0.04 N
    assert err < 2e-3 * scale, (err, scale)


def test_friction_on_the_cone_while_sliding():
    """Elliptic cone, mu = 0.1: while the contact point slides the friction force read from
    mj_contactForce is mu f_n (Coulomb), never more."""
    res = simulate(_press(1.2, friction=0.1, cone="elliptic"))
    # finished (the friction drag puts the force error beyond the default tolerance 0.1)
    assert res.status in ("ok", "degraded"), res.error
    a = res.setup.plant.contact_arrays()
    sliding = (a["f_n"] > 1e-3) & (a["slip"] > 5e-3)
    assert sliding.sum() > 100
    ratio = a["f_t"][sliding] / a["f_n"][sliding]
    assert np.all(ratio <= 0.1 * (1 + 1e-9))
    assert np.median(ratio) > 0.099, np.median(ratio)


def test_paper_nominal_loses_contact():
    """The paper's lambda_d = 0 does not press: on the bilateral plants lambda goes negative
    within the first milliseconds (the surface would have to pull); here the end-effector
    drifts off and the run ends with ContactLost before 0.5 s."""
    sc = load_scenario("paper_nominal_mujoco").replace(sim={"duration": 0.5})
    res = simulate(sc)
    assert res.status in ("failed", "contact_lost")
    assert res.error is not None and "ContactLost" in res.error or res.status == "contact_lost"
    assert res.log.count < 500
    a = res.setup.plant.contact_arrays()
    assert a["gap"][-1] > 0.9 * res.setup.plant.settings.separation_tolerance


def test_contact_events_closed_form():
    """Synthetic log: stick, slide, stick, slide, separate (1 ms samples, mu = 0.5: friction
    0.2 N inside the cone while stuck, 0.5 N on it while sliding); a frictionless contact at
    rest does not stick."""
    t = np.arange(100) * 1e-3
    f_n = np.ones(100)
    f_n[80:] = 0.0
    slip = np.zeros(100)
    slip[10:30] = 0.01
    slip[40:80] = 0.01
    f_t = np.where(slip > 0, 0.5, 0.2) * f_n
    ev = contact_events(t, f_n, f_t, slip, 0.5, 1e-4)
    kinds = [(e["kind"], round(e["t"], 6), round(e["duration"], 6)) for e in ev]
    assert ("separation", 0.08, 0.02) in kinds
    assert ("sliding", 0.01, 0.02) in kinds
    assert ("sliding", 0.04, 0.04) in kinds
    assert ("stick_slip", 0.03, 0.01) in kinds
    assert ("sticking", 0.0, 0.01) in kinds
    s = contact_summary(t, -1e-6 * f_n, f_n, f_t, slip, 0.5, 1e-4)
    assert s["contact_stick_slip_count"] == 1
    assert s["contact_first_separation_s"] == pytest.approx(0.08)
    assert s["contact_max_penetration_m"] == pytest.approx(1e-6)
    frictionless = contact_events(t, f_n, 0 * f_n, slip, 0.0, 1e-4)
    assert not [e for e in frictionless if e["kind"] in ("sticking", "stick_slip")]
    # a start touching at zero force (3 samples) is the approach, not a separation; a gap after
    # the first contact is; a run that never touches is one separation from its start
    touch = f_n.copy()
    touch[:3] = 0.0
    seps = [e for e in contact_events(t, touch, 0 * touch, slip, 0.0, 1e-4)
            if e["kind"] == "separation"]
    assert [(round(e["t"], 6), round(e["duration"], 6)) for e in seps] == [(0.08, 0.02)]
    never = [e for e in contact_events(t, 0 * f_n, 0 * f_n, slip, 0.0, 1e-4)
             if e["kind"] == "separation"]
    assert [(e["t"], round(e["duration"], 6)) for e in never] == [(0.0, 0.1)]
    assert ("sliding", 0.0, 0.08) in [(e["kind"], round(e["t"], 6), round(e["duration"], 6))
                                      for e in frictionless]


def test_plant_kind_keys():
    base = {"name": "x", "initial": {"q": [0.785, 1.6, 1.2]}}
    sc = scenario_from_dict({**base, "plant": {"kind": "mujoco"}})
    assert sc.plant_kind == "mujoco"
    assert scenario_from_dict({**base, "robot": {"plant": "sm"}}).plant_kind == "sm"
    with pytest.raises(ScenarioError, match="plant.kind"):
        scenario_from_dict({**base, "robot": {"plant": "sm"}, "plant": {"kind": "mujoco"}})
    with pytest.raises(ScenarioError, match="plant.mujoco.cone"):
        scenario_from_dict({**base, "plant": {"kind": "mujoco", "mujoco": {"cone": "round"}}})


def test_without_the_extra_one_line_error():
    """With mujoco unimportable, building a MuJoCo scenario fails with one line naming the
    extra (a subprocess with the module blocked)."""
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from pin_dem.sim.loop.run import simulate\n"
            "from pin_dem.sim.setup.scenario import load_scenario\n"
            "from pin_dem.errors import ScenarioError\n"
            "try:\n    simulate(load_scenario('paper_nominal_mujoco'))\n"
            "except ScenarioError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out.count("\n") == 0
    from pin_dem.install import install_hint

    assert install_hint("mujoco") in out  # the editable form: the tests run from a checkout


def test_viz_replays_a_mujoco_run(tmp_path):
    """A MuJoCo run directory replays like an SM-plant run: the SM drawn from the logged
    state has the logged end-effector, the surface is drawn through the DEM's initial
    end-effector (the constraint the surface sits on), the force along its normal; the run
    writes its contact events."""
    pytest.importorskip("meshcat")
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from viz_helpers import make_run

    from pin_dem.sim.viz.replay import frame_indices, group, load_replay, read_trajectory

    run = make_run(tmp_path / "press", duration=0.3, scenario="paper_force_mujoco")
    assert (run / "contact_events.json").is_file()
    r = load_replay(run, fps=30)
    assert r.plant == "mujoco"
    cols = read_trajectory(run / "trajectory.csv")
    idx = frame_indices(cols["t"], 30)
    np.testing.assert_allclose(r.sm_ee[:, :2], group(cols, "p")[idx, 1:], atol=1e-9)
    n = np.asarray(r.constraint["normal"])
    # the end-effector sits on or (pressed) just beyond the surface's constraint
    depth = (r.sm_ee - r.constraint["point"]) @ n / np.linalg.norm(n)
    assert np.all(depth < 1e-9) and np.all(depth > -1e-3)
    np.testing.assert_allclose(np.cross(r.force, n), 0.0, atol=1e-12)


def test_circle_surface_is_a_cylinder_touching_at_the_start():
    """A circle constraint becomes a solid cylinder of radius rho - r about the circle's
    centre: the sphere on the circle just touches it; pressing (pre-loaded start) holds the
    contact with lambda > 0 for a short run; the measured position (MuJoCo's) is the
    Pinocchio end-effector of the logged state."""
    sc = load_scenario("paper_force_mujoco").replace(
        constraint={"kind": "circle", "normal": (-1.0, -1.0), "radius": 0.3},
        sim={"duration": 0.1})
    res = simulate(sc)
    assert res.status == "ok", res.error
    plant = res.setup.plant
    m = plant.mj_model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "surface")
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert m.geom_size[g][0] == pytest.approx(0.3 - plant.settings.ee_radius)
    centre = np.asarray(res.setup.constraint.center)
    L = res.log.trimmed()
    assert np.linalg.norm(L["p"][0, 1:] - centre) == pytest.approx(0.3, abs=1e-3)
    assert L["lam"][:, 0].min() > 0
    p_pin = np.array([plant.sm.ee_placement(q).translation[:2] for q in L["q"]])
    np.testing.assert_allclose(L["p"][:, 1:], p_pin, atol=1e-12)


def test_armature_and_damping_from_the_scenario_keys():
    """``armature`` adds to the active joints' diagonal of M (nothing else changes);
    ``damping`` d dissipates kinetic energy at dE/dt = -d sum(qdot_i^2) (no torque)."""
    chain = _sm_chain("uarm_dem")
    sm = SMModel(chain)
    plain = MuJoCoPlant(sm, None, ContactSettings())
    geared = MuJoCoPlant(sm, None, ContactSettings(armature=0.01, damping=0.02,
                                                   timestep=1e-4))
    q, v = sm.state_from_dem(np.array([0.785, 1.6, 1.2]), np.array([0.1, -0.3, 0.5]))
    qpos, _ = plain.to_mujoco(q, v)
    dM = geared.mass_matrix_mujoco(qpos) - plain.mass_matrix_mujoco(qpos)
    np.testing.assert_allclose(dM, np.diag([0.0] * 6 + [0.01, 0.01]), atol=1e-14)
    geared.reset(q, v)
    qpos, qvel = geared.to_mujoco(geared.q, geared.v)
    E0 = 0.5 * qvel @ geared.mass_matrix_mujoco(qpos) @ qvel
    geared.step(np.zeros(2), 1e-4)
    qpos, qvel1 = geared.to_mujoco(geared.q, geared.v)
    E1 = 0.5 * qvel1 @ geared.mass_matrix_mujoco(qpos) @ qvel1
    rate = -0.02 * float(np.sum(0.5 * (qvel[6:] ** 2 + qvel1[6:] ** 2)))
    assert (E1 - E0) / 1e-4 == pytest.approx(rate, rel=1e-4)
