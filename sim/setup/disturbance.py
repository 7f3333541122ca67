"""Joint disturbance tau_d of eq. (1), the paper's section 4 form."""

from __future__ import annotations

import math

import numpy as np

from pin_dem.errors import ScenarioError
from pin_dem.sim.plants.base import Disturbance, no_disturbance
from pin_dem.sim.setup.scenario import DisturbanceConfig


def make_disturbance(cfg: DisturbanceConfig, n: int) -> Disturbance:
    """tau_d(t) = a e^{-decay s} sin(2 pi f s + phase) for t >= t_on, with s = t ("absolute",
    the paper as written, phase 0: tau_d = [0.02 e^{-2t} sin(2 pi t), 0.01 e^{-2t}
    sin(2 pi t)] switched on at t = 1 s) or s = t - t_on ("onset"). Zero before t_on.
    Units: [N m]."""
    if cfg.kind == "none":
        return no_disturbance(n)
    amp = np.asarray(cfg.amplitude, dtype=float)
    if amp.shape != (n,):
        raise ScenarioError("disturbance.amplitude", f"needs {n} entries, got {amp.size}")
    zero = np.zeros(n)
    t_on, decay, omega, phase = cfg.t_on, cfg.decay, 2.0 * np.pi * cfg.frequency, cfg.phase
    shift = t_on if cfg.time_origin == "onset" else 0.0

    def tau_d(t: float) -> np.ndarray:
        if t < t_on:
            return zero
        s = t - shift
        return amp * (math.exp(-decay * s) * math.sin(omega * s + phase))  # scalar math

    return tau_d
