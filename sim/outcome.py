"""The outcome of a run: one status string and the reason for it.

``RunResult.status`` is one of :data:`STATUSES`:

- ``ok``: finished, within the scenario's ``[tolerances]`` (RMS tracking error along the
  constraint, largest multiplier error, largest torque);
- ``degraded``: finished, but beyond one of those tolerances (``reason`` says which, by how
  much);
- ``contact_lost``: :class:`~pin_dem.errors.ContactLost` (a unilateral contact would have had
  to pull, see ``[contact]``; or a compliant plant separated);
- ``diverged``: :class:`~pin_dem.errors.SimulationDiverged` (non-finite state, constraint
  drift, near-singular J), the reason kept;
- ``interrupted``: Ctrl-C;
- ``failed``: any other error (a pin-dem error or a backend exception).

``RunResult.reason`` is ``None`` for ``ok`` and a one-line text otherwise.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import Constraint
from pin_dem.errors import ContactLost, SimulationDiverged, SingularConfigurationError

from .scenario import TolerancesConfig
from .tracking import along_across

Array = NDArray[np.float64]

STATUSES = ("ok", "degraded", "contact_lost", "diverged", "interrupted", "failed")
#: statuses of a run that reached its end
FINISHED = ("ok", "degraded")


def status_of_exception(exc: BaseException) -> tuple[str, str]:
    """(status, reason) of a run stopped by ``exc``."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", "KeyboardInterrupt"
    if isinstance(exc, ContactLost):
        return "contact_lost", str(exc)
    if isinstance(exc, SimulationDiverged):
        return "diverged", str(exc)
    if isinstance(exc, SingularConfigurationError) and not np.isfinite(exc.q).all():
        # a NaN state is not a singular configuration: the step before it blew up
        return "diverged", (f"simulation diverged: non-finite state q = "
                            f"{np.array2string(exc.q, precision=4)} within a plant step "
                            "(a torque, disturbance or gain too large for the model)")
    return "failed", f"{type(exc).__name__}: {exc}"


def classify_finished(tol: TolerancesConfig, con: Constraint, p_a: Array, x1d: Array,
                      lam: Array, lamd: Array, tau: Array) -> tuple[str, str | None]:
    """``ok`` or ``degraded`` (with the reason) for a run that reached its end.

    Args:
        tol: the scenario's tolerances.
        con: the constraint (the controller's nominal one: the task's geometry).
        p_a: controlled end-effector coordinates per sample (N, n) [m].
        x1d: reference x1^d per sample (N, r) [m].
        lam: multiplier per sample (N, m) (positive: the surface pushes).
        lamd: its reference lambda^d per sample (N, m).
        tau: applied joint torques per sample (N, n) [N m].
    """
    along, _ = along_across(con, p_a, x1d)
    rms = float(np.sqrt(np.nanmean(along**2))) if along.size else 0.0
    f_err = float(np.max(np.abs(lam - lamd))) if lam.size else 0.0
    tau_max = float(np.max(np.abs(tau))) if tau.size else 0.0
    why = []
    if not rms <= tol.rms_tracking_m:
        why.append(f"RMS tracking error {rms:.3e} m > tolerances.rms_tracking_m = "
                   f"{tol.rms_tracking_m:g}")
    if not f_err <= tol.max_force_error:
        why.append(f"max |lambda - lambda_d| {f_err:.3e} > tolerances.max_force_error = "
                   f"{tol.max_force_error:g}")
    if not tau_max <= tol.max_torque_nm:
        why.append(f"max |tau| {tau_max:.3e} N m > tolerances.max_torque_nm = "
                   f"{tol.max_torque_nm:g}")
    return ("degraded", "; ".join(why)) if why else ("ok", None)


def with_outcome(res: Any) -> Any:
    """A run that stopped with a bare ``failed`` / ``ok`` (the compiled loop) given the
    statuses above: a ``SimulationDiverged`` failure becomes ``diverged`` and a
    ``ContactLost`` one ``contact_lost`` (reason kept), a finished run ``ok`` or ``degraded``
    by the scenario's tolerances."""
    for prefix, status in (("SimulationDiverged: ", "diverged"),
                           ("ContactLost: ", "contact_lost")):
        if res.status == "failed" and res.reason and res.reason.startswith(prefix):
            res.status, res.reason = status, res.reason[len(prefix):]
            return res
    if res.status == "ok":
        L = res.log.trimmed()
        n_u = res.setup.nominal.n_u
        res.status, res.reason = classify_finished(
            res.scenario.tolerances, res.setup.constraint, L["p"][:, n_u:], L["x1d"],
            L["lam"], L["lamd"], L["tau"])
    return res
