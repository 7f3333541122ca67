"""The ``[montecarlo]`` section of a scenario: the distributions a Monte Carlo campaign draws
from (``pin-dem montecarlo``, :mod:`pin_dem.sim.campaign`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from pin_dem.errors import ScenarioError
from pin_dem.sim.setup.validate import positive

_Range = tuple[float, ...]


@dataclass(frozen=True)
class MonteCarloConfig:
    """Distributions of a Monte Carlo campaign (``pin-dem montecarlo``).

    Every entry is a uniform range ``[low, high]`` (``low == high`` fixes the value). The
    defaults sit around the paper's section 4 delta = [0.7 m, 1.2 I, 1.1 W, 0.8 l_c] and its
    disturbance. One trial draws, in this order: a mass, inertia, length and centre-of-mass
    factor per link of the DEM chain (absolute factors: they replace the scenario's
    ``[uncertainty]``), a factor on ``disturbance.amplitude``, the disturbance frequency and
    phase, an offset of every ``initial.q`` entry, the surface tilt and offset, the sensor
    noise standard deviations on q, qdot and lambda, the seed of the run; then (keys added
    later, drawn after the others so that the earlier draws stay as they were) a factor on the
    travel ``reference.distance``, whether the trial travels the other way (probability
    ``reverse``), and the MuJoCo plant's friction coefficient (``friction``, a range; empty
    keeps ``plant.mujoco.friction``).
    """

    mass: _Range = (0.6, 0.8)  # per-link mass factor (paper 0.7)
    inertia: _Range = (1.1, 1.3)  # per-link inertia factor (paper 1.2)
    length: _Range = (1.05, 1.15)  # per-link length factor (paper 1.1)
    com: _Range = (0.7, 0.9)  # per-link centre-of-mass factor (paper 0.8)
    disturbance_amplitude: _Range = (0.5, 1.5)  # factor on disturbance.amplitude
    disturbance_frequency: _Range = (0.5, 2.0)  # [Hz] disturbance frequency (paper 1)
    disturbance_phase: _Range = (0.0, 2.0 * math.pi)  # [rad] disturbance phase (paper 0)
    start_q: _Range = (-0.05, 0.05)  # [rad] offset added to each initial.q entry
    surface_tilt: _Range = (-0.02, 0.02)  # [rad] real surface vs the controller's
    surface_offset: _Range = (-0.002, 0.002)  # [m] real surface vs the controller's
    noise_q: _Range = (0.0, 1e-4)  # [rad] standard deviation
    noise_qdot: _Range = (0.0, 1e-3)  # [rad/s] standard deviation
    noise_lambda: _Range = (0.0, 1e-3)  # [N] standard deviation
    travel: _Range = (1.0, 1.0)  # factor on the magnitude of reference.distance
    reverse: float = 0.0  # probability that a trial travels the other way (distance negated)
    friction: _Range = ()  # MuJoCo plant's Coulomb coefficient; empty: plant.mujoco.friction

    def validate(self, key: str) -> None:
        if not 0.0 <= self.reverse <= 1.0:
            raise ScenarioError(f"{key}.reverse", f"a probability in [0, 1], got {self.reverse!r}")
        for f in dataclasses.fields(self):
            lo_hi = getattr(self, f.name)
            k = f"{key}.{f.name}"
            if f.name == "reverse" or (f.name == "friction" and not lo_hi):
                continue
            if len(lo_hi) != 2:
                raise ScenarioError(k, f"needs [low, high], got {list(lo_hi)}")
            if lo_hi[0] > lo_hi[1]:
                raise ScenarioError(k, f"low {lo_hi[0]!r} above high {lo_hi[1]!r}")
            if f.name in ("mass", "inertia", "length", "com", "disturbance_amplitude", "travel"):
                positive(f"{k}[0]", lo_hi[0])
            if f.name.startswith("noise_") or f.name in ("disturbance_frequency", "friction"):
                if lo_hi[0] < 0:
                    raise ScenarioError(k, "must be >= 0")
