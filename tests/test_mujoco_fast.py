"""The MuJoCo plant's per-period path against its plainly written reference twin
(sim/plants/mujoco_reference.py): the coordinate maps, the sensors and the contact reading
give the same floats bit for bit, and whole runs of the shipped MuJoCo scenarios (Python loop
and MuJoCo's own stepping under the compiled controller, a run that loses contact, a spatial
arm) log exactly the same numbers. One test checks that the comparison sees a one-ulp change
of a single quantity."""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.plants.mujoco_plant import MuJoCoPlant  # noqa: E402
from pin_dem.sim.plants.mujoco_reference import TWINS, use_reference  # noqa: E402
from pin_dem.sim.setup.build import build  # noqa: E402
from pin_dem.sim.setup.scenario import Scenario, load_scenario  # noqa: E402

SCENARIOS = Path(__file__).resolve().parent.parent / "sim" / "scenarios"


def _scenario(name: str, duration: float | None, **mj: float) -> Scenario:
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    if duration is not None:
        sc = dc.replace(sc, sim=dc.replace(sc.sim, duration=duration))
    if mj:
        sc = dc.replace(sc, plant=dc.replace(sc.plant, mujoco=dc.replace(sc.plant.mujoco, **mj)))
    return sc


def _reference_run(monkeypatch: pytest.MonkeyPatch, sc: Scenario, backend: str):
    """The run with every fast method of the plant class replaced by its twin (also during
    build: reset, preload)."""
    with monkeypatch.context() as mp:
        for fast, ref in TWINS.items():
            mp.setattr(MuJoCoPlant, fast, getattr(MuJoCoPlant, ref))
        return simulate(build(sc), backend=backend)


def _assert_identical(a, b) -> None:
    """Same status, error, samples; every log and the contact log equal bit for bit."""
    assert (a.status, a.error, a.log.count) == (b.status, b.error, b.log.count)
    A, B = a.log.trimmed(), b.log.trimmed()
    assert A.keys() == B.keys()
    for k in A:
        assert np.array_equal(A[k], B[k], equal_nan=True), k
    ca, cb = a.setup.plant.contact_arrays(), b.setup.plant.contact_arrays()
    for k in ca:
        assert np.array_equal(ca[k], cb[k], equal_nan=True), f"contact {k}"


def _states(plant: MuJoCoPlant, rng: np.random.Generator, count: int):
    """Random SM states of the plant (base pose and joints, velocities), as (q, v)."""
    sm = plant.sm
    nb = 1 if sm.planar else 3
    for _ in range(count):
        q_dem = rng.uniform(-3.0, 3.0, nb + sm.n_active)
        v_dem = rng.normal(size=nb + sm.n_active)
        q, v = sm.state_from_dem(q_dem, v_dem)
        q[: 2 if sm.planar else 3] += rng.normal(size=2 if sm.planar else 3)
        v[: 2 if sm.planar else 3] = rng.normal(size=2 if sm.planar else 3)
        yield q, v


@pytest.mark.parametrize("name", ["contact_mujoco", "ur5_press_mujoco"])
def test_maps_and_sensors_are_the_reference_floats(name: str) -> None:
    """At random states (and after MuJoCo steps from them, pressed or not): the map into
    MuJoCo, the map back, the contact reading and every sensor reading equal the twins'."""
    sc = _scenario(name, 0.3, separation_tolerance=1.0)  # pushed off: no stop
    taus = simulate(build(sc), backend="python").log.trimmed()["tau"]  # the run's, pressing
    setup = build(sc)
    plant: MuJoCoPlant = setup.plant  # type: ignore[assignment]
    twin: MuJoCoPlant = use_reference(build(sc).plant)  # type: ignore[arg-type]
    rng = np.random.default_rng(3)
    d, e = plant.mj_data, twin.mj_data
    for q, v in _states(plant, rng, 40):
        plant._load_state(q, v)
        twin._load_state(q, v)
        assert np.array_equal(d.qpos, e.qpos) and np.array_equal(d.qvel, e.qvel)
        for qp, qv in ((d.qpos, d.qvel), (d.qpos * 1.01, d.qvel)):  # unnormalised quaternion
            for x, y in zip(plant.from_mujoco(qp, qv), twin.from_mujoco(qp, qv), strict=True):
                assert np.array_equal(x, y)
    pressed = 0
    for k in range(400):  # the run's torques, then pushed around
        tau = taus[k] if k < len(taus) else 0.05 * np.sin(0.1 * k + np.arange(plant.n))
        for p in (plant, twin):
            p.step(tau, setup.scenario.sim.dt_control)
        assert np.array_equal(plant.lam, twin.lam) and plant._contact[:2] == twin._contact[:2]
        a, b = plant.output(), twin.output()
        for f in dc.fields(a):
            assert np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True), f
        pressed += int(plant.lam[0] > 0)
    assert np.array_equal(plant.contact_arrays()["slip"], twin.contact_arrays()["slip"],
                          equal_nan=True)
    assert pressed > 20, pressed  # the contact branch ran


def test_free_flight_sensors_are_the_reference_floats() -> None:
    """No surface (phi of the placeholder constraint at Pinocchio's position)."""
    from pin_dem import SMModel, chain_from_urdf, dem_to_sm
    from pin_dem.examples import urdf_path
    from pin_dem.sim.plants.mujoco_plant import ContactSettings

    for dem in ("uarm_dem", "spatial3_dem"):
        sm = SMModel(dem_to_sm(chain_from_urdf(urdf_path(dem)), 5.0))
        a, b = (MuJoCoPlant(sm, None, ContactSettings()) for _ in range(2))
        use_reference(b)
        rng = np.random.default_rng(5)
        for q, v in _states(a, rng, 5):
            a.reset(q, v)
            b.reset(q, v)
            for k in range(20):
                tau = 0.01 * np.cos(0.3 * k + np.arange(sm.n_active))
                a.step(tau, 1e-3)
                b.step(tau, 1e-3)
                oa, ob = a.output(), b.output()
                for f in dc.fields(oa):
                    assert np.array_equal(getattr(oa, f.name), getattr(ob, f.name)), f


@pytest.mark.parametrize("name,duration,backend", [
    ("paper_nominal_mujoco", None, "python"),  # loses contact at ~0.28 s
    ("paper_force_mujoco", 0.6, "python"),
    ("paper_disturbed_mujoco", 0.6, "python"),
    ("contact_mujoco", 1.2, "python"),  # the disturbance from 1 s
    ("ur5_press_mujoco", 0.4, "python"),  # spatial, more than three joints: Python loop
])
def test_runs_log_the_reference_numbers(monkeypatch: pytest.MonkeyPatch, name: str,
                                        duration: float | None, backend: str) -> None:
    """Whole runs: the fast plant and its twin log the same numbers bit for bit."""
    sc = _scenario(name, duration)
    _assert_identical(simulate(build(sc), backend=backend),
                      _reference_run(monkeypatch, sc, backend))


@pytest.mark.parametrize("name,duration,timestep", [
    ("paper_disturbed_mujoco", None, 1e-3),  # one mj_step per period; loses contact
    ("contact_mujoco", 1.2, 2.5e-4),  # four steps per period: one rollout from 1 s (tau_d)
])
def test_compiled_runs_log_the_reference_numbers(monkeypatch: pytest.MonkeyPatch, name: str,
                                                 duration: float | None,
                                                 timestep: float) -> None:
    """The compiled controller on MuJoCo's own stepping (``step_native``): the same."""
    pytest.importorskip("casadi")
    sc = _scenario(name, duration, timestep=timestep)
    a = simulate(build(sc), backend="compiled")
    assert a.backend == "compiled"
    _assert_identical(a, _reference_run(monkeypatch, sc, "compiled"))


def test_the_comparison_sees_one_ulp(monkeypatch: pytest.MonkeyPatch) -> None:
    """A fast sensor off by one ulp in one quantity (the end-effector angle rate) fails the
    comparison: the regression tests above can fail."""
    sc = _scenario("paper_force_mujoco", 0.05)
    good = MuJoCoPlant.output

    def off_by_one_ulp(self: MuJoCoPlant):  # noqa: ANN202
        out = good(self)
        pdot = out.pdot.copy()
        pdot[0] = np.nextafter(pdot[0], np.inf)
        return dc.replace(out, pdot=pdot)

    ref = _reference_run(monkeypatch, sc, "python")
    monkeypatch.setattr(MuJoCoPlant, "output", off_by_one_ulp)
    with pytest.raises(AssertionError, match="pdot"):
        _assert_identical(simulate(build(sc), backend="python"), ref)
