"""A run's logs and result, shared by every loop (the Python loop in :mod:`sim.loop.run`, the
compiled one in :mod:`sim.loop.compiled`): the backends sit below the dispatcher
(:func:`sim.loop.run.simulate`) and both write into these."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pin_dem.errors import ContactLost, SimulationDiverged
from pin_dem.sim.setup.build import Setup
from pin_dem.sim.setup.scenario import Scenario

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SampleChecks:
    """The checks a closed loop runs on each logged sample before the next period (the Python
    loop of :mod:`sim.loop.run`, the MuJoCo loop of :mod:`sim.loop.compiled.mujoco_loop`; the
    compiled period's logs go through :mod:`sim.loop.compiled.checks`): a non-finite state or
    torque, constraint drift beyond ``max_phi`` [m], a one-sided contact that would pull
    harder than ``pull_tolerance`` [N] (Assumption 3), a task Jacobian whose Hadamard ratio is
    below ``min_ratio``."""

    max_phi: float
    min_ratio: float
    unilateral: bool
    pull_tolerance: float

    @classmethod
    def of(cls, sc: Scenario) -> SampleChecks:
        return cls(sc.sim.max_constraint_violation, sc.sim.min_hadamard,
                   sc.contact.unilateral, sc.contact.pull_tolerance)

    def check(self, t: float, q: Array, tau: Array, phi: Array, lam: Array, ratio: float,
              finite: bool | None = None) -> None:
        """Raise the failure of the sample at ``t`` [s] (``finite``: whether the state ``q``
        and the torque ``tau`` are finite, when the caller knows; one float sum otherwise,
        through which NaN and inf propagate)."""
        if not (math.isfinite(sum(q.tolist()) + sum(tau.tolist())) if finite is None
                else finite):
            raise SimulationDiverged(t, "non-finite state or torque", q)
        phi_max = max(map(abs, phi.tolist()))
        if phi_max > self.max_phi:
            raise SimulationDiverged(t, f"constraint drift |phi| = {phi_max:.3e} m beyond "
                                     f"{self.max_phi:g} m", q)
        if self.unilateral and min(lam.tolist()) < -self.pull_tolerance:  # Assumption 3
            raise ContactLost(t, f"the surface would pull: lambda = "
                              f"{np.array2string(lam, precision=4)} < "
                              f"-{self.pull_tolerance:g}", lam)
        if ratio < self.min_ratio:
            raise SimulationDiverged(t, f"task Jacobian near singular (Hadamard ratio "
                                     f"{ratio:.2e})", q)


@dataclass
class RunLog:
    """Preallocated per-sample logs (one row per controller sample)."""

    n_samples: int
    sizes: dict[str, int]
    data: dict[str, Array] = field(default_factory=dict)
    count: int = 0

    def __post_init__(self) -> None:
        for name, size in self.sizes.items():
            if name not in self.data:  # a caller may hand in views of its own buffer
                self.data[name] = np.full((self.n_samples, size), np.nan)

    def row(self, k: int) -> dict[str, Array]:
        """Views into row k of every log (write into them)."""
        return {name: arr[k] for name, arr in self.data.items()}

    def trimmed(self) -> dict[str, Array]:
        """The logs up to the last completed sample."""
        return {name: arr[: self.count] for name, arr in self.data.items()}

    def columns(self) -> list[tuple[str, str, int]]:
        """(CSV column name, log name, index) in CSV order."""
        prefix = {"q": "q", "v": "v", "tau": "tau", "taud": "taud", "lam": "lam",
                  "lamd": "lamd", "x1": "x1_", "x1d": "x1d_", "phi": "phi", "p": "p",
                  "pdot": "pdot", "s_tilde": "s", "theta_norm": "theta_norm",
                  "det_j": "det_j", "q_dem": "qdem", "Xi": "xi"}
        cols = [("t", "t", 0)]
        for name, size in self.sizes.items():
            if name == "t":
                continue
            pre = prefix.get(name, name)
            if size == 1 and name in ("theta_norm", "det_j"):
                cols.append((pre, name, 0))
            else:
                cols.extend((f"{pre}{i}", name, i) for i in range(size))
        return cols


@dataclass
class RunResult:
    """A finished (or stopped) run.

    Attributes:
        status: one of :data:`sim.evaluation.outcome.STATUSES` (ok, degraded, contact_lost,
            diverged,
            interrupted, failed).
        reason: ``None`` for ``ok``, else one line saying why (the tolerance exceeded, the
            exception's message).
    """

    setup: Setup
    log: RunLog
    status: str
    reason: str | None
    wall_time: float  # [s]
    #: the loop that ran (``python``, ``reference``, ``compiled``, ``compiled-c``), the one
    #: asked for (``auto`` by default) and why they differ ("" when they do not)
    backend: str = "python"
    backend_requested: str = "python"
    backend_note: str = ""
    #: (samples, :func:`sim.evaluation.outcome.measures_of` of them) when the verdict
    #: judged them (a finished run), for the metrics (not computed twice: with its
    #: per-sample arrays, the tracking error along the constraint and the force error, a
    #: :class:`~sim.evaluation.outcome.Measures`). They describe the log as the run left it:
    #: code that writes into ``log.data`` afterwards sets this to None
    measures: tuple[int, dict[str, float]] | None = field(default=None, repr=False)

    @property
    def scenario(self) -> Scenario:
        return self.setup.scenario

    @property
    def error(self) -> str | None:
        """Alias of :attr:`reason` (older name)."""
        return self.reason


def progress_line(name: str, k: int, n: int, t0: float) -> None:
    """One carriage-returned progress line of a run on stderr (fraction done, ETA)."""
    frac = (k + 1) / n
    eta = (time.perf_counter() - t0) * (1 - frac) / max(frac, 1e-9)
    print(f"\r  {name}: {frac * 100:5.1f}%  (eta {eta:5.1f} s)", end="", file=sys.stderr,
          flush=True)
