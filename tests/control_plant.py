"""The constrained plant the ``control`` tests drive: ``sim``'s DEM plant (one plant
implementation per kind; tests may use ``sim``, the ``control`` library does not), behind the
small interface those tests were written for, and a bare closed loop that logs what they
check."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem import DEMModel, chain_from_urdf
from pin_dem.control import Measurement
from pin_dem.errors import SimulationDiverged
from pin_dem.examples import repo_urdf_dir
from pin_dem.sim.plants import DEMPlant
from pin_dem.sim.setup.scenario import UncertaintyConfig
from pin_dem.sim.setup.uncertainty import perturb_dem

Array = NDArray[np.float64]


class KKTPlant:
    """:class:`sim.plants.DEMPlant` (KKT + Baumgarte, RK4, torque held) on ``model``."""

    def __init__(self, model: DEMModel, constraint: Any, q: ArrayLike, v: ArrayLike,
                 alpha: float = 50.0, tau_d: Callable[[float], ArrayLike] | None = None
                 ) -> None:
        self.model, self.constraint = model, constraint
        dist = None if tau_d is None else (lambda t: np.asarray(tau_d(t), dtype=float))
        self.plant = DEMPlant(model, constraint, alpha, dist)
        self.plant.reset(np.asarray(q, dtype=float), np.asarray(v, dtype=float))
        self.plant.accel_reference(0.0, self.plant.q, self.plant.v, np.zeros(model.n_active))

    @property
    def q(self) -> Array:
        return self.plant.q

    @property
    def v(self) -> Array:
        return self.plant.v

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def lam(self) -> Array:
        return self.plant.lam

    def accel(self, t: float, q: Array, v: Array, tau: Array) -> tuple[Array, Array, Any]:
        """(qddot, lambda, task dynamics at (q, v)) of the plant's KKT system."""
        a = self.plant.accel_reference(t, q, v, np.asarray(tau, dtype=float))
        return a, self.plant.lam.copy(), self.model.task_dynamics(q, v)

    def step(self, tau: ArrayLike, dt: float) -> None:
        """Advance by dt [s] with tau [N m] held; a blow-up raises SimulationDiverged."""
        q0, v0 = self.plant.q, self.plant.v
        self.plant.step(np.asarray(tau, dtype=float), dt)
        q, v = self.plant.q, self.plant.v
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.abs(v).max() < 1e3):
            raise SimulationDiverged(self.t, "joint rates blew up", np.concatenate([q0, v0]))

    def measure(self) -> Measurement:
        """q, qdot_m, p, pdot (camera), lambda (force sensor)."""
        out = self.plant.output()
        return Measurement(t=out.t, q=out.q_dem, qdot_m=out.qdot_m, p=out.p, pdot=out.pdot,
                           lam=out.lam)


def perturbed_uarm(mass: float = 0.7, inertia: float = 1.2, length: float = 1.1,
                   com: float = 0.8) -> DEMModel:
    """The UARM DEM with the section-4 multiplicative uncertainties (sim's perturb_dem)."""
    chain = chain_from_urdf(repo_urdf_dir() / "uarm_dem.urdf")
    return DEMModel(perturb_dem(chain, UncertaintyConfig(mass, inertia, length, com)))


@dataclass(frozen=True)
class RunLog:
    """Row k = sample k, taken before tau_k is applied: t [s], s_tilde (N, 2r), tau (N, n)
    [N m], lam, lam_d (N, m), phi (N, m) [m], theta_norm (N,), x1, x1d (N, r) [m]."""

    t: Array
    s_tilde: Array
    tau: Array
    lam: Array
    lam_d: Array
    phi: Array
    theta_norm: Array
    x1: Array
    x1d: Array

    @property
    def rms_tracking_error(self) -> float:
        """RMS of s~1 = x1 - x1^d [m]."""
        r = self.x1.shape[1]
        return float(np.sqrt(np.mean(np.sum(self.s_tilde[:, :r] ** 2, axis=1))))

    @property
    def max_tracking_error(self) -> float:
        """Max |s~1| [m]."""
        r = self.x1.shape[1]
        return float(np.abs(self.s_tilde[:, :r]).max())

    @property
    def rms_force_error(self) -> float:
        """RMS of lambda - lambda^d (multiplier units)."""
        return float(np.sqrt(np.mean(np.sum((self.lam - self.lam_d) ** 2, axis=1))))


def simulate(plant: KKTPlant, controller: Any, ref: Any, T: float, dt: float = 1e-3) -> RunLog:
    """Sample, control, hold, integrate, for T [s] at the controller period dt [s]."""
    N = int(round(T / dt))
    meas = plant.measure()
    controller.reset(meas)
    r = plant.constraint.r
    logs: dict[str, list[Array]] = {k: [] for k in RunLog.__dataclass_fields__}
    lam_d = np.empty(plant.constraint.m)
    x1d, tmp = np.empty(r), np.empty(r)
    nu = plant.model.n_u
    for _ in range(N + 1):
        tau = controller.step(meas, ref)
        ref.fill(meas.t, x1d, tmp, tmp.copy(), lam_d)
        logs["t"].append(np.array(meas.t))
        logs["s_tilde"].append(np.array(controller.s_tilde))
        logs["tau"].append(np.array(tau))
        logs["lam"].append(meas.lam.copy())
        logs["lam_d"].append(lam_d.copy())
        logs["phi"].append(plant.constraint.phi(meas.p[nu:]))
        logs["theta_norm"].append(np.array(np.linalg.norm(controller.Theta)))
        logs["x1"].append(meas.p[nu:][list(plant.constraint.x1_index)])
        logs["x1d"].append(x1d.copy())
        if len(logs["t"]) > N:
            break
        plant.step(tau, dt)
        meas = plant.measure()
    return RunLog(**{k: np.array(v) for k, v in logs.items()})
