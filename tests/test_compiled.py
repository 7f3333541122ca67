"""The compiled batch path (sim.loop.compiled, the [fast] extra) against the Python loop.

The generated terms are held to double-precision Pinocchio; the compiled closed loop (its own
CasADi expression of the plant, the law, the reference and the disturbance) to
``simulate(reference=True)`` to 1e-10 on every logged quantity, on every shipped scenario it
compiles and on random perturbed ones. The generator is built once per machine into the cache
(about 2 min on a busy 2-core machine); the tests skip only when casadi or a C++ compiler is
missing, and fail if the build itself fails.
"""

from __future__ import annotations

import shutil
from pathlib import Path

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

from pin_dem import DEMModel  # noqa: E402
from pin_dem.casadi_terms import model_terms  # noqa: E402
from pin_dem.examples import urdf_path  # noqa: E402
from pin_dem.sim.loop.compiled.loop import CompiledLoop, run_trials  # noqa: E402
from pin_dem.sim.loop.compiled.period import unsupported  # noqa: E402
from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.setup.build import build  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.slow
TOL = 1e-10


@pytest.mark.parametrize("name", ["uarm_dem", "spatial3_dem"])
def test_terms_equal_double_pinocchio(name):
    """Every output of the generated terms against the same Pinocchio algorithm in double
    (C and dJ on the revolute twin only: on SphericalZYX Pinocchio itself is wrong for them,
    see pin_dem.dem.revolute_zyx_twin)."""
    dem = DEMModel.from_urdf(urdf_path(name))
    rng = np.random.default_rng(1)
    for model, fid in ((dem.model, dem.ee_frame), (dem._vmodel, dem._vee)):
        f = model_terms(model, fid)
        data = model.createData()
        for _ in range(3):
            q, v = rng.uniform(-1.2, 1.2, model.nq), rng.uniform(-2, 2, model.nv)
            o = {k: np.array(a) for k, a in f(q=q, v=v).items()}
            M, nle, pos, rot, J, acc = (o[k] for k in ("M", "nle", "pos", "rot", "J", "acc"))
            Mr = pin.crba(model, data, q)
            Mr = np.triu(Mr) + np.triu(Mr, 1).T
            nle_r = pin.nonLinearEffects(model, data, q, v)
            pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            Jr = pin.getFrameJacobian(model, data, fid, lwa)
            acc_r = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector
            for got, want in ((M, Mr), (nle.ravel(), nle_r),
                              (pos.ravel(), data.oMf[fid].translation),
                              (rot, data.oMf[fid].rotation), (J, Jr), (acc.ravel(), acc_r)):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
            if model is dem._vmodel:
                C = pin.computeCoriolisMatrix(model, data, q, v)
                pin.computeJointJacobiansTimeVariation(model, data, q, v)
                pin.updateFramePlacements(model, data)
                dJ = pin.getFrameJacobianTimeVariation(model, data, fid, lwa)
                np.testing.assert_allclose(o["C"], C, rtol=0, atol=1e-12)
                np.testing.assert_allclose(o["dJ"], dJ, rtol=0, atol=1e-12)


SCENARIO_DIR = Path(__file__).resolve().parent.parent / "sim" / "scenarios"
ALL_SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
#: the shipped scenarios on the DEM plant with a compiled controller; the others run the SM or
#: MuJoCo plant, or the contact controller (compiled on the SM plant only)
SHIPPED = [n for n in ALL_SHIPPED if load_scenario(n).plant_kind == "dem"
           and load_scenario(n).controller.kind != "contact"]
#: the paper's coupled law on a shipped scenario (spatial_plane ships the contact controller)
COUPLED = {"kind": "adaptive_hinf", "variant": "coupled"}


def _compiled_scenario(name: str):
    """A shipped scenario with a compiled controller (the coupled law for spatial_plane)."""
    sc = load_scenario(name)
    return sc.replace(controller=COUPLED) if sc.controller.kind == "contact" else sc


def test_every_shipped_scenario_is_compared_or_names_why_not():
    """Each shipped scenario is either held to the reference twin below (DEM plant) or in
    tests/test_compiled_sm.py (the SM plant), or gives the reason it is not compiled (the
    MuJoCo plant, the contact controller on the pinned DEM plant, the arms with more than three
    joints), which the fallback prints."""
    assert len(SHIPPED) >= 6
    for name in sorted(set(ALL_SHIPPED) - set(SHIPPED)):
        sc = load_scenario(name)
        why = unsupported(build(sc))
        if why is None and sc.plant_kind == "sm":
            continue  # the paper's law or the contact controller on the SM plant:
            # test_compiled_sm.py
        assert why is not None and ("compiled: the DEM and the free-floating SM plants" in why
                                    or why.startswith("controller 'contact' on plant")
                                    or why.startswith("task coordinates with the base")), \
            (name, why)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_match_reference_twin(name):
    """1.5 s of each shipped DEM-plant scenario (the disturbance starts at 1 s), bilateral
    (the one-sided cases are compared as they are in test_one_sided_contact_...)."""
    sc = load_scenario(name).replace(sim={"duration": 1.5}, contact={"unilateral": False})
    setup = build(sc)
    assert unsupported(setup) is None
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(setup).run()
    assert (res.status, res.log.count) == (ref.status, ref.log.count)
    assert res.log.count == 1501
    name_, diff = max_log_difference(res, ref)
    assert diff < TOL, (name_, diff)


def _random_scenario(seed: int):
    rng = np.random.default_rng(seed)
    base = load_scenario(["paper_nominal", "paper_disturbed", "paper_force"][seed % 3])
    q0 = np.array([0.785, 1.6, 1.2]) + rng.uniform(-0.1, 0.1, 3)
    # the line of the paper, or a circle through the start (either side, curving either way)
    constraint = {"kind": "line"} if seed % 4 < 2 else {
        "kind": "circle", "radius": float(rng.uniform(0.3, 0.8)),
        "normal": tuple(float(a) for a in rng.choice([-1.0, 1.0]) * np.array([1.0, 1.0]))}
    return base.replace(
        constraint=constraint,
        contact={"unilateral": False},  # the one-sided check is the Python loop's
        initial={"q": tuple(q0)},
        reference={"distance": (float(rng.uniform(-0.08, 0.08)),),
                   "t_f": float(rng.uniform(0.5, 1.2))},
        uncertainty={k: float(rng.uniform(0.8, 1.2)) for k in
                     ("mass", "inertia", "length", "com")},
        controller={"variant": ["paper", "coupled"][seed % 2],
                    "k0": float(rng.uniform(30, 80)), "p": float(rng.uniform(1, 3)),
                    "k_lambda": float(rng.uniform(0, 0.8)),
                    "Z_inv": float(rng.choice([1.0, 100.0])),
                    # a small ball so that the projection of eq. (22) acts
                    "M_theta": float(rng.choice([50.0, 0.002]))},
        sim={"duration": 1.2, "baumgarte": float(rng.uniform(20, 80))})


@pytest.mark.parametrize("seed", range(6))
def test_random_perturbed_scenarios_match_reference_twin(seed):
    sc = _random_scenario(seed)
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(build(sc)).run()
    assert (res.status, res.log.count) == (ref.status, ref.log.count)
    name, diff = max_log_difference(res, ref)
    assert diff < TOL, (name, diff)
    if sc.controller.M_theta < 1:  # the projection acted: ||Theta|| sits on the bound
        assert res.log.data["theta_norm"].max() == pytest.approx(sc.controller.M_theta,
                                                                   rel=1e-12)


def test_one_compiled_function_serves_every_draw_of_a_structure():
    """Masses, lengths, gains, disturbance and surface drawn per trial: the same period
    function (one object, no rebuild) runs every draw, each equal to its own Python twin to
    1e-10, and the draws really differ (the numbers are inputs, not baked constants)."""
    from pin_dem.sim.loop.compiled.cache import parametric_period, period_key

    base = load_scenario("paper_disturbed").replace(contact={"unilateral": False})
    rng = np.random.default_rng(7)
    first = None
    finals = []
    for _ in range(4):
        sc = perturbed_draw(rng, base)
        setup = build(sc)
        par = parametric_period(setup)
        if first is None:
            first = par
        assert par is first and period_key(setup) == first.key
        loop = CompiledLoop.build(setup)
        assert loop.period is first.F
        res, ref = loop.run(), simulate(sc, reference=True)
        assert (res.status, res.log.count) == (ref.status, ref.log.count)
        assert res.log.count == 1001  # the whole run (a tilted surface may degrade it)
        name, diff = max_log_difference(res, ref)
        assert diff < TOL, (name, diff)
        finals.append(res.log.trimmed()["q"][-1])
    assert min(np.abs(a - b).max() for i, a in enumerate(finals) for b in finals[:i]) > 1e-6
    # what shapes the graph gives another function: another controller kind, or a gain
    # that is exactly zero (folded out of the graph)
    for other in (base.replace(controller={"kind": "pd_force"}),
                  base.replace(controller={"k_lambda": 0.0})):
        assert period_key(build(other)) != first.key


def test_generated_c_is_compiled_once_per_structure(monkeypatch):
    """A new draw of masses, lengths and gains runs as generated C with no compiler call:
    after the structure's first C build (cached in memory and on disk), the C compiler is
    made to fail, and a differently drawn trial still runs as C, equal to its twin."""
    import subprocess

    base = load_scenario("paper_disturbed").replace(contact={"unilateral": False})
    rng = np.random.default_rng(11)
    first = CompiledLoop.build(build(perturbed_draw(rng, base)), codegen=True).prepare()
    assert first.codegen

    def no_compiler(*args, **kwargs):
        raise AssertionError(f"a compiler call for a known structure: {args[0]}")

    monkeypatch.setattr(subprocess, "run", no_compiler)
    sc = perturbed_draw(rng, base)
    res = simulate(sc, backend="compiled-c")
    assert res.backend == "compiled-c" and res.backend_note == ""
    name, diff = max_log_difference(res, simulate(sc, reference=True))
    assert diff < TOL, (name, diff)


def test_trials_map_over_drawn_numbers_equals_single_runs():
    """run_trials maps one chunk function over trials with their own numbers (theta per
    column): each trial's final state equals its own single run."""
    base = load_scenario("paper_disturbed").replace(contact={"unilateral": False},
                                                    sim={"duration": 0.6})
    rng = np.random.default_rng(3)
    scs = [perturbed_draw(rng, base).replace(sim={"duration": 0.6}) for _ in range(3)]
    assert_trials_map_equals_single_runs([build(sc) for sc in scs])


@pytest.mark.parametrize("name,kind", [("paper_disturbed", "hinf_no_nn"),
                                       ("paper_disturbed", "pd_force"),
                                       ("paper_disturbed", "model_based"),
                                       ("spatial_plane", "pd_force"),
                                       ("spatial_plane", "model_based")])
def test_baselines_match_reference_twin(name, kind):
    sc = load_scenario(name).replace(controller={"kind": kind}, sim={"duration": 1.1},
                                     contact={"unilateral": False})
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(build(sc)).run()
    assert (res.status, res.reason, res.log.count) == (ref.status, ref.reason, ref.log.count)
    # finished: ok, or degraded (the PD baseline's force error on spatial_plane reaches 0.087,
    # 87 % of lambda_d = 0.1, beyond tolerances.force_relative)
    assert res.log.count == 1101 and res.status in ("ok", "degraded")
    name_, diff = max_log_difference(res, ref)
    assert diff < TOL, (name_, diff)


@pytest.mark.parametrize("name,tilt,offset", [("paper_disturbed", 0.05, 0.003),
                                              ("paper_force", -0.03, 0.0),
                                              ("spatial_plane", 0.0, 0.002)])
def test_real_surface_off_the_nominal_one_matches_reference_twin(name, tilt, offset):
    """The plant's own (tilted / offset) surface in the compiled period: the controller keeps
    the nominal one, the plant's phi, lambda and the trajectory follow the real one."""
    sc = _compiled_scenario(name).replace(constraint={"plant_tilt_rad": tilt,
                                                      "plant_offset_m": offset},
                                     sim={"duration": 1.2}, contact={"unilateral": False})
    setup = build(sc)
    assert setup.plant_constraint is not setup.constraint
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(setup).run()
    assert (res.status, res.log.count) == (ref.status, ref.log.count)
    name_, diff = max_log_difference(res, ref)
    assert diff < TOL, (name_, diff)
    # the real surface made a difference (the check could fail): the end-effector leaves
    # the controller's nominal surface by millimetres (offset, or tilt over the path)
    n_u = setup.nominal.n_u
    off_nominal = max(abs(float(setup.constraint.phi(p[n_u:]).max()))
                      for p in res.log.trimmed()["p"])
    assert off_nominal > 1e-3


@pytest.mark.parametrize("name,duration", [("paper_force", 1.0), ("paper_pressing", 1.5),
                                           ("paper_disturbed", 1.2)])
def test_one_sided_contact_stops_where_python_stops(name, duration):
    """[contact] unilateral in the compiled checks: paper_force pulls within milliseconds
    (contact_lost, same sample, same reason), paper_pressing keeps its contact within the
    pull tolerance (ok), paper_disturbed made one-sided (lambda_d = 0) pulls early."""
    sc = load_scenario(name).replace(sim={"duration": duration}, contact={"unilateral": True})
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(build(sc)).run()
    assert (res.status, res.log.count, res.reason) == (ref.status, ref.log.count, ref.reason)
    name_, diff = max_log_difference(res, ref)
    assert diff < TOL, (name_, diff)
    if name != "paper_pressing":
        assert res.status == "contact_lost" and res.log.count < 100


@pytest.mark.parametrize("name,sensor", [
    ("paper_disturbed", {"noise_q": 1e-4, "noise_qdot": 1e-3, "noise_lambda": 1e-3}),
    ("paper_disturbed", {"noise_qdot": 2e-3, "torque_limit": (0.003, 0.002)}),
    ("spatial_plane", {"noise_q": 1e-4, "noise_lambda": 5e-4})])
def test_sensor_noise_and_torque_limit_match_reference_twin(name, sensor):
    """[sensor] noise (drawn ahead by sim.setup.sensors.noise_sequence, the Python loop's own
    stream) and the torque saturation in the compiled period: the same trajectory as the
    reference twin to 1e-10."""
    sc = _compiled_scenario(name).replace(sensor=sensor, sim={"duration": 1.2},
                                          contact={"unilateral": False})
    setup = build(sc)
    assert unsupported(setup) is None
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(setup).run()
    assert (res.status, res.log.count) == (ref.status, ref.log.count)
    name_, diff = max_log_difference(res, ref)
    assert diff < TOL, (name_, diff)
    clean = CompiledLoop.build(build(sc.replace(sensor={
        "noise_q": 0.0, "noise_qdot": 0.0, "noise_lambda": 0.0, "torque_limit": ()}))).run()
    # the sensors made a difference (the comparison could fail): torques differ
    assert np.abs(clean.log.trimmed()["tau"] - res.log.trimmed()["tau"]).max() > 1e-5
    if "torque_limit" in sensor:
        lim = np.asarray(sensor["torque_limit"])
        assert (np.abs(res.log.trimmed()["tau"]) <= lim).all()
        assert (np.abs(res.log.trimmed()["tau"]) == lim).any()  # the limit acted


def test_failure_stops_at_the_same_sample_as_python():
    """A drift threshold the run crosses part-way: the chunked run recovers the exact sample
    and keeps the samples before it, as the Python loop."""
    sc = load_scenario("paper_disturbed").replace(sim={"duration": 1.0,
                                                       "max_constraint_violation": 2e-13})
    py = simulate(sc)
    res = CompiledLoop.build(build(sc), chunk=64).run()
    assert py.status == res.status == "diverged"
    assert 1 < py.log.count < 1001
    assert res.log.count == py.log.count
    assert "constraint drift" in res.error and res.error == py.error
    np.testing.assert_allclose(res.log.trimmed()["q"], py.log.trimmed()["q"], atol=1e-12)


def test_a_state_blown_up_in_a_step_is_a_divergence_as_in_python():
    """A disturbance too large for the model makes the state NaN within a plant step: the
    compiled loop reports the Python loop's divergence (not a singular configuration at
    q = NaN), at the same sample."""
    sc = load_scenario("paper_nominal").replace(
        disturbance={"kind": "paper", "t_on": 0.0, "amplitude": (1e308, 1e308)},
        sim={"duration": 0.2})
    py = simulate(sc, backend="python")
    for backend in ("compiled", "compiled-c"):
        res = simulate(sc, backend=backend)
        assert (res.status, res.log.count, res.reason) == (py.status, py.log.count,
                                                           py.reason)
    assert py.status == "diverged" and "within a plant step" in py.reason
    for chunk in (1, 3, 64):  # the state blown up at a chunk's end: found in the next one
        res = CompiledLoop.build(build(sc), chunk=chunk).run()
        assert (res.status, res.log.count, res.reason) == (py.status, py.log.count,
                                                           py.reason), chunk


def test_spatial_paper_variant_diverges_at_the_same_sample():
    """The literal law on the spatial plane scenario runs into a near-singular J (see the
    scenario's description): both paths stop at the same sample with the same error."""
    sc = load_scenario("spatial_plane").replace(controller={"kind": "adaptive_hinf",
                                                            "variant": "paper"},
                                                sim={"duration": 1.0},
                                                contact={"unilateral": False})
    ref = simulate(sc, reference=True)
    res = CompiledLoop.build(build(sc), chunk=100).run()
    assert ref.status == res.status == "diverged"
    assert res.log.count == ref.log.count < 1001
    assert res.error == ref.error
    assert max_log_difference(res, ref)[1] < TOL


def test_generated_c_equals_virtual_machine_and_trials_map():
    sc = load_scenario("paper_disturbed").replace(sim={"duration": 1.3})
    setup = build(sc)
    vm = CompiledLoop.build(setup)
    c = CompiledLoop.build(setup, codegen=True)
    a, b = vm.run(), c.run()
    assert b.status == "ok"
    assert max_log_difference(a, b)[1] < 1e-12
    # two trials in one map: the scenario's and one with twice the disturbance
    x0 = np.column_stack([c.x0(), c.x0(2 * np.asarray(sc.disturbance.amplitude))])
    xf = run_trials(c, x0, threads=2)
    nq = setup.plant.rigid.nq
    last = a.log.trimmed()
    # the final state after N - 1 periods: q, v at the last sample
    np.testing.assert_allclose(xf[:nq, 0], last["q"][-1], atol=1e-12)
    assert np.abs(xf[:nq, 1] - last["q"][-1]).max() > 1e-9  # the other trial differs


def test_cli_backends_are_the_simulate_backends():
    from pin_dem.sim.cli import run as cli_run
    from pin_dem.sim.loop import run
    assert cli_run.BACKENDS == run.BACKENDS


def test_backend_dispatch_and_fallback(capsys):
    sc = load_scenario("paper_nominal").replace(sim={"duration": 0.3})
    res = simulate(sc, backend="compiled")
    py = simulate(sc, backend="python")
    assert (res.backend, py.backend) == ("compiled", "python")
    assert max_log_difference(res, py)[1] < TOL
    assert capsys.readouterr().err == ""  # no fallback line
    delayed = simulate(sc.replace(sim={"duration": 0.05}, sensor={"delay_periods": 1}),
                       backend="compiled")
    assert delayed.status == "ok"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "running the Python loop" in err and "delay" in err


def test_auto_backend_picks_the_compiled_path_and_records_it(capsys, tmp_path):
    """The default backend: generated C on a compiled scenario (the Python loop's run to
    1e-10), the Python loop with the one fallback line elsewhere; config.json of a run
    directory records what ran and why."""
    import json

    from pin_dem.sim.cli.main import main

    sc = load_scenario("paper_nominal").replace(sim={"duration": 0.3})
    res = simulate(sc)
    assert (res.backend_requested, res.backend, res.backend_note) == ("auto", "compiled-c", "")
    assert max_log_difference(res, simulate(sc, backend="python"))[1] < TOL
    capsys.readouterr()
    delayed = simulate(sc.replace(sim={"duration": 0.05}, sensor={"delay_periods": 1}))
    err = capsys.readouterr().err
    assert (delayed.backend, delayed.status) == ("python", "ok")
    assert err.count("\n") == 1 and "delay" in err and "delay" in delayed.backend_note
    ref = simulate(sc.replace(sim={"duration": 0.05}), backend="reference")
    assert ref.backend == "reference"
    out = tmp_path / "run"
    toml = tmp_path / "short.toml"
    from pin_dem.sim.setup.scenario import scenario_to_toml

    toml.write_text(scenario_to_toml(sc))
    assert main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["backend"] == {"requested": "auto", "used": "compiled-c", "note": ""}


def test_a_controller_changed_in_python_is_not_compiled(capsys):
    """A setup whose controller has a method replaced on the instance, or is of a user's
    subclass, runs in the Python loop (the compiled period would silently run the package's
    law instead), with the one line naming why."""
    from pin_dem.control import AdaptiveNNHinfController

    sc = load_scenario("paper_nominal").replace(sim={"duration": 0.05})
    setup = build(sc)
    step = setup.controller.step
    setup.controller.step = lambda meas, ref: step(meas, ref)
    res = simulate(setup)
    assert res.backend == "python" and "controller's step replaced" in res.backend_note
    assert "controller's step replaced" in capsys.readouterr().err

    class Mine(AdaptiveNNHinfController):
        pass

    setup = build(sc)
    setup.controller.__class__ = Mine
    assert "class Mine" in unsupported(setup)


def test_generated_c_unavailable_runs_the_vm(capsys, monkeypatch):
    """backend='compiled-c' without a working C compiler: one line, then the same run in the
    VM (chunk functions built for C are forgotten). The gain k0 is one no other test uses and
    the compile never succeeds, so no cached C exists and the compiler is really asked for."""
    monkeypatch.setenv("CC", "/nonexistent/cc")
    sc = load_scenario("paper_nominal").replace(sim={"duration": 0.3},
                                                controller={"k0": 47.123})
    from pin_dem.sim.loop.compiled import try_compiled

    res = try_compiled(build(sc), codegen=True)
    err = capsys.readouterr().err
    assert "generated C unavailable" in err and "CC=/nonexistent/cc" in err
    assert err.count("\n") == 1
    assert max_log_difference(res, simulate(sc, reference=True))[1] < TOL


def test_bench_compiled_quick(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parent.parent
    out = tmp_path / "compiled.json"
    subprocess.run([sys.executable, str(repo / "benchmarks" / "bench_compiled.py"), "--quick",
                    "-o", str(out)], check=True, capture_output=True, timeout=600)
    data = json.loads(out.read_text())
    assert set(data["us_per_period"]) >= {"python", "vm_run", "c_run", "vm_bare", "c_bare"}
    assert all(v > 0 for v in data["trials_per_s"].values())


def test_python_only_features_are_not_compiled():
    assert unsupported(build(load_scenario("paper_force"))) is None  # one-sided: below
    assert "delay" in unsupported(build(load_scenario("paper_nominal").replace(
        sensor={"delay_periods": 1})))
    assert unsupported(build(load_scenario("paper_pressing").replace(
        plant={"com_translation": True}))) is None  # compiled: tests/test_compiled_com.py
    assert unsupported(build(load_scenario("paper_nominal").replace(
        constraint={"plant_tilt_rad": 0.01}))) is None  # compiled: the test below


def test_contact_controller_falls_back_to_the_python_loop(capsys):
    """The contact controller is not compiled on the pinned DEM plant: there
    ``backend="compiled"`` runs the Python loop after one line naming why, and gives the
    Python run exactly."""
    sc = load_scenario("spatial_plane").replace(sim={"duration": 0.2})
    res = simulate(sc, backend="compiled")
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller 'contact' on plant 'dem'" in err[0], err
    ref = simulate(sc)
    assert res.status == ref.status == "ok"
    np.testing.assert_array_equal(res.log.trimmed()["q"], ref.log.trimmed()["q"])


def test_large_generated_c_is_compiled_at_O1_with_the_same_bits(tmp_path):
    """A generated file over native.LARGE_LINES lines is compiled with -O1 instead of -O3
    (gcc's -O3 is slow on the arms' straight-line periods): the two levels give the same
    results bit for bit, checked on a chunk of the paper's period compiled both ways."""
    import subprocess

    import casadi as ca

    from pin_dem.sim.loop.compiled import native
    from pin_dem.sim.loop.compiled.loop import _chunk_of

    small, large = tmp_path / "small.c", tmp_path / "large.c"
    small.write_text("int x;\n" * 10)
    large.write_text("int x;\n" * (native.LARGE_LINES + 1))
    assert native.cflags(small) == native.CFLAGS
    assert "-O1" in native.cflags(large) and "-O3" not in native.cflags(large)
    loop = CompiledLoop.build(build(load_scenario("paper_disturbed")), verbose=False)
    f = _chunk_of(loop.period, 40, "chunk")
    cwd = Path.cwd()
    try:
        import os

        os.chdir(tmp_path)
        f.generate("chunk.c")
    finally:
        os.chdir(cwd)
    outs = []
    for level in ("-O1", "-O3"):
        so = tmp_path / f"chunk{level}.so"
        flags = [level if x == "-O3" else x for x in native.CFLAGS]
        subprocess.run([shutil.which("gcc") or "cc", *flags, "-shared", "-fPIC",
                        str(tmp_path / "chunk.c"), "-o", str(so), "-lm"], check=True)
        ev = native.Evaluator(ca.external("chunk", str(so)), loop.layout.nx, loop.layout.ny,
                              40, 1)
        Y = np.empty((40, loop.layout.ny))
        ev.into(loop.x0(), np.arange(40.0), Y, None, loop.theta)
        outs.append(Y)
    assert np.isfinite(outs[0]).all() and np.abs(outs[0]).max() > 0
    assert np.array_equal(outs[0], outs[1])
