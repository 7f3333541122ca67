"""The checks of :func:`sim.loop.run.simulate` on a compiled chunk's log rows: the first
failing sample found exactly (every sample of the chunk is logged), with the Python loop's
message and order."""

from __future__ import annotations

import math

import numpy as np

from pin_dem.errors import (
    ContactLost,
    ControllerError,
    SimulationDiverged,
    SingularConfigurationError,
)
from pin_dem.sim.evaluation.outcome import status_of_exception
from pin_dem.sim.setup.build import Setup
from pin_dem.sim.setup.scenario import Scenario


def first_failure(Y: np.ndarray, sl: dict[str, slice], sc: Scenario,
                   setup: Setup) -> tuple[int, str] | None:
    """(number of samples to keep, error) at the first failing sample of a chunk, or None.

    As :func:`sim.loop.run.simulate`: a singular nominal Jacobian or a non-finite torque stops the
    controller before the sample is logged; non-finite state, drift and a near-singular plant
    Jacobian stop after it is logged, and so does a one-sided contact that would pull
    (``[contact] unilateral``: lambda below ``-pull_tolerance``, :class:`ContactLost`), in
    the Python loop's order (non-finite, drift, pull, singular)."""
    tol = setup.nominal.singular_tol
    pull_tol = -sc.contact.pull_tolerance if sc.contact.unilateral else -math.inf
    # the usual chunk passes every check: one reduction per logged column and check (a row
    # of Y is a strided column of the (samples, ny) buffer; a NaN fails each comparison, so
    # it always takes the exact search below)
    if _all_pass(Y, sl, sc, tol, pull_tol):
        return None
    tau, q, phi, lam = Y[sl["tau"]], Y[sl["q"]], Y[sl["phi"]], Y[sl["lam"]]
    rn, rp = Y[sl["ratio_nominal"]][0], Y[sl["ratio"]][0]
    det_nom = Y[sl["det_nominal"]][0]
    t = Y[sl["t"]][0]
    bad_ctrl = ~(np.isfinite(rn) & (rn >= tol)) | ~np.isfinite(tau).all(axis=0)
    bad_after = (~np.isfinite(q).all(axis=0) | (np.abs(phi).max(axis=0)
                 > sc.sim.max_constraint_violation) | (lam.min(axis=0) < pull_tol)
                 | (rp < sc.sim.min_hadamard))
    i_c = int(np.argmax(bad_ctrl)) if bad_ctrl.any() else Y.shape[1]
    i_a = int(np.argmax(bad_after)) if bad_after.any() else Y.shape[1]
    if i_c >= Y.shape[1] and i_a >= Y.shape[1]:
        return None
    exc: Exception
    if i_c <= i_a:
        k = i_c
        if not (np.isfinite(rn[k]) and rn[k] >= tol):
            # the coordinates the controller measured (the DEM's: on the SM plant they are
            # not the plant's q; sensor noise is not in the log)
            q_meas = Y[sl["q_dem"]][:, k]
            exc = SingularConfigurationError(q_meas, float(det_nom[k]), float(rn[k]), tol)
            if not np.isfinite(q[:, k]).all():  # a NaN state is not a singular one: the
                _, reason = status_of_exception(exc)  # step before it blew up (as
                return k, f"SimulationDiverged: {reason}"  # as sim.evaluation.outcome
        else:
            exc = ControllerError(f"non-finite torque {tau[:, k]}")
        return k, f"{type(exc).__name__}: {exc}"
    k = i_a
    if not np.isfinite(q[:, k]).all():
        why = "non-finite state or torque"
    elif np.abs(phi[:, k]).max() > sc.sim.max_constraint_violation:
        why = (f"constraint drift |phi| = {np.abs(phi[:, k]).max():.3e} m beyond "
               f"{sc.sim.max_constraint_violation:g} m")
    elif lam[:, k].min() < pull_tol:  # Assumption 3 broken (the message of sim.loop.run)
        lost = ContactLost(float(t[k]), f"the surface would pull: lambda = "
                           f"{np.array2string(lam[:, k], precision=4)} < "
                           f"-{sc.contact.pull_tolerance:g}", lam[:, k])
        return k + 1, f"ContactLost: {lost}"
    else:
        why = f"task Jacobian near singular (Hadamard ratio {rp[k]:.2e})"
    exc = SimulationDiverged(float(t[k]), why, q[:, k])
    return k + 1, f"{type(exc).__name__}: {exc}"


def _all_pass(Y: np.ndarray, sl: dict[str, slice], sc: Scenario, tol: float,
              pull_tol: float) -> bool:
    """Whether every sample of ``Y`` passes every check (False on any NaN)."""
    def rows(name: str) -> range:
        return range(sl[name].start, sl[name].stop)

    limit = sc.sim.max_constraint_violation
    return (all(bool(np.isfinite(Y[i]).all()) for i in rows("tau"))
            and all(bool(np.isfinite(Y[i]).all()) for i in rows("q"))
            and all(float(np.abs(Y[i]).max()) <= limit for i in rows("phi"))
            and all(float(Y[i].min()) >= pull_tol for i in rows("lam"))
            and float(Y[sl["ratio_nominal"].start].min()) >= tol
            and float(Y[sl["ratio"].start].min()) >= sc.sim.min_hadamard)
