"""The ``[tolerances]`` of a scenario: what a finished run must meet to be ``ok``.

A run that reaches its end is ``ok`` when every measure below is within its tolerance, else
``degraded`` with a reason naming each tolerance exceeded, the measured value and the limit
(:func:`sim.evaluation.outcome.classify_finished`; the measures:
:func:`sim.evaluation.outcome.outcome_measures`).
The defaults and why a reviewer would accept them: ``docs/explanation/verdicts.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pin_dem.errors import ScenarioError


@dataclass(frozen=True)
class TolerancesConfig:
    """What a finished run must meet to be ``ok`` (otherwise ``degraded``, with the reason).

    Tracking: the RMS error along the constraint over the run (``rms_tracking_m``, 5 mm: 5 %
    of the paper's 0.1 m travel) and, over the last ``final_window`` seconds of the hold (the
    run after the reference stops moving: ``reference.t_f`` and the lambda^d ramp; a run that
    ends before that has no final window), its largest size (``final_tracking``, 1 mm: the
    task must have arrived) and its growth (slope of a least-squares line through ``|e|``,
    ``final_tracking_trend``, 1 mm/s: it must not be leaving).

    Force: the multiplier error ``|lambda - lambda^d|`` may reach the run's allowance
    ``A = max(force_floor, force_relative max_t |lambda^d|)`` over the run, ``final_force A``
    over the final window, where its slope may be at most ``final_force_trend``.
    ``force_relative`` 0.5 (a pressing task whose force error reaches half its command has not
    held its force), ``force_floor`` 0.03 multiplier units (0.042 N on the paper's line; the
    paper's own lambda^d = 0 runs reach 0.022, at 2.5 s of the nominal case), ``final_force`` 0.2
    (at the end the error must have settled to a fifth of the allowance).

    Base attitude: the spacecraft's rotation from its start, at most ``base_attitude``
    0.5 rad (29 degrees; no controller here steers the base: a turn beyond that is no longer a
    small reorientation for the attitude control to undo after the task).

    Contact (one-sided contacts only: ``contact.unilateral = true`` or the MuJoCo plant;
    a bilateral guide never separates): after the first sample in contact (lambda > 0), the
    samples out of contact (lambda <= 0: the surface would let go, or MuJoCo's normal force is
    zero) may add up to ``separation_time`` (0.01 s) in at most ``separations`` (0) separate
    intervals.

    Torque: the largest joint torque ``max_torque_nm`` (1 N m; the paper's runs peak below
    0.01 N m).
    """

    rms_tracking_m: float = 5e-3  # [m] RMS arc-length tracking error over the run
    force_relative: float = 0.5  # max |lambda - lambda^d| / max |lambda^d| over the run
    force_floor: float = 0.03  # [multiplier units] force error always allowed (lambda_d = 0 too)
    base_attitude: float = 0.5  # [rad] largest rotation of the base from its start
    separations: int = 0  # [count] separations after the first touch (one-sided contacts)
    separation_time: float = 0.01  # [s] total time out of contact after the first touch
    final_window: float = 1.0  # [s] the end of the run judged on its own, after the reference stops
    final_tracking: float = 1e-3  # [m] largest tracking error over the final window
    final_tracking_trend: float = 1e-3  # [m/s] slope of the tracking error's size, final window
    final_force: float = 0.2  # largest force error in the final window / the run's allowance
    final_force_trend: float = 5e-3  # [multiplier units/s] slope of the force error, final window
    max_torque_nm: float = 1.0  # [N m] max |tau_i|

    #: keys of older scenario files and what replaces them
    REPLACED = {
        "max_force_error": (
            "replaced by tolerances.force_floor (the absolute force error always allowed, "
            "multiplier units) and tolerances.force_relative (the fraction of max |lambda_d| "
            "allowed above it); the old absolute limit X is `force_floor = X` with "
            "`force_relative = 0`"),
    }

    def __post_init__(self) -> None:
        self.validate("tolerances")

    def validate(self, key: str) -> None:
        for name in ("rms_tracking_m", "force_floor", "base_attitude", "final_window",
                     "final_tracking", "final_tracking_trend", "final_force",
                     "final_force_trend", "max_torque_nm"):
            value = getattr(self, name)
            if not value > 0 or not math.isfinite(value):
                raise ScenarioError(f"{key}.{name}", f"must be positive, got {value!r}")
        for name in ("force_relative", "separation_time"):
            value = getattr(self, name)
            if not value >= 0 or not math.isfinite(value):
                raise ScenarioError(f"{key}.{name}", f"must be >= 0, got {value!r}")
        if isinstance(self.separations, bool) or not isinstance(self.separations, int) \
                or self.separations < 0:
            raise ScenarioError(f"{key}.separations", f"must be a whole number >= 0, got "
                                f"{self.separations!r}")

    def force_allowed(self, lambda_d_max: float, final: bool = False) -> float:
        """The largest force error allowed [multiplier units]: over the run, or over the final
        window (``final=True``), for a reference whose largest size is ``lambda_d_max``."""
        A = max(self.force_floor, self.force_relative * abs(lambda_d_max))
        return self.final_force * A if final else A
