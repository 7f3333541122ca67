"""The compiled free-floating SM plant (sim.loop.compiled.sm_period) against the Python loop.

The SM's generated terms and its Lie-group maps (Pinocchio's integrate / dIntegrate on the
planar root and the free-flyer, on symbols) are held to double-precision Pinocchio; the
compiled closed loop on the SM plant to ``simulate(reference=True)`` (and the fast Python
loop) to 1e-10 on every logged quantity: the shipped SM scenarios of the paper's law, the
SM contact scenarios with the compiled law in place of the contact controller, a free-flyer
root, a start on another branch of the base attitude, and random perturbed draws that one
compiled function serves without a rebuild. The contact controller on the compiled SM plant
(sim.loop.compiled.contact in the period's controller slot) against the Python loop to 1e-9
of each logged quantity's own size: the shipped SM contact scenarios at full length, a run
that loses its contact (same sample, same reason), sensor noise and a torque limit.
"""

from __future__ import annotations

import shutil

import numpy as np
import pinocchio as pin
import pytest

casadi = pytest.importorskip("casadi", reason="the [fast] extra (casadi) is not installed")
if shutil.which("g++") is None:
    pytest.skip("no g++ to build the CasADi term generator", allow_module_level=True)

from compiled_helpers import (  # noqa: E402
    assert_trials_map_equals_single_runs,
    max_log_difference,
    perturbed_draw,
)

from pin_dem.casadi_terms import model_params, structure_lie, structure_terms  # noqa: E402
from pin_dem.sim.loop.compiled.loop import CompiledLoop  # noqa: E402
from pin_dem.sim.loop.compiled.period import unsupported  # noqa: E402
from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.setup.build import build  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.slow
TOL = 1e-10
#: the compiled paper law in place of the contact controller
COUPLED = {"kind": "adaptive_hinf", "variant": "coupled"}


def _assert_twins(sc, setup=None, count=None):
    setup = build(sc) if setup is None else setup
    assert unsupported(setup) is None
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(setup).run()
    assert (res.status, res.log.count, res.reason) == (ref.status, ref.log.count, ref.reason)
    if count is not None:
        assert res.log.count == count
    name, diff = max_log_difference(res, ref)
    assert diff < TOL, (name, diff)
    return res, ref


def _random_config(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    """A random configuration: base position and joint angles in [-1.2, 1.2], the root's
    rotation a random unit (cos, sin) pair or quaternion."""
    q = rng.uniform(-1.2, 1.2, model.nq)
    root = model.joints[1].shortname()
    rot = slice(2, 4) if root == "JointModelPlanar" else slice(3, 7)
    q[rot] /= np.linalg.norm(q[rot])
    return q


@pytest.mark.parametrize("name", ["paper_disturbed_sm", "contact_spatial"])
def test_sm_terms_and_lie_maps_equal_double_pinocchio(name):
    """The SM's M, nle, frame placement, LWA Jacobian and drift (planar root, free-flyer)
    and its Lie-group maps at random states, at zero increment (the first Runge-Kutta
    stage from rest) and at a tiny one, against Pinocchio in double to 1e-12."""
    plant = build(load_scenario(name)).plant
    model, fid = plant.model, plant.ee
    f = structure_terms(model, fid)
    lie = structure_lie(model, fid)
    th = model_params(model, fid)
    data = model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rng = np.random.default_rng(2)
    arg1 = pin.ArgumentPosition.ARG1
    for _ in range(3):
        q = _random_config(model, rng)
        v = rng.uniform(-2, 2, model.nv)
        o = {k: np.array(a) for k, a in f(q=q, v=v, theta=th).items()}
        pin.computeAllTerms(model, data, q, v)
        Mr = np.triu(data.M) + np.triu(data.M, 1).T
        pin.updateFramePlacement(model, data, fid)
        Jr = pin.getFrameJacobian(model, data, fid, lwa)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector
        for got, want in ((o["M"], Mr), (o["nle"].ravel(), data.nle),
                          (o["pos"].ravel(), data.oMf[fid].translation),
                          (o["rot"], data.oMf[fid].rotation), (o["J"], Jr),
                          (o["acc"].ravel(), acc)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        for om in (v * 0.01, np.zeros(model.nv), 1e-15 * v):
            g = lie(q=q, omega=om)
            np.testing.assert_allclose(np.array(g["q_next"]).ravel(),
                                       pin.integrate(model, q, om), rtol=0, atol=1e-12)
            np.testing.assert_allclose(np.array(g["Jr"]), pin.dIntegrate(model, q, om, arg1),
                                       rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["paper_nominal_sm", "paper_disturbed_sm"])
def test_shipped_paper_sm_scenarios_match_reference_twin(name):
    """The shipped SM scenarios of the paper's law, their whole 4 s, on the compiled SM
    plant; also equal to the fast Python loop."""
    sc = load_scenario(name)
    res, _ = _assert_twins(sc, count=4001)
    assert res.status == "ok"
    py = simulate(sc, backend="python")
    assert max_log_difference(res, py)[1] < TOL


@pytest.mark.parametrize("name", ["contact_sm_short", "contact_sm", "contact_spatial"])
def test_sm_contact_scenarios_with_the_compiled_law_match_reference_twin(name):
    """The SM contact scenarios (one-sided, strict) with the compiled law in place of the
    contact controller: the same samples, the same stop (contact_lost where the law lets the
    surface pull), the same trajectory; contact_spatial runs the free-flyer root."""
    sc = load_scenario(name).replace(controller=COUPLED, sim={"duration": 1.2})
    _assert_twins(sc)
    # and bilateral, the whole 1.2 s
    _assert_twins(sc.replace(contact={"unilateral": False}), count=1201)


def test_base_attitude_on_another_branch_free_flyer_and_substeps():
    """A start reported on the branch q_b + 2 pi (the sensors unwrap against it every
    sample), the free-flyer root, and two substeps per period, each equal to its twin."""
    sc = load_scenario("paper_disturbed_sm").replace(
        initial={"q": (0.785 + 2 * np.pi, 1.6, 1.2)}, sim={"duration": 1.5})
    res, _ = _assert_twins(sc, count=1501)
    assert res.log.trimmed()["q_dem"][:, 0].min() > 6.0  # stayed on the branch
    sp = load_scenario("contact_spatial").replace(controller=COUPLED, sim={"duration": 1.0},
                                                  contact={"unilateral": False})
    res, _ = _assert_twins(sp, count=1001)
    assert res.setup.plant.model.joints[1].shortname() == "JointModelFreeFlyer"
    # two plant substeps per control period (the Lie-group step per substep, tau_d per stage)
    sub = load_scenario("paper_disturbed_sm").replace(
        sim={"duration": 0.8, "substeps": 2, "dt_control": 0.002})
    _assert_twins(sub, count=401)


def test_sm_sensor_noise_and_torque_limit_match_reference_twin():
    """[sensor] noise on the reported DEM coordinates, joint rates and lambda (the Python
    loop's random stream) and a torque limit that acts, on the compiled SM plant."""
    sensor = {"noise_q": 1e-4, "noise_qdot": 1e-3, "noise_lambda": 1e-3,
              "torque_limit": (0.01, 0.004)}
    sc = load_scenario("paper_disturbed_sm").replace(sensor=sensor, sim={"duration": 1.2})
    res, _ = _assert_twins(sc, count=1201)
    tau = np.abs(res.log.trimmed()["tau"])
    assert (tau <= np.asarray(sensor["torque_limit"])).all()
    assert (tau == np.asarray(sensor["torque_limit"])).any()  # the limit acted
    clean = CompiledLoop.build(build(sc.replace(sensor={
        "noise_q": 0.0, "noise_qdot": 0.0, "noise_lambda": 0.0, "torque_limit": ()}))).run()
    assert np.abs(clean.log.trimmed()["tau"] - res.log.trimmed()["tau"]).max() > 1e-5


def test_one_compiled_sm_function_serves_every_draw():
    """Four draws of one SM structure run on the same period object (no rebuild), each
    equal to its own twin to 1e-10, and they differ (the numbers are inputs)."""
    from pin_dem.sim.loop.compiled.cache import parametric_period, period_key

    base = load_scenario("paper_disturbed_sm")
    rng = np.random.default_rng(5)
    first, finals = None, []
    for _ in range(4):
        sc = perturbed_draw(rng, base, base_mass=True)
        setup = build(sc)
        par = parametric_period(setup)
        first = par if first is None else first
        assert par is first and period_key(setup) == first.key
        loop = CompiledLoop.build(setup)
        assert loop.period is first.F
        res, _ = _assert_twins(sc, setup, count=1001)
        finals.append(res.log.trimmed()["q"][-1])
    assert min(np.abs(a - b).max() for i, a in enumerate(finals) for b in finals[:i]) > 1e-6
    dem = build(base.replace(robot={"plant": "dem"}))
    assert period_key(dem) != first.key


def test_sm_trials_map_and_generated_c_equal_single_runs():
    """run_trials over three SM draws (one mapped chunk, each its own numbers) equals their
    single runs; the generated C equals the VM."""
    base = load_scenario("paper_disturbed_sm").replace(sim={"duration": 0.6})
    rng = np.random.default_rng(3)
    setups = [build(perturbed_draw(rng, base, base_mass=True).replace(sim={"duration": 0.6}))
              for _ in range(3)]
    loops = assert_trials_map_equals_single_runs(setups)
    c = CompiledLoop.build(setups[0], codegen=True).run()
    assert max_log_difference(c, loops[0].run())[1] < 1e-12


def test_auto_picks_the_compiled_sm_plant_and_says_what_is_not(capsys):
    sc = load_scenario("paper_nominal_sm").replace(sim={"duration": 0.3})
    res = simulate(sc)
    assert (res.backend, res.backend_note, res.status) == ("compiled-c", "", "ok")
    assert "Python loop" not in capsys.readouterr().err  # (a first C build says so)
    assert unsupported(build(load_scenario("contact_sm"))) is None  # the contact controller
    assert unsupported(build(load_scenario("kinova_press"))) is None  # base-rooted p
    dem = load_scenario("kinova_press").replace(robot={"plant": "dem"})  # p from the pose
    assert "task coordinates with the base attitude" in unsupported(build(dem))


def test_sm_campaign_bench_section_runs_both_backends(tmp_path):
    """``pin-dem bench --only sm_campaign --quick``: both backends ran on the SM plant (no
    fallback note; a first C build of a structure may note itself), every row ok, an
    in-process time per case."""
    import json
    import subprocess
    import sys

    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "pin_dem.sim.cli", "bench", "--only",
                           "sm_campaign", "--quick", "--json", str(out)], capture_output=True,
                          text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    sec = json.loads(out.read_text())["sm_campaign"]
    assert set(sec["per_trial_s"]) == {"sm_compiled-c", "dem_compiled-c", "sm_python"}
    runs = {(r["backend"], r["workers"]) for r in sec["campaigns"]}
    assert runs == {("compiled-c", 1), ("compiled-c", 2), ("python", 1), ("python", 2)}
    for r in sec["campaigns"]:
        assert r["statuses"] == ["ok"] and r["runs_per_s"] > 0
        assert not any("Python loop" in n for n in r["backend_notes"]), r["backend_notes"]


CONTACT_TOL = 1e-9


def _assert_python_twin(sc, singular_tol=None):
    """The compiled SM plant with the contact controller against ``simulate(backend=
    "python")``: the same keys, samples, status and reason, every logged quantity within
    CONTACT_TOL of its own size (the contact signals are small: tau ~ 1e-2 N m);
    ``singular_tol``: the nominal model's Hadamard-ratio threshold, set on both setups."""
    setup, setup_py = build(sc), build(sc)
    if singular_tol is not None:
        setup.nominal.singular_tol = setup_py.nominal.singular_tol = singular_tol
    assert unsupported(setup) is None
    py = simulate(setup_py, backend="python")
    res = CompiledLoop.build(setup).run()
    assert (res.status, res.log.count, res.reason) == (py.status, py.log.count, py.reason)
    got, want = res.log.trimmed(), py.log.trimmed()
    assert set(got) == set(want)
    for name, arr in want.items():
        # a quantity at rounding level (phi ~ 1e-16 m on the rigid constraint) is held to
        # CONTACT_TOL * 1e-5 = 1e-14 absolute; s~ = [x1 - x1^d; x1dot - x1dot_r], a
        # difference, in units of the task vector and its rate it is made of (ur5_press
        # tracks to |s~| ~ 7e-6 with x1 ~ 0.86 m: its rounding is that of x1)
        of = (want["p"], want["pdot"]) if name == "s_tilde" else (arr,)
        scale = max(*(float(np.abs(a).max()) for a in of), 1e-5)
        diff = float(np.abs(got[name] - arr).max())
        assert diff <= CONTACT_TOL * scale, (name, diff, scale)
    return res, py


@pytest.mark.parametrize("name", ["contact_sm_short", "contact_sm", "contact_spatial"])
def test_shipped_sm_contact_scenarios_with_the_contact_controller_match_python(name):
    """The shipped SM contact scenarios, the contact controller, their whole length compiled
    (planar and free-flyer roots): equal to the Python loop; they pressed (lambda > 0) and
    the network adapted, so the comparison saw the law at work."""
    res, _ = _assert_python_twin(load_scenario(name))
    assert res.status == "ok" and res.log.count == res.log.n_samples
    log = res.log.trimmed()
    assert log["lam"].max() > 0.0 and log["theta_norm"].max() > 0.0


def test_sm_contact_controller_stops_noise_and_limit_match_python():
    """Without the consistent force command contact_sm_short pulls within milliseconds:
    the compiled run stops at the Python loop's sample with its reason (contact_lost); a
    singularity threshold of the nominal model that contact_sm crosses at 4.5 s (its
    Hadamard ratio falls from 0.536 to 0.316 over the run) stops both at the same sample
    with the controller's SingularConfigurationError; with [sensor] noise and a torque
    limit that acts the runs stay equal."""
    from pin_dem.sim.loop.compiled.cache import period_key

    base = load_scenario("contact_sm_short")
    lost = base.replace(controller={"contact": {"consistent": False}})
    res, _ = _assert_python_twin(lost)
    assert res.status == "contact_lost" and 2 < res.log.count < 200
    res, _ = _assert_python_twin(load_scenario("contact_sm"), singular_tol=0.43)
    assert res.status == "failed" and 1000 < res.log.count < 6001
    assert res.reason.startswith("SingularConfigurationError")
    sensor = {"noise_q": 1e-5, "noise_qdot": 1e-4, "noise_lambda": 1e-4,
              "torque_limit": (0.02, 0.01)}
    res, _ = _assert_python_twin(base.replace(sensor=sensor, sim={"duration": 0.8}))
    tau = np.abs(res.log.trimmed()["tau"])
    assert (tau == np.asarray(sensor["torque_limit"])).any()  # the limit acted
    # the controller's kind and the contact switches are parts of the structure's key
    keys = {period_key(build(sc)) for sc in (base, lost, base.replace(controller=COUPLED))}
    assert len(keys) == 3


#: (scenario, duration [s]: None for its whole length) of the arms of six and seven joints
ARM_PRESSES = [("ur5_press", None), ("ur5_press_disturbed", 0.8), ("xarm7_press", 0.3),
               ("kinova_press", 0.4)]


@pytest.mark.parametrize("name,duration", ARM_PRESSES)
def test_arm_presses_base_rooted_compiled_match_python(name, duration):
    """The 6- and 7-joint arms on the SM plant with the contact controller, their task
    coordinates base-rooted (p = [q_b; tool position; held ZYX angles relative to R_ref;
    xArm7's extra joint], p and pdot mapped from the camera's pose with qdot_b solved from
    the angular rows): equal to the Python loop; ur5_press at its whole length (5 s) pressed
    towards lambda_d = 0.2 N and slid its 3 x 2 cm."""
    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    setup = build(sc)
    assert setup.nominal.base_rooted
    res, _ = _assert_python_twin(sc)
    assert res.status == "ok" and res.log.count == res.log.n_samples
    log = res.log.trimmed()
    assert log["lam"].max() > 0.0
    if duration is None:
        assert log["lam"][-1, 0] == pytest.approx(0.2, rel=0.2)
        slid = log["p"][-1, 3:5] - log["p"][0, 3:5]
        np.testing.assert_allclose(slid, [0.03, 0.02], atol=2e-3)


def test_arm_press_lost_contact_and_other_laws_match_python():
    """ur5_press under a joint disturbance (2 N m from 0.3 s) lifts off: both loops stop at
    the same sample with contact_lost; the compiled H-infinity laws and baselines
    (adaptive_hinf, pd_force, model_based) on the base-rooted UR5 equal the Python loop."""
    base = load_scenario("ur5_press")
    lost = base.replace(disturbance={"kind": "paper", "amplitude": [2.0] * 6, "t_on": 0.3},
                        sim={"duration": 1.0})
    res, _ = _assert_python_twin(lost)
    assert res.status == "contact_lost" and 400 < res.log.count < 600, res.log.count
    for kind in ("adaptive_hinf", "pd_force", "model_based"):
        sc = base.replace(controller={"kind": kind}, sim={"duration": 0.3})
        res, _ = _assert_python_twin(sc)
        assert res.status == "ok" and res.log.count == 301


def test_arm_press_function_takes_r_ref_as_a_number_and_keys_the_layout():
    """R_ref (the orientation rows' reference, the start's tool rotation) is an input number:
    ur5_press from another start (entries of R_ref up to 0.05 off) has the same structure
    key, and the compiled run from the one function equals the Python loop there; another
    choice of p (yaw and pitch held, the wrist_3 angle as the sixth coordinate) is another
    structure."""
    from pin_dem.sim.loop.compiled.cache import period_key

    base = load_scenario("ur5_press").replace(sim={"duration": 0.3})
    q = np.asarray(base.initial.q, dtype=float)
    q[3:] += [0.05, -0.04, 0.03, 0.02, -0.05, 0.04]
    moved = base.replace(initial={"q": tuple(q.tolist())})
    sb, sm = build(base), build(moved)
    assert np.abs(sb.nominal.orientation_ref - sm.nominal.orientation_ref).max() > 0.04
    assert period_key(sb) == period_key(sm)
    res, _ = _assert_python_twin(moved)
    assert res.status == "ok" and res.log.count == 301
    other = base.replace(task={"controlled": ("x", "y", "z", "yaw", "pitch"),
                               "extra": ("wrist_3_joint",)}, reference={"distance": (0.03, 0.02)})
    assert build(other).nominal.layout.names[-1] == "wrist_3_joint"
    assert period_key(build(other)) != period_key(sb)
