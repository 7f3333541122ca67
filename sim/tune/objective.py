r"""The cost of a candidate: one run per campaign draw, a cost per run, a robust aggregate.

**Per run** (dimensionless; the scenario's ``[tolerances]`` set the scales, so a run at its
tolerances costs w_tracking + w_force + w_torque)

.. math::
    J = w_e \min(\tfrac{e_{rms}}{e_{tol}}, P) + w_\lambda \min(\tfrac{\|\lambda -
        \lambda^d\|_{rms}}{\lambda_{tol}}, P) + w_\tau \min(\tfrac{\max|\tau|}{\tau_{tol}}, P)
        + P\,[\text{status} \ne \text{ok}]

with e_rms the RMS tracking error along the constraint [m] (``rms_tracking_error_m``, scaled by
``tolerances.rms_tracking_m``), the RMS multiplier error (``rms_force_error``, scaled by the
run's force allowance ``max(tolerances.force_floor, tolerances.force_relative |lambda_d|)``),
the largest joint torque [N m] (``max_torque_nm``, by ``tolerances.max_torque_nm``), and
P the ``tune.penalty``. A term that is not finite (a run that failed before it had samples)
counts P. Each term is capped at P: a run that diverges costs at most 4 P, so one bad draw
cannot hide every other one from the optimiser.

**Over the draws**: ``mean`` is the mean of the K costs; ``cvar`` the conditional value at risk
at level alpha, the mean of the ceil(alpha K) largest costs (alpha = 1: the mean; 1 / K: the
worst draw). The three terms are also aggregated alone (same rule), the axes of the Pareto
front.
"""

from __future__ import annotations

import contextlib
import io
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.setup.tune_config import GAINS, TuneConfig

#: the per-run terms of the cost, the metric each reads and the weight of the term
TERMS = {"tracking": ("rms_tracking_error_m", "w_tracking"),
         "force": ("rms_force_error", "w_force"),
         "torque": ("max_torque_nm", "w_torque")}


def term_scales(sc: Scenario) -> dict[str, float]:
    """The tolerance that scales each term: the RMS tracking tolerance [m], the run's force
    allowance ``max(force_floor, force_relative max |lambda_d|)`` [multiplier units] and the
    torque limit [N m]."""
    tol = sc.tolerances
    lambda_d = float(np.linalg.norm(sc.reference.lambda_d))
    return {"tracking": tol.rms_tracking_m, "force": tol.force_allowed(lambda_d),
            "torque": tol.max_torque_nm}


def apply_gains(sc: Scenario, gains: Mapping[str, float]) -> Scenario:
    """``sc`` with the named gains set (``controller.*`` or ``controller.contact.*``)."""
    top: dict[str, Any] = {}
    contact: dict[str, Any] = {}
    for name, value in gains.items():
        path = GAINS[name][0]
        (contact if len(path) == 3 else top)[path[-1]] = float(value)
    if contact:
        top["contact"] = contact
    return sc.replace(controller=top) if top else sc


def gains_of(sc: Scenario, names: Sequence[str]) -> dict[str, float]:
    """The values of the named gains in ``sc``."""
    out = {}
    for name in names:
        obj: Any = sc
        for part in GAINS[name][0]:
            obj = getattr(obj, part)
        out[name] = float(obj)
    return out


def run_terms(row: Mapping[str, Any], sc: Scenario, cfg: TuneConfig) -> dict[str, float]:
    """The capped, scaled terms of one run and its cost (see the module doc)."""
    P = cfg.penalty
    out: dict[str, float] = {}
    cost = 0.0
    scales = term_scales(sc)
    for term, (metric, weight) in TERMS.items():
        value = row.get(metric)
        scaled = float(value) / scales[term] \
            if isinstance(value, (int, float)) and math.isfinite(value) else math.inf
        out[term] = min(scaled, P)
        cost += getattr(cfg, weight) * out[term]
    out["not_ok"] = float(row.get("status") != "ok")
    out["cost"] = cost + P * out["not_ok"]
    return out


def aggregate(costs: Sequence[float], how: str, alpha: float) -> float:
    """Mean, or CVaR_alpha (mean of the ceil(alpha K) largest), of ``costs``."""
    a = np.sort(np.asarray(costs, dtype=float))[::-1]
    if how == "mean":
        return float(a.mean())
    k = max(1, math.ceil(alpha * a.size - 1e-9))
    return float(a[:k].mean())


def candidate_value(rows: Sequence[Mapping[str, Any]], cfg: TuneConfig,
                    how: str | None = None) -> dict[str, float]:
    """The objective of a candidate from its runs' terms: ``value`` (the cost aggregated by
    ``how``, the config's by default), each term aggregated alone, the runs not ok."""
    how = how or cfg.objective
    out = {"value": aggregate([r["cost"] for r in rows], how, cfg.cvar_alpha)}
    for term in TERMS:
        out[term] = aggregate([r[term] for r in rows], how, cfg.cvar_alpha)
    out["not_ok"] = float(sum(r["not_ok"] for r in rows))
    out["mean_cost"] = aggregate([r["cost"] for r in rows], "mean", 1.0)
    return out


def draw_scenario(base: Scenario, seed: int, trial: int, n_links: int) -> Scenario:
    """The scenario of campaign draw ``trial`` of ``seed`` (as ``pin-dem montecarlo`` draws
    it) with ``base``'s own controller (kind and gains)."""
    from pin_dem.sim.campaign.sampling import draw_trial, trial_scenario

    draw = draw_trial(base.montecarlo, seed, trial, n_links, len(base.initial.q))
    sc, _ = trial_scenario(base, draw, "paper")  # the draw; the controller is restored below
    return sc.replace(controller=dict(_as_dict(base.controller)))


def _as_dict(obj: Any) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(obj)


def evaluate_draw(base: Scenario, gains: Mapping[str, float], seed: int, trial: int,
                  backend: str, n_links: int) -> dict[str, Any]:
    """One run of a candidate (the dask task): the draw's scenario with ``gains``, simulated;
    its metrics, status and cost terms. A run that raises is a row with status ``failed``."""
    from pin_dem.sim.evaluation.metrics import compute_metrics
    from pin_dem.sim.loop.run import simulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {"trial": trial, "seed": seed, "backend_note": ""}
    sc = base
    try:
        sc = apply_gains(draw_scenario(base, seed, trial, n_links), gains)
        note = io.StringIO()  # a compiled backend that falls back says so on stderr
        with contextlib.redirect_stderr(note):
            res = simulate(sc, backend=backend)
        row["backend_note"] = note.getvalue().strip()
        m = compute_metrics(res)
        for key in ("rms_tracking_error_m", "rms_force_error", "max_torque_nm"):
            row[key] = float(m[key]) if m.get(key) is not None else float("nan")
        row.update(status=str(res.status), reason=str(res.reason or res.error or ""))
    except Exception as exc:  # the run's own failure: a row, never a lost task
        row.update(status="failed", reason=f"{type(exc).__name__}: {exc}")
    row.update(run_terms(row, sc, base.tune))
    row["wall_time_s"] = time.perf_counter() - t0
    return row
