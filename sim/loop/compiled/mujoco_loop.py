"""The MuJoCo plant's closed loop with the compiled controller: per control period the
sensors read MuJoCo's data (:meth:`~sim.plants.mujoco_plant.MuJoCoPlant.output`, as the
Python loop does), one call of the compiled controller (:mod:`sim.loop.compiled.controller_fn`,
CasADi's VM or generated C: the H-infinity laws and the contact controller, whose state
``[Theta, xi, mu_hat, c']`` the call carries from one period to the next) and MuJoCo's own
stepping over the period
(:meth:`~sim.plants.mujoco_plant.MuJoCoPlant.step_native`: one ``mj_step(nstep)`` with the
torque held, or one ``mujoco.rollout`` when the disturbance changes from one MuJoCo step to
the next, its values at the steps' midpoints from one compiled call). No Python runs per
MuJoCo step.

The log, the checks and their order are :func:`sim.loop.run.simulate`'s (Python loop); the
run equals it to rounding (``tests/test_mujoco_compiled.py``: the controller's CasADi twin
of :mod:`sim.loop.compiled.law` or of :mod:`control.contact_law` is the only difference,
MuJoCo's steps are the same bit for bit).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from pin_dem import linalg
from pin_dem.casadi_terms import CompiledPathUnavailable
from pin_dem.control import ContactController, Measurement
from pin_dem.errors import (
    ControllerError,
    SingularConfigurationError,
)
from pin_dem.sim.evaluation.outcome import classify_log, status_of_exception
from pin_dem.sim.loop.compiled.contact import set_controller_state
from pin_dem.sim.loop.compiled.controller_fn import CompiledController, controller_unsupported
from pin_dem.sim.loop.compiled.numbers import disturbance_numbers
from pin_dem.sim.loop.compiled.period import _changed_in_python, _disturbance
from pin_dem.sim.loop.runlog import RunLog, RunResult, SampleChecks, progress_line
from pin_dem.sim.setup.build import Setup
from pin_dem.sim.setup.sensors import Sensors


def mujoco_unsupported(setup: Setup) -> str | None:
    """Why the MuJoCo loop with the compiled controller cannot run ``setup`` (None when it
    can)."""
    sc = setup.scenario
    if sc.plant_kind != "mujoco":
        return f"plant '{sc.plant_kind}' (the compiled MuJoCo loop runs the MuJoCo plant)"
    why = controller_unsupported(setup)
    if why is not None:
        return why
    if sc.disturbance.kind not in ("none", "paper"):
        return f"disturbance '{sc.disturbance.kind}'"
    return _changed_in_python("plant", setup.plant)


def _midpoint_disturbance(setup: Setup, n_sub: int, h: float) -> Any:
    """``taud(t0, amp, num) -> (n, n_sub)``: tau_d [N m] at the midpoints ``t0 + (k + 1/2)
    h`` of a period's MuJoCo steps (:func:`sim.loop.compiled.period._disturbance`, the
    scenario's tau_d with the same operations as :func:`sim.setup.disturbance.make_disturbance`,
    so the same values bit for bit), one compiled call per period."""
    n = setup.nominal.n_active
    t0, amp, num = ca.SX.sym("t0"), ca.SX.sym("amp", n), ca.SX.sym("num", 4)
    cols = [_disturbance(setup, t0 + (k + 0.5) * h, amp, num) for k in range(n_sub)]
    return ca.Function("taud_midpoints", [t0, amp, num], [ca.densify(ca.horzcat(*cols))])


@dataclass
class MuJoCoLoop:
    """A MuJoCo setup's closed loop on its compiled controller (module doc)."""

    setup: Setup
    controller: CompiledController
    codegen: bool

    @classmethod
    def build(cls, setup: Setup, codegen: bool = False, verbose: bool = True) -> MuJoCoLoop:
        why = mujoco_unsupported(setup)
        if why is not None:
            raise CompiledPathUnavailable(f"not compiled: {why}")
        return cls(setup, CompiledController(setup, codegen, verbose), codegen)

    def run(self, progress: bool = False) -> RunResult:
        """The whole trajectory (one trial), logged and checked as the Python loop."""
        setup = self.setup
        sc = setup.scenario
        ctrl, ref, con = setup.controller, setup.reference, setup.constraint
        plant: Any = setup.plant  # a MuJoCoPlant (mujoco_unsupported)
        cc = self.controller
        nominal = setup.nominal
        dt = sc.sim.dt_control
        N = int(round(sc.sim.duration / dt)) + 1
        n, m, r = nominal.n_active, con.m, con.r
        nth = cc.layout.n_theta
        log = RunLog(N, {"t": 1, "q": plant.nq, "v": plant.nv, "tau": n, "taud": n,
                         "lam": m, "lamd": m, "x1": r, "x1d": r, "phi": m,
                         "p": nominal.task_dim, "pdot": nominal.task_dim, "s_tilde": 2 * r,
                         "theta_norm": 1, "det_j": 1, "q_dem": nominal.nq,
                         **({"Xi": n * nth} if nth else {})})
        x1i = list(con.x1_index)
        n_u = nominal.n_u
        plant.accel(plant.t, plant.q, plant.v, np.zeros(n))  # lambda at t = 0, zero torque
        plant_J = getattr(plant, "task_jacobian", None)
        # base-rooted task coordinates: p from the pose as the Python loop (sim.loop.run)
        to_task = nominal.task_from_pose if nominal.base_rooted else None
        if to_task is not None:
            plant_J = None
        D = log.data
        Dt, Dq, Dv, Dtau, Dtaud, Dlam, Dlamd, Dx1d, Dphi, Dp, Dpdot, Ds, Dtheta, Dqdem = (
            D[name] for name in ("t", "q", "v", "tau", "taud", "lam", "lamd", "x1d", "phi",
                                 "p", "pdot", "s_tilde", "theta_norm", "q_dem"))
        DXi, Ddet = D.get("Xi"), D["det_j"]
        sl = cc.layout.slices()
        y = cc.y
        ys, yx1d, ylamd, yth, yXi = (y[sl[k]] for k in ("s_tilde", "x1d", "lamd",
                                                         "theta_norm", "Xi"))
        i_ratio, i_det = sl["ratio_nominal"].start, sl["det_nominal"].start
        tol = nominal.singular_tol
        # MuJoCo's steps of one period and the disturbance at their midpoints
        h = plant.settings.timestep
        n_sub = plant._n_sub(dt)
        taud_fn = None
        if n_sub > 1 and sc.disturbance.kind != "none":
            f = _midpoint_disturbance(setup, n_sub, h)
            amp = np.asarray(sc.disturbance.amplitude, dtype=float)
            t_in, taud_out = np.zeros(1), np.zeros((n_sub, n))
            tbuf, taud_fn = f.buffer()
            num = np.asarray(disturbance_numbers(setup), dtype=float)
            for i, a in enumerate((t_in, amp, num)):
                tbuf.set_arg(i, a.data)
            tbuf.set_res(0, taud_out.reshape(-1).data)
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
                else:
                    meas = Measurement.trusted(out.t, out.q_dem, out.qdot_m, out.p, out.pdot,
                                               out.lam)
                if k == 0:
                    ctrl.reset(meas, ref)
                    cc.reset()
                tau = cc.step(meas.t, meas.q, meas.qdot_m, meas.p, meas.pdot, meas.lam)
                ratio_nom = float(y[i_ratio])
                # the controller's own stops (control.controller), before the sample is logged
                if not (math.isfinite(ratio_nom) and ratio_nom >= tol):
                    raise SingularConfigurationError(meas.q, float(y[i_det]), ratio_nom, tol)
                if not math.isfinite(sum(tau.tolist())):
                    raise ControllerError(f"non-finite torque {tau}")
                tau = tau.copy()
                if sensors is not None:
                    tau = sensors.saturate(tau)
                Dt[k, 0] = out.t
                Dq[k] = plant.q
                Dv[k] = plant.v
                Dtau[k] = tau
                Dtaud[k] = plant.disturbance_at(out.t)
                Dlam[k] = out.lam
                Dlamd[k] = ylamd
                Dx1d[k] = yx1d
                Dphi[k] = out.phi
                Dp[k] = out.p  # x1 = p_a[x1_index] is filled from p after the loop
                Dpdot[k] = out.pdot
                Ds[k] = ys
                Dtheta[k, 0] = yth[0]
                Dqdem[k] = out.q_dem
                if DXi is not None:
                    DXi[k] = yXi
                J = plant_J() if plant_J is not None else \
                    setup.plant_dem.task_jacobian(out.q_dem)
                det, ratio = linalg.hadamard_ratio_fast(J)
                Ddet[k, 0] = det
                log.count = k + 1
                checks.check(out.t, plant.q, tau, out.phi, out.lam, ratio)
                if k == N - 1:
                    break
                if taud_fn is not None:
                    t_in[0] = plant.t
                    taud_fn()
                    plant.step_native(tau, dt, taud_out)
                else:
                    plant.step_native(tau, dt)
                if progress and (k % step_every == 0 or k == N - 2):
                    progress_line(sc.name, k + 1, N, t_wall)
        except KeyboardInterrupt as exc:  # keep what was computed; the caller decides
            status, error = status_of_exception(exc)
        except Exception as exc:  # diverged, contact lost, or any other error: still saved
            status, error = status_of_exception(exc)
        if isinstance(ctrl, ContactController):  # its state where the run ended, as the
            set_controller_state(ctrl, cc.state)  # Python loop leaves it (e.g. mu_hat)
        D["x1"][: log.count] = D["p"][: log.count, n_u + np.array(x1i)]
        measured: dict[str, float] = {}
        if status == "ok":
            status, error = classify_log(setup, log.trimmed(), measured=measured)
        wall = time.perf_counter() - t_wall
        if progress:
            print("", file=sys.stderr)
        res = RunResult(setup, log, status, error, wall,
                        measures=(log.count, measured) if measured else None)
        res.backend = "compiled-c" if self.codegen else "compiled"
        return res
