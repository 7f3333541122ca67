"""The closed loop: sample the plant, run the controller, hold its torque for one period.

Logging goes into arrays preallocated for the whole run; a failure (divergence, singular J,
constraint drift, a unilateral contact that would pull) stops the loop, keeps every sample
taken so far and gives the run its status (:mod:`sim.evaluation.outcome`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from pin_dem import linalg
from pin_dem.control import Measurement, Reference
from pin_dem.errors import PinDemError
from pin_dem.sim.evaluation.outcome import classify_log, status_of_exception
from pin_dem.sim.loop.runlog import RunLog, RunResult, SampleChecks, progress_line
from pin_dem.sim.setup.build import Setup, build
from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.setup.sensors import Sensors
from pin_dem.task_space import hadamard_ratio

Array = NDArray[np.float64]


@runtime_checkable
class _Regressor(Protocol):
    """A controller that exposes the regressor Xi of its network (logged when it has
    weights)."""

    @property
    def Xi(self) -> Array: ...


@runtime_checkable
class _ReferenceSampler(Protocol):
    """A controller that keeps the reference sample of its last step (x1^d, lambda^d)."""

    @property
    def x1d(self) -> Array: ...

    @property
    def lambda_d(self) -> Array: ...


@runtime_checkable
class _ReferenceStepper(Protocol):
    """A controller with a slow, clear twin of ``step``."""

    def step_reference(self, meas: Measurement, ref: Reference) -> Array: ...


#: closed-loop backends of :func:`simulate`
BACKENDS = ("auto", "python", "reference", "compiled", "compiled-c")


def simulate(sc: Scenario | Setup, progress: bool = False, reference: bool = False,
             backend: str = "auto") -> RunResult:
    """Run the closed loop of a scenario (or of an already built setup).

    ``backend="compiled"`` runs the whole loop as one CasADi function per period in CasADi's
    virtual machine, ``"compiled-c"`` as generated C (:mod:`sim.loop.compiled`, the ``[fast]``
    extra); where that is not possible (extra or toolchain missing, a scenario it does not
    compile) the run falls back to the Python loop with one line on stderr saying why.
    ``"auto"`` (the default) takes generated C where the ``[fast]`` extra, a C compiler and
    the scenario allow, the VM where only the compiler is missing, and the Python loop
    otherwise: silently when the extra is not installed, with the same one line when the
    scenario is not compiled. The result records the choice (:attr:`RunResult.backend`,
    ``backend_note``; ``config.json`` of a run directory). ``"python"`` is the Python loop;
    ``"reference"`` (or ``reference=True``, whatever the backend) its reference twin.

    The run is in the result's logs. The Python loop also leaves the setup's plant and
    controller objects where the run ended; the compiled period does not step them (they
    keep their start state), except the contact controller's states (weights, force integral,
    friction estimate, CoM velocity) after a compiled MuJoCo run. Build a fresh setup (or
    pass the scenario) for each run.

    ``reference=True`` runs the slow, clear twin of every hot-path step (validated
    measurements, ``plant.step_reference``, ``controller.step_reference``, det J from a fresh
    task Jacobian of the plant's DEM, row-by-row logging): the same trajectory to rounding,
    kept for the regression tests and the benchmark's before/after.
    """
    if backend not in BACKENDS:
        raise PinDemError(f"unknown backend {backend!r}, expected one of {BACKENDS}")
    pristine = not isinstance(sc, Setup)  # built here: nobody has changed it
    setup = sc if isinstance(sc, Setup) else build(sc)
    requested, note = backend, ""
    reference = reference or backend == "reference"
    if reference:
        backend = "reference"
    elif backend == "auto":
        from pin_dem.sim.loop.compiled import auto_backend
        backend, note = auto_backend(setup)
    if backend in ("compiled", "compiled-c"):
        from pin_dem.sim.loop.compiled import try_compiled
        res, note = try_compiled(setup, progress, codegen=backend == "compiled-c",
                                 noted=True, pristine=pristine)
        if res is not None:  # a fresh result: recorded on it (no copy)
            res.backend_requested, res.backend_note = requested, note
            return res
        backend = "python"
    res = _python_loop(setup, progress, reference)
    res.backend, res.backend_requested, res.backend_note = backend, requested, note
    return res


def _python_loop(setup: Setup, progress: bool, reference: bool) -> RunResult:
    """The closed loop in Python (``reference``: its reference twin)."""
    sc = setup.scenario
    plant, ctrl, ref, con = setup.plant, setup.controller, setup.reference, setup.constraint
    nominal = setup.nominal
    regressor = ctrl if isinstance(ctrl, _Regressor) and ctrl.Theta.size else None
    step_reference = ctrl.step_reference if isinstance(ctrl, _ReferenceStepper) else ctrl.step
    dt = sc.sim.dt_control
    N = int(round(sc.sim.duration / dt)) + 1
    n, m, r = nominal.n_active, con.m, con.r
    log = RunLog(N, {"t": 1, "q": plant.nq, "v": plant.nv, "tau": n, "taud": n,
                     "lam": m, "lamd": m, "x1": r, "x1d": r, "phi": m,
                     "p": nominal.task_dim, "pdot": nominal.task_dim, "s_tilde": 2 * r,
                     "theta_norm": 1, "det_j": 1, "q_dem": nominal.nq,
                     **({"Xi": regressor.Xi.size} if regressor is not None else {})})
    x1d, x1d_dot, x1d_ddot, lam_d = (np.zeros(r), np.zeros(r), np.zeros(r), np.zeros(m))
    x1i = list(con.x1_index)
    n_u = nominal.n_u
    tau = np.zeros(n)
    if reference:
        plant.accel_reference(plant.t, plant.q, plant.v, tau)  # lambda at t = 0, zero torque
    else:
        plant.accel(plant.t, plant.q, plant.v, tau)
    # the plant's own task Jacobian (DEM plant) or one of the plant's DEM (SM plant), det J
    plant_J = getattr(plant, "task_jacobian", None)
    # base-rooted task coordinates (more than three joints): the camera's pose, the base
    # attitude and the encoders give p = [q_b; pose; extra] (pin_dem.task_coords); the plant's
    # own Jacobian is the pose's, so det J comes from the plant's DEM
    to_task = nominal.task_from_pose if nominal.base_rooted else None
    if to_task is not None:
        plant_J = None
    D = log.data
    # the fast path writes into the preallocated logs through local names
    Dt, Dq, Dv, Dtau, Dtaud, Dlam, Dlamd, Dx1d, Dphi, Dp, Dpdot, Ds, Dtheta, Dqdem = (
        D[name] for name in ("t", "q", "v", "tau", "taud", "lam", "lamd", "x1d", "phi", "p",
                             "pdot", "s_tilde", "theta_norm", "q_dem"))
    DXi = D.get("Xi")
    sampler = ctrl if isinstance(ctrl, _ReferenceSampler) else None
    status, error = "ok", None
    t_wall = time.perf_counter()
    step_every = max(N // 50, 1)
    checks = SampleChecks.of(sc)
    sensors = Sensors(sc.sensor, n, sc.seed) if sc.sensor.active else None
    try:
        for k in range(N):
            out = plant.output()
            if to_task is not None:
                p_k, pdot_k = to_task(out.q_dem, out.p, out.pdot, out.qdot_m)
                out = dataclasses.replace(out, p=p_k, pdot=pdot_k)
            if sensors is not None:  # noisy / delayed readings (sim/setup/sensors.py)
                meas = Measurement(out.t, *sensors.measure(out))
            elif reference:
                meas = Measurement(out.t, out.q_dem, out.qdot_m, out.p, out.pdot, out.lam)
            else:  # the plant's outputs are fresh, finite copies: skip the validation
                meas = Measurement.trusted(out.t, out.q_dem, out.qdot_m, out.p, out.pdot,
                                           out.lam)
            if k == 0:
                ctrl.reset(meas, ref)
            tau = step_reference(meas, ref) if reference else ctrl.step(meas, ref)
            if sensors is not None:
                tau = sensors.saturate(tau)
            if reference:
                ref.fill(out.t, x1d, x1d_dot, x1d_ddot, lam_d)
                row = log.row(k)
                row["t"][0] = out.t
                row["q"][:] = plant.q
                row["v"][:] = plant.v
                row["tau"][:] = tau
                row["taud"][:] = plant.disturbance(out.t)
                row["lam"][:] = out.lam
                row["lamd"][:] = lam_d
                row["x1"][:] = out.p[n_u:][x1i]
                row["x1d"][:] = x1d
                row["phi"][:] = out.phi
                row["p"][:] = out.p
                row["pdot"][:] = out.pdot
                row["s_tilde"][:] = ctrl.s_tilde
                row["theta_norm"][0] = (float(np.linalg.norm(ctrl.Theta)) if ctrl.Theta.size
                                        else 0.0)
                row["q_dem"][:] = out.q_dem
                if regressor is not None:
                    row["Xi"][:] = regressor.Xi.ravel()
                det, ratio = hadamard_ratio(setup.plant_dem.task_jacobian(out.q_dem))
            else:
                Dt[k, 0] = out.t
                Dq[k] = plant.q
                Dv[k] = plant.v
                Dtau[k] = tau
                Dtaud[k] = plant.disturbance_at(out.t)
                Dlam[k] = out.lam
                if sampler is not None:  # the controller's own reference sample at out.t
                    Dlamd[k] = sampler.lambda_d
                    Dx1d[k] = sampler.x1d
                else:
                    ref.fill(out.t, x1d, x1d_dot, x1d_ddot, lam_d)
                    Dlamd[k] = lam_d
                    Dx1d[k] = x1d
                Dphi[k] = out.phi
                Dp[k] = out.p  # x1 = p_a[x1_index] is filled from p after the loop
                Dpdot[k] = out.pdot
                Ds[k] = ctrl.s_tilde
                Theta = ctrl.Theta
                Dtheta[k, 0] = math.sqrt(Theta @ Theta) if Theta.size else 0.0
                Dqdem[k] = out.q_dem
                if DXi is not None and regressor is not None:
                    DXi[k] = regressor.Xi.ravel()
                J = plant_J() if plant_J is not None else \
                    setup.plant_dem.task_jacobian(out.q_dem)
                det, ratio = linalg.hadamard_ratio_fast(J)
            D["det_j"][k, 0] = det
            log.count = k + 1
            checks.check(out.t, plant.q, tau, out.phi, out.lam, ratio,
                         bool(np.isfinite(plant.q).all() and np.isfinite(tau).all())
                         if reference else None)
            if k == N - 1:
                break
            if reference:
                plant.step_reference(tau, dt, sc.sim.substeps)
            else:
                plant.step(tau, dt, sc.sim.substeps)
            if progress and (k % step_every == 0 or k == N - 2):
                progress_line(sc.name, k + 1, N, t_wall)
    except KeyboardInterrupt as exc:  # keep what was computed; the caller decides to stop
        status, error = status_of_exception(exc)
    except Exception as exc:  # diverged, contact lost, or any other error: still saved
        status, error = status_of_exception(exc)
    if not reference:
        D["x1"][: log.count] = D["p"][: log.count, n_u + np.array(x1i)]
    measured: dict[str, float] = {}
    if status == "ok":
        status, error = classify_log(setup, log.trimmed(), measured=measured)
    wall = time.perf_counter() - t_wall
    if progress:
        print("", file=sys.stderr)
    return RunResult(setup, log, status, error, wall,
                     measures=(log.count, measured) if measured else None)
