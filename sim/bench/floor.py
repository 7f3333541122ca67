"""The ``floor`` section: the raw Pinocchio calls one period of ``paper_disturbed`` needs (4
Runge-Kutta stages and the sampling instant of the plant, the controller's Jacobian), timed
alone."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from pin_dem.sim.bench.timing import time_us
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def bench_floor(repeat: int, budget: float) -> dict[str, float]:
    """The raw Pinocchio calls of one paper_disturbed period (see module doc) [us]."""
    setup = build(load_scenario("paper_disturbed"))
    plant, nominal = setup.plant, setup.nominal
    m, d, ee = plant.model, plant.data, plant.ee
    q, v = plant.q.copy(), plant.v + 0.1
    tau_full = np.zeros(plant.rigid.nv)
    A, gamma = np.ones((1, plant.rigid.nv)), np.zeros(1)
    vm, vd, vee = nominal._vmodel, nominal._vdata, nominal._vee

    def stage() -> None:
        pin.computeAllTerms(m, d, q, v)
        pin.updateFramePlacement(m, d, ee)
        pin.getFrameJacobian(m, d, ee, _LWA)
        pin.getFrameClassicalAcceleration(m, d, ee, _LWA)

    def kkt() -> None:
        pin.forwardDynamics(m, d, tau_full, A, gamma, 0.0)

    def controller() -> None:
        pin.computeJointJacobians(vm, vd, q)
        pin.updateFramePlacement(vm, vd, vee)
        pin.getFrameJacobian(vm, vd, vee, _LWA)

    stage_us, kkt_us = time_us(stage, repeat, budget), time_us(kkt, repeat, budget)
    ctrl_us = time_us(controller, repeat, budget)
    plant_us = 4 * stage_us + 5 * kkt_us  # the sampling stage is the next period's first
    return {"plant_stage_us": stage_us, "kkt_solve_us": kkt_us, "controller_us": ctrl_us,
            "plant_us": plant_us, "period_us": plant_us + ctrl_us}



def table(f: dict[str, float]) -> str:
    """The console line of :func:`bench_floor`."""
    return (f"floor (raw Pinocchio calls of one paper_disturbed period): {f['period_us']:.1f} "
            f"us (plant {f['plant_us']:.1f}, controller {f['controller_us']:.1f})")
