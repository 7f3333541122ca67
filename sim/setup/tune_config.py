"""The ``[tune]`` table of a scenario: which gains ``pin-dem tune`` searches, over which ranges,
on how many campaign draws, and the cost it minimises (see :mod:`.objective`).

Imports nothing but the error root: :mod:`sim.setup.scenario` holds a :class:`TuneConfig`.

gamma and the weighting (Q, R) of the H-infinity design enter the paper's law only through p
and k0 (eq. 19): for every gamma > 0 and every (p, k0) the reverse design
(:func:`control.gains.weights_from_gains`) gives a valid (Q, R), and gamma itself is the level
the gains certify in criterion (21), not a term of the torque. A search over gamma at fixed
(p, k0) would evaluate the same closed loop again and again, so the searched gains are p and
k0 (plus k_lambda and Z^-1); the report gives the (Q, R) of the tuned (p, k0) at the
scenario's gamma.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from pin_dem.errors import ScenarioError

_Range = tuple[float, ...]

#: every tunable gain -> (its path in the scenario, its default range)
GAINS: dict[str, tuple[tuple[str, ...], tuple[float, float]]] = {
    "p": (("controller", "p"), (0.3, 10.0)),
    "k0": (("controller", "k0"), (5.0, 500.0)),
    "k_lambda": (("controller", "k_lambda"), (0.0, 3.0)),
    "Z_inv": (("controller", "Z_inv"), (0.05, 20.0)),
    "k_i": (("controller", "contact", "k_i"), (2.0, 200.0)),
    "k_n": (("controller", "contact", "k_n"), (10.0, 1000.0)),
    "d_n": (("controller", "contact", "d_n"), (1.0, 100.0)),
    "lambda_min": (("controller", "contact", "lambda_min"), (0.0, 0.01)),
    "gamma_mu": (("controller", "contact", "gamma_mu"), (1e3, 1e5)),
}
#: the gains each controller kind can be tuned on, and the ones tuned by default
KIND_GAINS: dict[str, tuple[str, ...]] = {
    "adaptive_hinf": ("p", "k0", "k_lambda", "Z_inv"),
    "contact": ("p", "k0", "k_lambda", "Z_inv", "k_i", "k_n", "d_n", "lambda_min",
                "gamma_mu"),
}
DEFAULT_GAINS: dict[str, tuple[str, ...]] = {
    "adaptive_hinf": ("p", "k0", "k_lambda", "Z_inv"),
    "contact": ("p", "k0", "k_lambda", "k_i", "k_n", "d_n"),
}
SAMPLERS = ("tpe", "cmaes")
OBJECTIVES = ("cvar", "mean")
#: the most draws per candidate and held-out draws
MAX_DRAWS = 10_000


@dataclass(frozen=True)
class TuneRanges:
    """Search range ``[low, high]`` of each gain (empty: the default range). A range whose low
    is positive and whose high is at least ten times the low is searched on a log scale."""

    p: _Range = ()  # [1/s] error filter, eq. (9); default [0.3, 10]
    k0: _Range = ()  # position gain, eq. (19); default [5, 500]
    k_lambda: _Range = ()  # force gain, eq. (20); default [0, 3]
    Z_inv: _Range = ()  # adaptation rate Z^-1, eq. (22); default [0.05, 20]
    k_i: _Range = ()  # [1/s] contact: force integral gain; default [2, 200]
    k_n: _Range = ()  # contact: extra push off the surface; default [10, 1000]
    d_n: _Range = ()  # contact: damping of the normal motion; default [1, 100]
    lambda_min: _Range = ()  # [multiplier units] contact: push floor; default [0, 0.01]
    gamma_mu: _Range = ()  # contact: friction adaptation rate; default [1e3, 1e5]

    def validate(self, key: str) -> None:
        for f in dataclasses.fields(self):
            lo_hi = getattr(self, f.name)
            if not lo_hi:
                continue
            k = f"{key}.{f.name}"
            if len(lo_hi) != 2:
                raise ScenarioError(k, f"needs [low, high], got {list(lo_hi)}")
            if not lo_hi[0] < lo_hi[1]:
                raise ScenarioError(k, f"low {lo_hi[0]!r} must be below high {lo_hi[1]!r} "
                                    "(to fix a gain, set it in [controller] and leave it out "
                                    "of tune.gains)")
            if lo_hi[0] < 0:
                raise ScenarioError(k, f"gains are >= 0, got low {lo_hi[0]!r}")
            if f.name in ("p", "k0", "Z_inv") and lo_hi[0] <= 0:
                raise ScenarioError(k, f"{f.name} must be positive, got low {lo_hi[0]!r}")

    def range_of(self, gain: str) -> tuple[float, float]:
        """The searched range of ``gain`` (its own or the default)."""
        lo_hi = getattr(self, gain) or GAINS[gain][1]
        return float(lo_hi[0]), float(lo_hi[1])


def log_scale(lo: float, hi: float) -> bool:
    """Whether a range is searched on a log scale (low > 0 and high >= 10 low)."""
    return lo > 0 and hi >= 10 * lo


@dataclass(frozen=True)
class TuneConfig:
    """Controller tuning (``pin-dem tune``): each candidate runs on ``draws`` draws of the
    ``[montecarlo]`` table (trials 0..draws-1 of a campaign seeded ``seed``, the same for
    every candidate); the tuned gains and the scenario's own are then compared on
    ``holdout`` draws of a campaign seeded ``holdout_seed``. The cost of a run and its
    aggregation: :mod:`sim.tune.objective`."""

    gains: tuple[str, ...] = ()  # gains searched (empty: the controller kind's default set)
    draws: int = 8  # campaign draws per candidate (the same draws for every candidate)
    seed: int = 0  # campaign seed of the tuning draws
    holdout: int = 64  # held-out draws of the final comparison (0: none)
    holdout_seed: int = 1  # campaign seed of the held-out draws (not the tuning seed)
    sampler: str = "tpe"  # tpe or cmaes (Optuna's samplers)
    objective: str = "cvar"  # aggregation over the draws: cvar (mean of the worst) or mean
    cvar_alpha: float = 0.25  # fraction of the worst draws averaged by cvar, in (0, 1]
    w_tracking: float = 1.0  # weight of rms tracking error / tolerances.rms_tracking_m
    w_force: float = 1.0  # weight of rms force error / the run's force allowance
    w_torque: float = 1.0  # weight of max torque / tolerances.max_torque_nm
    penalty: float = 10.0  # cost added for a run that is not ok (and cap of each term)
    ranges: TuneRanges = field(default_factory=TuneRanges)

    def validate(self, key: str) -> None:
        for g in self.gains:
            if g not in GAINS:
                raise ScenarioError(f"{key}.gains", f"unknown gain {g!r} (choose from "
                                    f"{', '.join(GAINS)})")
        if len(set(self.gains)) != len(self.gains):
            raise ScenarioError(f"{key}.gains", "a gain is listed twice")
        if not 1 <= self.draws <= MAX_DRAWS:
            raise ScenarioError(f"{key}.draws", f"must be in [1, {MAX_DRAWS}], got "
                                f"{self.draws}")
        if not 0 <= self.holdout <= MAX_DRAWS:
            raise ScenarioError(f"{key}.holdout", f"must be in [0, {MAX_DRAWS}], got "
                                f"{self.holdout}")
        for name in ("seed", "holdout_seed"):
            if getattr(self, name) < 0:
                raise ScenarioError(f"{key}.{name}", "must be >= 0")
        if self.holdout_seed == self.seed:
            raise ScenarioError(f"{key}.holdout_seed", f"must differ from {key}.seed = "
                                f"{self.seed} (held-out draws are not tuning draws)")
        if self.sampler not in SAMPLERS:
            raise ScenarioError(f"{key}.sampler", f"must be one of {SAMPLERS}, got "
                                f"{self.sampler!r}")
        if self.objective not in OBJECTIVES:
            raise ScenarioError(f"{key}.objective", f"must be one of {OBJECTIVES}, got "
                                f"{self.objective!r}")
        if not 0 < self.cvar_alpha <= 1:
            raise ScenarioError(f"{key}.cvar_alpha", f"must be in (0, 1], got "
                                f"{self.cvar_alpha!r}")
        for name in ("w_tracking", "w_force", "w_torque", "penalty"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ScenarioError(f"{key}.{name}", f"must be >= 0, got {value!r}")
        if not self.penalty > 0:
            raise ScenarioError(f"{key}.penalty", "must be positive")

    def gains_for(self, kind: str) -> tuple[str, ...]:
        """The gains searched for a controller of ``kind`` (ScenarioError if it has none or
        a listed gain is not one of its)."""
        if kind not in KIND_GAINS:
            raise ScenarioError("controller.kind", f"pin-dem tune tunes "
                                f"{' or '.join(KIND_GAINS)} controllers, got {kind!r}")
        gains = self.gains or DEFAULT_GAINS[kind]
        for g in gains:
            if g not in KIND_GAINS[kind]:
                raise ScenarioError("tune.gains", f"{g!r} is not a gain of the {kind!r} "
                                    f"controller (its gains: {', '.join(KIND_GAINS[kind])})")
        return tuple(gains)
