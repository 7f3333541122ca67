"""The ``mujoco_compiled`` section: microseconds per control period of the MuJoCo plant's
closed loop, the Python loop against the compiled controller (CasADi's VM and generated C,
:mod:`pin_dem.sim.loop.compiled.mujoco_loop`), measured in one process: the paper's
H-infinity law (``paper_disturbed_mujoco``, ``paper_force_mujoco``) and the contact
controller (``contact_mujoco``).

``us_per_period`` is ``RunResult.wall_time`` (the loop alone, as metrics.json reports it) over
the run's periods, best of interleaved rounds; ``controller_us`` times the controller alone on
the Python run's logged measurements (``controller.step`` against one call of the compiled
function). ``plant_us`` is the plant alone, in process CPU time (best of the rounds): one
``output()`` and one ``step_native()`` per period replaying the Python run's torques, with the
plant's per-period methods (``fast``) and with their reference twins
(:mod:`pin_dem.sim.plants.mujoco_reference`, ``reference``), and MuJoCo's own calls of a period
(``mujoco``: ``mj_step`` and the sampling ``mj_forward`` from the same inputs); the plant's
Python per period is ``fast - mujoco``. Needs MuJoCo and the ``[fast]`` extra (a note without
them).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pin_dem.control import Measurement
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

BACKENDS = ("python", "compiled", "compiled-c")


def per_period(name: str, backend: str, duration: float | None) -> tuple[float, str, int]:
    """(us per period, status, samples) of one run."""
    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    res = simulate(build(sc), backend=backend)
    if res.backend != backend:
        raise RuntimeError(f"{name} ran on {res.backend}, not {backend}: {res.backend_note}")
    return 1e6 * res.wall_time / max(res.log.count - 1, 1), str(res.status), res.log.count


def controller_cost(name: str, duration: float | None) -> dict[str, float]:
    """us per call of the Python controller and of the compiled one (VM, C) on the same
    measurements."""
    from pin_dem.sim.loop.compiled.controller_fn import CompiledController

    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    L = simulate(build(sc), backend="python").log.trimmed()
    out = {}
    for label in BACKENDS:
        setup = build(sc)
        ctrl: Any = setup.controller
        ref = setup.reference
        n = setup.nominal.n_active
        meas = [Measurement.trusted(float(L["t"][k, 0]), L["q_dem"][k], L["v"][k, -n:],
                                    L["p"][k], L["pdot"][k], L["lam"][k])
                for k in range(len(L["t"]))]
        ctrl.reset(meas[0], ref)
        if label == "python":
            t0 = time.perf_counter()
            for m in meas:
                ctrl.step(m, ref)
        else:
            cc = CompiledController(setup, codegen=label == "compiled-c", verbose=False)
            t0 = time.perf_counter()
            for m in meas:
                cc.step(m.t, m.q, m.qdot_m, m.p, m.pdot, m.lam)
        out[label] = 1e6 * (time.perf_counter() - t0) / len(meas)
    return out


def plant_cost(name: str, duration: float | None, rounds: int) -> dict[str, float | None]:
    """us of process CPU time per period of the MuJoCo plant (module doc: ``plant_us``)."""
    import mujoco

    from pin_dem.sim.plants.mujoco_reference import use_reference

    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    taus = simulate(build(sc), backend="python").log.trimmed()["tau"][:-1]
    dt, k = sc.sim.dt_control, max(len(taus), 1)

    def replay(reference: bool, record: list[tuple[Any, ...]] | None = None) -> float:
        plant: Any = build(sc).plant
        if reference:
            use_reference(plant)
        plant.accel(plant.t, plant.q, plant.v, np.zeros(plant.n))  # as the loops start
        h, d = plant.settings.timestep, plant.mj_data
        t0 = time.process_time()
        for tau in taus:
            plant.output()
            if record is not None:  # MuJoCo's inputs of this period (outside the timing)
                qpos, qvel = plant.to_mujoco(plant.q, plant.v)
                record.append((qpos, qvel, d.qacc_warmstart.copy(),
                               tau + plant.disturbance(plant.t + 0.5 * h),
                               tau + plant.disturbance(plant.t + dt)))
            plant.step_native(tau, dt)
        return 1e6 * (time.process_time() - t0) / k

    rec: list[tuple[Any, ...]] = []
    replay(False, rec)
    plant: Any = build(sc).plant
    m, d = plant.mj_model, plant.mj_data

    def mujoco_only(step: bool) -> float:
        t0 = time.process_time()
        for qpos, qvel, warm, f_step, f_sample in rec:
            d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos, qvel, warm
            d.qfrc_applied[6:] = f_step
            if step:
                mujoco.mj_step(m, d, 1)
            d.qfrc_applied[6:] = f_sample
            if step:
                mujoco.mj_forward(m, d)
        return 1e6 * (time.process_time() - t0) / k

    best: dict[str, float] = {}
    for _ in range(rounds):
        for key, us in (("fast", replay(False)), ("reference", replay(True)),
                        ("mujoco", mujoco_only(True) - mujoco_only(False))):
            best[key] = min(best.get(key, np.inf), us)
    one_step = plant._n_sub(dt) == 1  # the recorded inputs are one MuJoCo step's
    return {"fast": best["fast"], "reference": best["reference"],
            "mujoco": best["mujoco"] if one_step else None}


def bench_mujoco_compiled(quick: bool = False, rounds: int = 5) -> dict[str, Any]:
    """The section (module doc)."""
    from pin_dem.sim.loop.compiled import available

    why = available()
    try:
        import mujoco  # noqa: F401
    except ImportError:
        from pin_dem.install import install_hint

        why = why or f"mujoco is not installed ({install_hint('mujoco')})"
    if why is not None:
        return {"available": False, "reason": why}
    rounds = 1 if quick else rounds
    cases = {"paper_disturbed_mujoco": None, "paper_force_mujoco": 0.3 if quick else None,
             "contact_mujoco": 0.3 if quick else None}  # the contact controller, 6 s
    for name in cases:  # build and compile once, outside the timing
        for b in BACKENDS[1:]:
            per_period(name, b, 0.01)
    best: dict[str, dict[str, float]] = {n: {} for n in cases}
    info: dict[str, dict[str, object]] = {n: {} for n in cases}
    for _ in range(rounds):
        for name, dur in cases.items():
            for b in BACKENDS:
                us, status, count = per_period(name, b, dur)
                best[name][b] = min(best[name].get(b, np.inf), us)
                info[name] = {"status": status, "samples": count}
    ctrl = {name: controller_cost(name, dur) for name, dur in cases.items()}
    plant = {name: plant_cost(name, dur, rounds) for name, dur in cases.items()}
    return {"available": True, "rounds": rounds,
            "cases": {n: {**info[n], "us_per_period": best[n], "controller_us": ctrl[n],
                          "plant_us": plant[n]} for n in cases}}


def table(out: dict[str, Any]) -> str:
    """The console lines of :func:`bench_mujoco_compiled`."""
    if not out["available"]:
        return f"mujoco_compiled: not run ({out['reason']})"
    return "\n".join(
        f"{n} ({c['samples']} samples, {c['status']}): us/period "
        + ", ".join(f"{k} {v:.0f}" for k, v in c["us_per_period"].items())
        + "; controller us/call " + ", ".join(f"{k} {v:.1f}" for k, v in
                                              c["controller_us"].items())
        + "; plant CPU us/period " + ", ".join(f"{k} {v:.1f}" for k, v in
                                               c["plant_us"].items() if v is not None)
        for n, c in out["cases"].items())
