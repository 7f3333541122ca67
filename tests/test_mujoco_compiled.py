"""The MuJoCo plant with the compiled controller (sim/loop/compiled/mujoco_loop.py): the
controller function equals the Python controllers (the H-infinity laws and the contact
controller) on the same measurements, MuJoCo's own stepping (mj_step(nstep), rollout) is the
Python loop's per-step stepping bit for bit, and whole runs equal the Python loop's."""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("mujoco")

from pin_dem.control import Measurement  # noqa: E402
from pin_dem.sim.loop.compiled import auto_backend  # noqa: E402
from pin_dem.sim.loop.compiled.controller_fn import CompiledController  # noqa: E402
from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.setup.build import build  # noqa: E402
from pin_dem.sim.setup.scenario import Scenario, load_scenario  # noqa: E402

SCENARIOS = Path(__file__).resolve().parent.parent / "sim" / "scenarios"


def _scenario(name: str, duration: float | None = None, **mj: float) -> Scenario:
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    if duration is not None:
        sc = dc.replace(sc, sim=dc.replace(sc.sim, duration=duration))
    if mj:
        sc = dc.replace(sc, plant=dc.replace(sc.plant, mujoco=dc.replace(sc.plant.mujoco, **mj)))
    return sc


def _disturbed(sc: Scenario, t_on: float) -> Scenario:
    """``sc`` with the paper's tau_d switched on at ``t_on`` [s], at half the paper's amplitude."""
    return dc.replace(sc, disturbance=dc.replace(sc.disturbance, kind="paper", t_on=t_on,
                                                 amplitude=(0.01, 0.005)))


def _assert_same_run(a, b, tol: float, relative: bool = False) -> None:
    """Same status, error and sample count; every log and the contact log to ``tol``
    (``relative``: in units of the quantity's own max |x|, for the contact runs' small
    signals: tau ~ 1e-2 N m, lambda ~ 2e-2; s~ = [x1 - x1^d; x1dot - x1dot_r], a difference,
    in units of the task vector and its rate it is made of)."""
    assert (a.status, a.error, a.log.count) == (b.status, b.error, b.log.count)
    A, B = a.log.trimmed(), b.log.trimmed()
    assert A.keys() == B.keys()

    def atol(*xs: np.ndarray) -> float:
        scale = max(float(np.abs(x).max()) if x.size else 0.0 for x in xs) if relative \
            else 1.0
        return tol * (scale if scale > 0.0 else 1.0)

    for k in A:
        assert A[k].shape == B[k].shape, k
        of = (A["p"], A["pdot"]) if k == "s_tilde" else (A[k],)
        np.testing.assert_allclose(B[k], A[k], rtol=0, atol=atol(*of), err_msg=k)
    ca, cb = a.setup.plant.contact_arrays(), b.setup.plant.contact_arrays()
    for k in ca:
        np.testing.assert_allclose(cb[k], ca[k], rtol=0, atol=atol(np.asarray(ca[k])),
                                   err_msg=f"contact {k}")


def _spatial_mujoco(duration: float) -> Scenario:
    """contact_spatial (the spatial3 arm, three joints, a plane) on the MuJoCo plant: the
    arm within reach of the compiled loop (the shipped arms' presses, UR5, xArm7, Kinova,
    have more than three joints: base-rooted task coordinates, not compiled)."""
    return load_scenario("contact_spatial").replace(
        robot={"plant": "mujoco"}, plant={"kind": "mujoco"}, sim={"duration": duration})


@pytest.mark.parametrize("kind", ["adaptive_hinf", "hinf_no_nn", "pd_force", "model_based",
                                  "contact"])
def test_controller_function_equals_python_controller(kind: str) -> None:
    """Along the Python loop's run, the compiled controller and the Python controller fed the
    same measurement give the same torque and state to 1e-10 (eq. 22-23; the contact
    controller, on contact_mujoco: the weights, xi, mu_hat and c' too, and its log row)."""
    from pin_dem.sim.loop.compiled.contact import controller_state

    if kind == "contact":
        sc = _scenario("contact_mujoco", duration=1.2)  # past the disturbance's onset (1 s)
    else:
        sc = _scenario("paper_force_mujoco", duration=0.5)
        sc = dc.replace(sc, controller=dc.replace(sc.controller, kind=kind))
    res = simulate(build(sc), backend="python")
    assert res.log.count > 400
    L = res.log.trimmed()
    setup = build(sc)
    ctrl, ref = setup.controller, setup.reference
    cc = CompiledController(setup, verbose=False)
    n = setup.nominal.n_active
    sl = cc.layout.slices()
    worst = 0.0
    for k in range(res.log.count):
        meas = Measurement(float(L["t"][k, 0]), L["q_dem"][k], L["v"][k, -n:], L["p"][k],
                           L["pdot"][k], L["lam"][k])
        if k == 0:
            ctrl.reset(meas, ref)
            cc.reset()
        tau_py = ctrl.step(meas, ref)
        tau_c = cc.step(meas.t, meas.q, meas.qdot_m, meas.p, meas.pdot, meas.lam)
        worst = max(worst, float(np.abs(tau_c - tau_py).max()))
        np.testing.assert_allclose(tau_c, tau_py, rtol=0, atol=1e-10)
        if kind == "contact":
            np.testing.assert_allclose(cc.state, controller_state(ctrl), rtol=0, atol=1e-10)
            for name, want in (("s_tilde", ctrl.s_tilde), ("x1d", ctrl.x1d),
                               ("lamd", ctrl.lambda_d), ("Xi", ctrl.Xi.ravel())):
                np.testing.assert_allclose(cc.y[sl[name]], want, rtol=0, atol=1e-10,
                                           err_msg=name)
        else:
            np.testing.assert_allclose(cc.state, ctrl.Theta, rtol=0, atol=1e-10)
    assert worst > 0.0 or kind == "pd_force"  # two implementations, not one called twice
    if kind == "contact":  # the run pressed, adapted, integrated and predicted the CoM
        P, m = cc.layout.n_theta, cc.layout.m
        z = cc.state
        assert L["lam"].max() > 0.01 and np.abs(L["taud"]).max() > 0.0
        assert all(np.abs(part).max() > 0.0 for part in
                   (z[:P], z[P:P + m], z[P + m:P + m + 1], z[P + m + 1:]))


def test_native_stepping_is_the_python_steps_bit_for_bit() -> None:
    """Four MuJoCo steps per period with a disturbance changing per step: one rollout call
    (forces per step) gives the state, multiplier and warm start of four mj_step calls
    exactly; with no disturbance one mj_step(nstep=4) does."""
    base = _scenario("paper_force_mujoco", timestep=0.00025, separation_tolerance=1.0)
    h = 0.00025
    rng = np.random.default_rng(0)
    for sc, with_taud in ((_disturbed(base, 0.0), True), (base, False)):
        pa, pb = build(sc).plant, build(sc).plant
        pressed = 0
        for _ in range(40):
            tau = rng.normal(size=2) * 0.001
            pa.step(tau, 1e-3)
            taud = (np.array([pb.disturbance(pb.t + (j + 0.5) * h) for j in range(4)])
                    if with_taud else None)
            pb.step_native(tau, 1e-3, taud)
            assert np.array_equal(pa.q, pb.q) and np.array_equal(pa.v, pb.v)
            assert np.array_equal(pa.lam, pb.lam)
            assert np.array_equal(pa.mj_data.qacc_warmstart, pb.mj_data.qacc_warmstart)
            pressed += int(pa.lam[0] > 0)
        assert pressed >= 10, pressed  # the contact (and its solver) was active


@pytest.mark.parametrize("name,duration", [("paper_nominal_mujoco", None),
                                           ("paper_disturbed_mujoco", None),
                                           ("paper_force_mujoco", 1.5)])
def test_mujoco_compiled_run_equals_python_loop(name: str, duration: float | None) -> None:
    """The paper's MuJoCo scenarios: every log row and the contact log equal the Python
    loop's to 1e-9, the same status and number of samples."""
    sc = _scenario(name, duration)
    a = simulate(build(sc), backend="python")
    b = simulate(build(sc), backend="compiled")
    assert b.backend == "compiled" and a.backend == "python"
    _assert_same_run(a, b, 1e-9)


def test_mujoco_compiled_disturbed_substeps_equal_python_loop() -> None:
    """Four MuJoCo steps per period under the paper's disturbance (the compiled midpoint
    values, one rollout per period), sensor noise and a torque limit (the Python sensors)."""
    sc = _disturbed(_scenario("paper_force_mujoco", 0.6, timestep=0.00025), t_on=0.1)
    sc = dc.replace(sc, sensor=dc.replace(sc.sensor, noise_q=1e-5, noise_qdot=1e-4,
                                          noise_lambda=1e-4, torque_limit=(0.5, 0.5)))
    a = simulate(build(sc), backend="python")
    b = simulate(build(sc), backend="compiled")
    assert b.backend == "compiled" and a.status == b.status
    assert np.abs(a.log.trimmed()["taud"]).max() > 1e-3  # the disturbance acted
    _assert_same_run(a, b, 1e-9)


def test_auto_picks_the_compiled_controller_and_names_the_base_rooted_arms(
        capsys: pytest.CaptureFixture[str]) -> None:
    """``auto``: the compiled MuJoCo loop for a compiled controller kind and for the contact
    controller (contact_mujoco, the spatial3 arm, the UR5 of base-rooted task coordinates);
    the UR5 with an H-infinity law stays on the Python loop, saying why on stderr."""
    for sc in (_scenario("paper_force_mujoco", 0.1), _scenario("contact_mujoco", 0.1),
               _scenario("campaign_contact_wide", 0.1), _spatial_mujoco(0.1),
               _scenario("ur5_press_mujoco", 0.1)):
        backend, _ = auto_backend(build(sc))
        assert backend in ("compiled", "compiled-c"), sc.name
    assert capsys.readouterr().err == ""
    hinf = _scenario("ur5_press_mujoco", 0.1).replace(controller={"kind": "adaptive_hinf"})
    backend, note = auto_backend(build(hinf))
    assert backend == "python" and "base attitude (more than three joints)" in note
    assert "(not compiled: task coordinates with the base attitude (more than three joints) " \
        "with controller 'adaptive_hinf' (compiled on MuJoCo: the contact controller)); " \
        "running the Python loop" in capsys.readouterr().err


def test_pin_dem_run_contact_mujoco_records_the_compiled_backend(tmp_path: Path) -> None:
    """``pin-dem run`` of contact_mujoco (shortened) runs it compiled with ``auto`` and says
    so in config.json."""
    import json

    from pin_dem.sim.cli.main import main
    from pin_dem.sim.setup.scenario import scenario_to_toml

    sc = _scenario("contact_mujoco", 0.2)
    toml = tmp_path / "contact_mujoco_short.toml"
    toml.write_text(scenario_to_toml(sc))
    assert main(["run", str(toml), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    used = auto_backend(build(sc))[0]
    assert used in ("compiled", "compiled-c")
    assert cfg["backend"]["requested"] == "auto" and cfg["backend"]["used"] == used


#: the 6- and 7-joint arms on MuJoCo (base-rooted task coordinates): scenario, duration [s]
ARMS = {"ur5_press_mujoco": 0.8, "ur5_press_mujoco_mu03_disturbed": 0.5,
        "xarm7_press_mujoco": 0.3, "kinova_press_mujoco": 0.4}
#: (a first build of the 7-joint controller function takes ~15 s)
_ARM_CASES = [pytest.param(a, marks=pytest.mark.slow) if a.startswith("xarm7") else a
              for a in ARMS]


@pytest.mark.parametrize("case", ["contact_mujoco", "spatial3_mujoco", "contact_lost",
                                  "no_network_sensors", *_ARM_CASES, "ur5_lost"])
def test_mujoco_compiled_contact_controller_equals_python_loop(case: str) -> None:
    """The contact controller on MuJoCo (one-sided, frictional, compliant contact):
    contact_mujoco at full length (6 s, the disturbance from 1 s), the spatial3 arm on a
    plane (2 s of 6), contact_mujoco under a tenfold-and-more disturbance from 0.3 s, which
    lifts the end-effector off (contact_lost), and one without the network, from mu_hat = 0.2,
    with sensor noise, a two-period delay, a torque limit that binds and four MuJoCo steps per
    period under the disturbance (degraded): every log row and the contact log equal the
    Python loop's to 1e-9 of the quantity's size, the same status, reason and sample."""
    if case == "contact_mujoco":
        sc = _scenario("contact_mujoco")
    elif case == "spatial3_mujoco":
        sc = _spatial_mujoco(2.0)
    elif case == "contact_lost":
        sc = load_scenario("contact_mujoco").replace(
            sim={"duration": 0.5}, disturbance={"amplitude": [0.4, 0.2], "t_on": 0.3})
    elif case in ARMS:  # p = [q_b; tool pose; extra joint] from the camera's pose
        sc = _scenario(case, ARMS[case])
    elif case == "ur5_lost":  # 2 N m per joint from 0.3 s lifts the UR5's tool off
        sc = load_scenario("ur5_press_mujoco").replace(
            sim={"duration": 1.0}, disturbance={"kind": "paper", "amplitude": [2.0] * 6,
                                                "t_on": 0.3})
    else:
        sc = load_scenario("contact_mujoco").replace(
            sim={"duration": 1.0}, disturbance={"t_on": 0.6},
            controller={"contact": {"network": False, "mu0": 0.2}},
            sensor={"noise_q": 1e-6, "noise_qdot": 1e-5, "noise_lambda": 1e-4,
                    "delay_periods": 2, "torque_limit": [0.012, 0.012]},
            plant={"mujoco": {"timestep": 0.00025}})
    a = simulate(build(sc), backend="python")
    b = simulate(build(sc), backend="compiled")
    assert (a.backend, b.backend) == ("python", "compiled")
    if case == "contact_lost":
        assert a.status == "contact_lost" and 300 < a.log.count < 500, (a.status, a.error)
    elif case == "ur5_lost":
        assert a.status == "contact_lost" and 300 < a.log.count < 1001, (a.status, a.error)
    elif case == "no_network_sensors":
        L = a.log.trimmed()
        assert "Xi" not in L and np.abs(L["tau"]).max() == 0.012  # no weights; the limit
        assert np.abs(L["taud"]).max() > 1e-3  # bound; tau_d acted
    else:
        assert a.status == "ok", a.error
        assert a.log.trimmed()["lam"].max() > 0.01  # it pressed
    _assert_same_run(a, b, 1e-9, relative=True)
    # the controller's state where the run ended (weights, force integral, mu_hat, c')
    from pin_dem.sim.loop.compiled.contact import controller_state

    za, zb = controller_state(a.setup.controller), controller_state(b.setup.controller)
    np.testing.assert_allclose(zb, za, rtol=1e-9, atol=1e-12)
    if a.measures is not None:  # the verdict's measures, kept as the Python loop keeps them
        assert b.measures is not None and b.measures[0] == a.measures[0]
        # (differences such as the final force error 8e-5: to 1e-11 absolute)
        assert b.measures[1] == pytest.approx(a.measures[1], rel=1e-9, abs=1e-11)


@pytest.mark.slow
def test_bench_mujoco_compiled_quick(tmp_path: Path) -> None:
    """The benchmark script runs (``--quick``) and writes the JSON it promises."""
    import json
    import subprocess
    import sys

    out = tmp_path / "mujoco_compiled.json"
    bench = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_mujoco_compiled.py"
    proc = subprocess.run([sys.executable, str(bench), "--quick", "-o", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    cases = json.loads(out.read_text())["cases"]
    assert set(cases) == {"paper_disturbed_mujoco", "paper_force_mujoco", "contact_mujoco"}
    for c in cases.values():
        assert set(c["us_per_period"]) == set(c["controller_us"]) == \
            {"python", "compiled", "compiled-c"}
        assert all(v > 0 for v in c["us_per_period"].values())


def test_mujoco_compiled_stops_where_the_python_controller_does() -> None:
    """A singularity tolerance the nominal Jacobian crosses mid-run: the compiled controller
    stops at the same sample with the Python controller's error (the sample not logged); a
    measurement delay (the Python sensors) runs the same trajectory."""
    from pin_dem.task_space import hadamard_ratio

    # the reverse travel: the nominal Jacobian's Hadamard ratio falls along the run
    sc = _scenario("paper_force_mujoco", 0.5).replace(reference={"distance": [-0.1]})
    ref = simulate(build(sc), backend="python")
    setup = build(sc)
    ratios = np.array([hadamard_ratio(setup.nominal.task_jacobian(q))[1]
                       for q in ref.log.trimmed()["q_dem"]])
    k_stop = 300
    assert ratios[k_stop] < ratios[:100].min()
    tol = float(ratios[k_stop])  # first crossed after sample 100, at or before k_stop
    runs = []
    for backend in ("python", "compiled"):
        s = build(sc)
        s.nominal.singular_tol = tol
        runs.append(simulate(s, backend=backend))
    a, b = runs
    assert a.error is not None and a.error.startswith("SingularConfigurationError")
    assert 100 < a.log.count <= k_stop
    _assert_same_run(a, b, 1e-9)
    sc = dc.replace(sc, sensor=dc.replace(sc.sensor, delay_periods=3, noise_qdot=1e-4))
    _assert_same_run(simulate(build(sc), backend="python"),
                     simulate(build(sc), backend="compiled"), 1e-9)
