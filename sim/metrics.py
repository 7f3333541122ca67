"""Scalar metrics of a run (``metrics.json``).

Tracking error is ``x1 - x1^d`` [m] (the coordinate along the constraint; the end-effector's
distance to its reference point is ``|L (x1 - x1^d)|``, a factor sqrt(2) larger on the paper's
line). Force error is the contact-force error ``|J_c^T (lambda - lambda^d)|`` [N] (eq. 5: the
paper's unnormalised ``J_c = [-1 -1]`` makes it sqrt(2) times the multiplier error), and the
constraint violation is the distance to the constraint, ``|phi| / |J_c|`` [m] (first order).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .run import RunResult


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=1)))) if x.size else float("nan")


def _max(x: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(x, axis=1))) if x.size else float("nan")


def _force_and_distance(res: RunResult) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: contact-force error J_c^T (lambda - lambda^d) [N] and distance |phi|/|J_c|."""
    L = res.log.trimmed()
    con, n_u = res.setup.constraint, res.setup.nominal.n_u
    N = L["t"].shape[0]
    force = np.zeros((N, con.n))
    dist = np.zeros(N)
    for k in range(N):
        p_a = L["p"][k, n_u:]
        if not np.all(np.isfinite(p_a)):
            force[k], dist[k] = np.nan, np.nan
            continue
        Jc = con._jacobian(p_a)
        force[k] = Jc.T @ (L["lam"][k] - L["lamd"][k])
        dist[k] = float(np.abs(L["phi"][k]).max()) / float(np.linalg.norm(Jc, 2))
    return force, dist


def compute_metrics(res: RunResult, criterion: dict[str, float | bool | str] | None = None
                    ) -> dict[str, Any]:
    """Metrics of a run; ``criterion`` adds both sides of the H-infinity criterion (21)."""
    L = res.log.trimmed()
    e = L["x1"] - L["x1d"]
    f, dist = _force_and_distance(res)
    t = L["t"][:, 0]
    sim_time = float(t[-1] - t[0]) if t.size else 0.0
    out: dict[str, Any] = {
        "scenario": res.scenario.name,
        "controller": res.scenario.controller.kind,
        "variant": res.scenario.controller.variant,
        "plant": res.scenario.plant_kind,
        "status": res.status,
        "error": res.error,
        "samples": int(res.log.count),
        "rms_tracking_error_m": _rms(e),
        "max_tracking_error_m": _max(e),
        "final_tracking_error_m": float(np.linalg.norm(e[-1])) if e.size else float("nan"),
        "rms_force_error_n": _rms(f),
        "max_force_error_n": _max(f),
        "max_constraint_violation_m": float(np.nanmax(dist)) if t.size else float("nan"),
        "max_torque_nm": float(np.abs(L["tau"]).max()) if t.size else float("nan"),
        "min_abs_det_j": float(np.abs(L["det_j"]).min()) if t.size else float("nan"),
        "final_theta_norm": float(L["theta_norm"][-1, 0]) if t.size else float("nan"),
        "sim_time_s": sim_time,
        "wall_time_s": float(res.wall_time),
        "real_time_factor": sim_time / res.wall_time if res.wall_time > 0 else float("nan"),
        "us_per_control_period": 1e6 * res.wall_time / max(res.log.count, 1),
        "hinf_criterion_lhs": float("nan"),
        "hinf_criterion_rhs": float("nan"),
    }
    contact = getattr(res.setup.plant, "contact_summary", None)
    if contact is not None:  # a one-sided surface (MuJoCo plant): its contact events
        out.update(contact())
    if criterion:
        out.update(criterion)
    return out
