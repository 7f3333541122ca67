"""The DEM plant with the centre-of-mass translation (``[plant] com_translation``): its fast
path against its twin (the whole KKT system assembled by hand), the barycentric fact it rests
on (the DEM plant with c and the free-floating SM plant give the same run under contact; the
pinned DEM plant does not), the CoM against the impulse of the contact force, and the per-run
``com_drift_m`` / ``reach_margin_m`` metrics against hand computations."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pin_dem import DEMModel, dem_to_sm
from pin_dem.control import CircleConstraint, LineConstraint, PlaneConstraint
from pin_dem.errors import InvalidModelError, ScenarioError
from pin_dem.examples import urdf_path
from pin_dem.sim.evaluation.metrics import com_and_reach, compute_metrics, reach_length
from pin_dem.sim.loop.run import RunResult, simulate
from pin_dem.sim.plants import DEMPlant
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

Q0 = np.array([0.785, 1.6, 1.2])
MASS = 7.0  # [kg] a total mass of the UARM's SM's order


def _plants() -> dict[str, tuple[DEMPlant, np.ndarray]]:
    """A planar line, a planar circle (non-affine: J_c and the Hessian vary), a spatial plane;
    each with its DEM's start configuration."""
    uarm = DEMModel.from_urdf(urdf_path("uarm_dem"))
    sp3 = DEMModel.from_urdf(urdf_path("spatial3_dem"))
    q_sp = np.array([0.0, 0.0, 0.0, 0.3, -0.6, 1.4])
    p_u, p_s = uarm.task_vector(Q0)[1:], sp3.task_vector(q_sp)[3:]
    return {
        "line": (DEMPlant(uarm, LineConstraint.paper(p_u), com_mass=MASS), Q0),
        "circle": (DEMPlant(uarm, CircleConstraint.through(p_u, p_u + np.array([-0.15, -0.2])),
                            com_mass=MASS), Q0),
        "plane": (DEMPlant(sp3, PlaneConstraint(point=p_s, normal=np.array([0.2, -0.1, 1.0])),
                           com_mass=49.0), q_sp),
    }


@pytest.mark.parametrize("kind", ["line", "circle", "plane"])
def test_accel_matches_the_whole_kkt_twin(kind: str) -> None:
    """At random states off the constraint (c and cdot nonzero) the fast path (Pinocchio's
    KKT with the CoM block folded into its damping) and the Schur complement in numpy agree
    with the twin (the full KKT matrix) to rounding, and c'' = J_c^T lambda / m."""
    plant, q0 = _plants()[kind]
    rng = np.random.default_rng(7)
    nq, d = plant.rigid.nq, plant.ncom
    for _ in range(5):
        q = np.concatenate((q0 + 0.1 * rng.standard_normal(nq), 0.01 * rng.standard_normal(d)))
        v = 0.3 * rng.standard_normal(plant.nv)
        tau = 0.05 * rng.standard_normal(plant.n)
        a_ref = plant.accel_reference(0.0, q, v, tau)
        lam_ref = plant.lam.copy()
        for one_row in (True, False):  # Pinocchio's damping, the Schur complement
            plant._one_row = one_row
            a = plant.accel(0.0, q, v, tau)
            np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-11 * max(1, abs(a_ref).max()))
            np.testing.assert_allclose(plant.lam, lam_ref, rtol=1e-10, atol=1e-13)
        p_a = plant.dem.task_vector(q[:nq])[plant.dem.n_u:] + q[nq:]
        Jc = plant.constraint.J_c(p_a)
        np.testing.assert_allclose(a_ref[nq:], Jc.T @ lam_ref / plant.com_mass, atol=1e-15)
        assert abs(lam_ref).max() > 1e-3  # the CoM really is pushed


def test_an_immovable_com_is_the_pinned_plant() -> None:
    """m -> infinity: the CoM block vanishes and the plant is the pinned one."""
    uarm = DEMModel.from_urdf(urdf_path("uarm_dem"))
    con = LineConstraint.paper(uarm.task_vector(Q0)[1:])
    pinned, heavy = DEMPlant(uarm, con), DEMPlant(uarm, con, com_mass=1e12)
    q, v, tau = Q0 + 0.05, np.array([0.1, -0.2, 0.3]), np.array([0.02, -0.01])
    a = pinned.accel(0.0, q, v, tau)
    a_h = heavy.accel(0.0, np.concatenate((q, [0.0, 0.0])), np.concatenate((v, [0.0, 0.0])),
                      tau)
    np.testing.assert_allclose(a_h[:3], a, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(heavy.lam, pinned.lam, rtol=1e-9)
    assert abs(a_h[3:]).max() <= 2.0 * abs(heavy.lam).max() / 1e12  # |J_c| lambda / m


def test_com_mass_must_be_positive() -> None:
    uarm = DEMModel.from_urdf(urdf_path("uarm_dem"))
    with pytest.raises(InvalidModelError):
        DEMPlant(uarm, LineConstraint.paper(uarm.task_vector(Q0)[1:]), com_mass=0.0)


# ------------------------------------------------------------------ closed-loop pressing
def _pressing(**plant: object):
    """The shipped ``paper_pressing`` (its uncertainty and tau_d kept), bilateral contact."""
    sc = load_scenario("paper_pressing").replace(contact={"unilateral": False})
    return sc.replace(plant=plant) if plant else sc


@pytest.fixture(scope="module")
def runs() -> dict[str, RunResult]:
    """4 s bilateral pressing on the pinned DEM, the DEM with c, and the free-floating SM (the
    Python plants: the compiled ones are held to them in tests/test_compiled_com.py and
    tests/test_compiled_sm.py)."""
    return {"pinned": simulate(_pressing(), backend="python"),
            "com": simulate(_pressing(com_translation=True), backend="python"),
            "sm": simulate(_pressing(kind="sm"), backend="python")}


def test_com_plant_is_the_sm_plant_under_contact(runs) -> None:
    """The barycentric split: the DEM plant carrying c and the SM plant give the same inertial
    end-effector path (measured 1.3e-11 m) and the same multiplier (measured 2.8e-9 against a
    peak of 0.68: the two integrate the same ODE in different coordinates, RK4 on the SM's
    Lie group against the DEM's angles, and lambda, algebraic in the accelerations, carries
    the closed loop's gains on that truncation difference; 1e-6 keeps a factor of 300). The
    pinned DEM plant, whose CoM cannot move, differs by millimetres (measured 3.3 mm, and
    0.55 in lambda): the test can fail."""
    L = {k: r.log.trimmed() for k, r in runs.items()}
    assert L["com"]["t"].shape == L["sm"]["t"].shape == (4001, 1)
    path = {k: np.abs(L[k]["p"][:, 1:] - L["sm"]["p"][:, 1:]).max() for k in ("com", "pinned")}
    lam = {k: np.abs(L[k]["lam"] - L["sm"]["lam"]).max() for k in ("com", "pinned")}
    assert path["com"] < 1e-6 and lam["com"] < 1e-6, (path, lam)
    assert path["pinned"] > 1e-3 and lam["pinned"] > 0.1, (path, lam)
    # the joint coordinates and the attitude the controller receives agree too
    assert np.abs(L["com"]["q_dem"] - L["sm"]["q_dem"]).max() < 1e-6


def test_spatial_com_plant_is_the_sm_plant() -> None:
    """The same on the spatial arm (3 CoM states, spherical passive root): the shipped
    ``spatial_plane`` bilateral for 1 s. Measured: path 1.2e-13 m, lambda 7.6e-11 (peak 0.029),
    CoM drift 77 um; pinned 1.5e-6 m and 1.2e-3 apart."""
    sc = load_scenario("spatial_plane").replace(contact={"unilateral": False},
                                                sim={"duration": 1.0})
    L = {k: simulate(s, backend="python").log.trimmed() for k, s in (
        ("pinned", sc), ("com", sc.replace(plant={"com_translation": True})),
        ("sm", sc.replace(plant={"kind": "sm"})))}
    assert L["com"]["q"].shape[1] == 9
    path = {k: np.abs(L[k]["p"][:, 3:] - L["sm"]["p"][:, 3:]).max() for k in ("com", "pinned")}
    lam = {k: np.abs(L[k]["lam"] - L["sm"]["lam"]).max() for k in ("com", "pinned")}
    assert path["com"] < 1e-9 and lam["com"] < 1e-8, (path, lam)
    assert path["pinned"] > 1e-7 and lam["pinned"] > 1e-4, (path, lam)


def test_com_follows_the_contact_impulse(runs) -> None:
    """m c'' = J_c^T lambda along the run, in closed form: c(t) - c(0) is the double integral
    of the contact force / m. The torque is held over each period (zero-order hold) and lambda
    is algebraic in it, so the force jumps at each sample: the logged lambda is the end of the
    previous period (old torque), the start of each period is re-evaluated from the logged
    state and torque (``plant.accel``), and the trapezoid runs period by period (smooth
    inside: error O(h^2), measured 4.5e-9 m of 72 mm per axis). The SM plant's CoM, from
    pinocchio.centerOfMass, obeys the same law (linear momentum of a free system)."""
    sc = runs["sm"].scenario
    m = dem_to_sm(runs["com"].setup.plant_chain,
                  sc.robot.sm_base_mass * sc.uncertainty.mass).total_mass
    assert runs["com"].setup.plant.com_mass == pytest.approx(m, rel=1e-15)
    for name in ("com", "sm"):
        res = runs[name]
        L = res.log.trimmed()
        plant, con = res.setup.plant, res.setup.plant_constraint or res.setup.constraint
        t = L["t"][:, 0]
        Jc = np.array([con.J_c(p) for p in L["p"][:, 1:]])  # (N, 1, 2)
        f_end = np.einsum("kij,ki->kj", Jc, L["lam"])  # at t_k with tau_{k-1}
        lam_start = np.array([(plant.accel(tk, q, v, tau), plant.lam)[1] for tk, q, v, tau in
                              zip(t, L["q"], L["v"], L["tau"], strict=True)])
        f_start = np.einsum("kij,ki->kj", Jc, lam_start)  # at t_k with tau_k
        h = np.diff(t)[:, None]
        dv = 0.5 * h * (f_start[:-1] + f_end[1:]) / m
        cdot = np.vstack((np.zeros(2), np.cumsum(dv, axis=0)))
        c_pred = np.vstack((np.zeros(2), np.cumsum(0.5 * h * (cdot[1:] + cdot[:-1]), axis=0)))
        c = plant.com_positions(L["q"])
        c = c - c[:1]
        assert np.abs(c).max() > 0.05  # the impulse moves the system by centimetres
        err = np.abs(c - c_pred).max()
        assert err < 1e-7, (name, err)


def test_com_drift_and_reach_metrics(runs) -> None:
    """com_drift_m: 0 on the pinned plant, the same on the DEM with c as on the SM; the
    reach margin at t = 0 by hand from the URDF's link vectors (scaled by the plant's length
    uncertainty) and the start angles."""
    m = {k: compute_metrics(r) for k, r in runs.items()}
    assert m["pinned"]["com_drift_m"] == 0.0
    assert m["sm"]["com_drift_m"] > 0.05
    assert m["com"]["com_drift_m"] == pytest.approx(m["sm"]["com_drift_m"], abs=1e-9)
    assert m["com"]["reach_margin_m"] == pytest.approx(m["sm"]["reach_margin_m"], abs=1e-9)
    # by hand: |W_i| from the URDF's joint origins, EE at sum_i |W_i| (cos, sin)(q_1 + .. + q_i)
    root = ET.parse(urdf_path("uarm_dem")).getroot()
    W = [float(np.linalg.norm([float(x) for x in j.find("origin").get("xyz").split()]))
         for j in root.iter("joint")]
    W = np.array(W) * runs["sm"].scenario.uncertainty.length
    angles = np.cumsum(Q0)
    p0 = np.array([W @ np.cos(angles), W @ np.sin(angles)])
    margin0 = W.sum() - np.linalg.norm(p0)
    for name, res in runs.items():
        _, drift, reach = com_and_reach(res)
        assert drift[0] == 0.0
        assert reach[0] == pytest.approx(margin0, abs=1e-12), name
        assert m[name]["reach_margin_m"] <= reach[0]
    # the drifting CoM costs reach: at the end the SM has less margin than the pinned DEM
    # reports (measured 0.475 m against 0.512 m: the 0.10 m drift, partly along the arm)
    assert com_and_reach(runs["sm"])[2][-1] < com_and_reach(runs["pinned"])[2][-1]


def test_fast_loop_matches_twin_with_com() -> None:
    """The closed loop's fast path and its twin (``step_reference``: the whole KKT system)
    agree on every log to 1e-12 (lambda 3e-12, as in tests/test_sim_fastpath.py)."""
    sc = _pressing(com_translation=True).replace(sim={"duration": 0.3})
    fast = simulate(sc, backend="python").log.trimmed()
    slow = simulate(sc, reference=True).log.trimmed()
    assert fast["q"].shape == (301, 5)
    for key, ref in slow.items():
        tol = 3e-12 if key == "lam" else 1e-12 * max(float(np.abs(ref).max()), 1.0)
        assert float(np.abs(fast[key] - ref).max()) <= tol, key


# --------------------------------------------------------------------------- scenario
def test_scenario_key_and_compiled_path(capsys) -> None:
    sc = _pressing(com_translation=True)
    setup = build(sc)
    assert setup.plant.nq == 5 and setup.plant.output().p.shape == (3,)
    with pytest.raises(ScenarioError, match="plant.com_translation"):
        _pressing(com_translation=True, kind="sm")
    with pytest.raises(ScenarioError, match="plant.com_translation"):
        _pressing(com_translation=1)
    pytest.importorskip("casadi")
    from pin_dem.sim.loop.compiled.period import unsupported
    assert unsupported(setup) is None  # compiled (tests/test_compiled_com.py)
    short = sc.replace(sim={"duration": 0.05})
    res = simulate(short, backend="compiled")
    assert res.backend == "compiled" and "Python loop" not in capsys.readouterr().err
    py = simulate(short, backend="python").log.trimmed()["q"]
    np.testing.assert_allclose(res.log.trimmed()["q"], py, rtol=0, atol=1e-12)


def test_com_drift_on_the_mujoco_plant() -> None:
    """The MuJoCo plant logs the SM state in Pinocchio coordinates: com_drift_m is the largest
    |c(t) - c(0)| of pinocchio.centerOfMass on it (checked against SMModel.center_of_mass)."""
    pytest.importorskip("mujoco")
    from pin_dem import SMModel
    res = simulate(load_scenario("paper_force_mujoco").replace(sim={"duration": 0.3}))
    L = res.log.trimmed()
    sm = SMModel(res.setup.sm_chain)
    c = np.array([sm.center_of_mass(q)[:2] for q in L["q"]])
    drift = float(np.linalg.norm(c - c[:1], axis=1).max())
    m = compute_metrics(res)
    assert drift > 0.0
    assert m["com_drift_m"] == pytest.approx(drift, rel=1e-12, abs=1e-15)
    assert 0.0 < m["reach_margin_m"] < reach_length(res)


def test_replay_draws_the_arm_at_its_com(tmp_path) -> None:
    """A run directory of the DEM plant with c replays the arm moved by c: the drawn
    end-effector is the logged inertial one."""
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.viz.replay import load_replay
    res = simulate(_pressing(com_translation=True).replace(sim={"duration": 0.5}))
    write_run(res, tmp_path / "run", criterion=False)
    rep = load_replay(tmp_path / "run", fps=20.0)
    L = res.log.trimmed()
    k = np.searchsorted(L["t"][:, 0], rep.t - 1e-12)
    assert np.abs(L["q"][k, 3:]).max() > 1e-4  # the CoM has moved by the last frames
    np.testing.assert_allclose(rep.dem_ee[:, :2], L["p"][k, 1:], atol=1e-9)
    np.testing.assert_allclose(rep.sm_ee[:, :2], L["p"][k, 1:], atol=1e-9)
