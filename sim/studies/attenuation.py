r"""Measured disturbance attenuation against the theorem's gamma (``pin-dem study attenuation``).

Theorem 3.1 promises, for the closed loop (15) with the law (22)-(23),

.. math::
    \int_0^T (\|\tilde s\|_Q^2 + \|\tilde u\|_R^2) dt \le \|\tilde s(0)\|_{P_0}^2
      + \|\tilde\Theta(0)\|_{Z_0}^2 + \gamma^2 \int_0^T \|\omega\|^2 dt      \quad (21)

Here it is bounded from below, by inputs: every gain below is that of one disturbance, so
the worst case over all disturbances is at least the largest of them. The paper task (nominal
plant, start on the reference, so s~(0) = 0) is run with a sinusoidal joint disturbance
``tau_d = a sin(2 pi f t)`` from t = 0, and once without it. The disturbance that enters the
reduced error dynamics (10) is ``w = L^T G tau_d``, ``G = J_bar_aa - M_efau M_efuu^{-1}
J_bar_ua`` (the passive rows eliminated; the paper's eq. 7-8 write ``G = J_bar_aa``, reported
as ``gain_literal_w``), from the nominal model at the logged state. The incremental L2 gain

.. math::
    g = \sqrt{\int \|\Delta\tilde s\|_Q^2 + \|k_0 \Delta\tilde s_2\|_R^2 \, dt \,/\,
              \int \|w\|^2 dt}

uses the difference ``Delta s~`` between the disturbed and the undisturbed run, so the part of
s~ that the task causes without tau_d (the network's own estimation error) is not charged to
the disturbance; ``gain_total`` charges it (s~ of the disturbed run alone), ``gain_unweighted``
drops the weights (``|Delta s~|`` over ``|w|``). (Q, R) are those of the criterion:
:func:`control.weights_from_gains` for (gamma, p, k0) at the design weighting R = gamma^2 / 2;
``gain_over_weightings`` is the supremum over the family R = beta I, beta in (0, gamma^2),
that gives the same (p, k0) (:func:`sim.studies.worst_case.z2_over_family`).

After the sweep the worst disturbance is searched (:mod:`sim.studies.worst_case`: the loop
linearised along the reference, then gradient ascent through the compiled loop's adjoint);
``worst_case_gain`` is the larger of the searched gain and the sweep's largest, and
``max_gain_over_weightings`` the same over the family, both still lower bounds. The
theorem's hypotheses (task Jacobian away from singular, ||Theta|| < M_theta, lambda >= 0) are
monitored along every run (``hypotheses`` of each row) instead of selecting runs by outcome.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.control import design_gains, weights_from_gains
from pin_dem.sim.loop.compiled.period import entering_function
from pin_dem.sim.loop.runlog import RunResult
from pin_dem.sim.reporting.figures import plt
from pin_dem.sim.setup.scenario import Scenario, load_scenario
from pin_dem.sim.studies.common import STUDY_ROOT, progress, simulate, write_study
from pin_dem.sim.studies.worst_case import (
    WorstCaseProblem,
    frozen_hinf,
    linearisation,
    linearised_gains,
    search,
    z2_over_family,
)

FREQUENCIES = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)  # [Hz]
AMPLITUDES = (1.0, 10.0)  # times the paper's (0.02, 0.01) N m
VARIANTS = ("paper", "coupled")
#: the weighting family R = beta I: the fractions of gamma^2 the linearised gains are taken at
BETA_FRACTIONS = (0.1, 0.25, 0.5, 0.75, 0.9, 0.99)
#: the outcomes of a run the simulation finished
FINISHED = ("ok", "degraded")
#: the small-amplitude check: the linearised worst input at this fraction of the searched rms w
SMALL = 1e-2


def _duration(f: float) -> float:
    """Run length [s]: the 4 s task, longer for slow sines (three periods, at most 20 s)."""
    return float(min(max(4.0, 3.0 / f), 20.0))


def _base(variant: str, duration: float) -> Scenario:
    return load_scenario("paper_nominal").replace(controller={"variant": variant},
                                                  sim={"duration": duration})


def entering_disturbance(res: RunResult) -> dict[str, np.ndarray]:
    """Per sample, on the nominal model at the logged state: ``w = L^T G tau_d`` (N, r) with
    ``G = J_bar_aa - M_efau M_efuu^{-1} J_bar_ua`` (the passive rows eliminated: the map by
    which a joint torque reaches the tangential dynamics), ``w_literal`` with the paper's
    ``G = J_bar_aa`` (eq. 7-8; a torque along the null direction of ``L^T J_bar_aa`` still
    reaches s~ through the passive coupling) and the task Jacobian's Hadamard ratio ``ratio``
    (:func:`sim.loop.compiled.period.entering_function`, mapped over the samples)."""
    L = res.log.trimmed()
    f = entering_function(res.setup).map(L["t"].shape[0])
    w, wl, ratio = (np.asarray(v).T for v in f(L["q_dem"].T, L["taud"].T))
    return {"w": w, "w_literal": wl, "ratio": ratio[:, 0]}


def hypotheses(det_j: np.ndarray, ratio: np.ndarray, theta_norm: np.ndarray,
               lam: np.ndarray, M_theta: float, tol: float) -> dict[str, Any]:
    """The theorem's hypotheses along a run (per-sample arrays; ``lam`` (samples, m)): the
    task Jacobian away from singular (smallest |det J| and Hadamard ratio of the nominal
    model against ``tol``, the ``sim.min_hadamard`` at which a run is stopped), the weights
    inside their ball (max ||Theta|| against M_theta) and a contact that pushes
    (min lambda >= 0)."""
    out: dict[str, Any] = {
        "min_abs_det_j": float(np.abs(det_j).min()), "min_hadamard_ratio": float(ratio.min()),
        "min_hadamard": tol, "max_theta_norm": float(theta_norm.max()),
        "M_theta": M_theta, "min_lambda": float(lam.min()),
        "fraction_lambda_negative": float(np.mean(lam.min(axis=1) < 0))}
    out["det_j_margin"] = bool(out["min_hadamard_ratio"] > tol)
    out["theta_inside"] = bool(out["max_theta_norm"] < M_theta)
    out["lambda_nonnegative"] = bool(out["min_lambda"] >= 0)
    out["hold"] = bool(out["det_j_margin"] and out["theta_inside"]
                       and out["lambda_nonnegative"])
    return out


def run_hypotheses(res: RunResult, ratio: np.ndarray | None = None) -> dict[str, Any]:
    """:func:`hypotheses` along a logged run (``ratio``: the nominal model's Hadamard ratio
    per sample, :func:`entering_disturbance`'s when None)."""
    L = res.log.trimmed()
    ratio = entering_disturbance(res)["ratio"] if ratio is None else ratio
    return hypotheses(L["det_j"][:, 0], ratio, L["theta_norm"][:, 0], L["lam"],
                      res.scenario.controller.M_theta, res.scenario.sim.min_hadamard)


def l2_gains(dist: RunResult, base: RunResult,
             ent: dict[str, np.ndarray] | None = None) -> dict[str, float]:
    """The gains of the module docstring over the samples both runs have (beta the design
    weighting gamma^2 / 2; ``gain_over_weightings`` the supremum over the family)."""
    sc = dist.scenario
    c, r = sc.controller, dist.setup.constraint.r
    Q, R = weights_from_gains(c.gamma, c.p, c.k0, r=r)
    g = design_gains(c.gamma, Q, R)
    Qs = g.Q_paper()
    Ld, Lb = dist.log.trimmed(), base.log.trimmed()
    n = min(Ld["t"].shape[0], Lb["t"].shape[0])
    dt = sc.sim.dt_control
    ent = entering_disturbance(dist) if ent is None else ent
    w, wl = ent["w"][:n], ent["w_literal"][:n]
    ww = float(np.sum(w * w) * dt)

    def z2(s: np.ndarray) -> float:
        s2 = s[:, r:]
        return float((np.einsum("ti,ij,tj->", s, Qs, s)
                      + c.k0**2 * np.einsum("ti,ij,tj->", s2, g.R, s2)) * dt)

    ds = Ld["s_tilde"][:n] - Lb["s_tilde"][:n]
    s1, s2 = ds[:, :r], ds[:, r:]
    a = c.k0**2 * dt * float(np.sum((s2 - c.p * s1) ** 2) + c.p**2 * np.sum(s1**2))
    b = c.k0**2 * dt * float(np.sum(s2**2))
    zf, beta = z2_over_family(a, b, c.gamma)
    return {"gain": float(np.sqrt(z2(ds) / ww)),
            "gain_over_weightings": float(np.sqrt(zf / ww)), "beta_star": beta,
            "gain_total": float(np.sqrt(z2(Ld["s_tilde"][:n]) / ww)),
            "gain_literal_w": float(np.sqrt(z2(ds) / float(np.sum(wl * wl) * dt))),
            "gain_unweighted": float(np.sqrt(np.sum(ds * ds) * dt / ww)),
            "w_l2": float(np.sqrt(ww)), "samples": int(n)}


def summarize(rows: list[dict[str, Any]], gamma: float, variants: tuple[str, ...]
              ) -> dict[str, Any]:
    """The sweep's largest gains per variant: over every run that finished (``ok`` or
    ``degraded``: within tolerances or not), over those along which the theorem's
    hypotheses held, and the runs that did not finish (the loop left the workspace: their
    gain up to the failure is in their row, no gain is claimed from them)."""

    def worst(sel: list[dict[str, Any]], key: str = "gain") -> dict[str, Any] | None:
        if not sel:
            return None
        w = max(sel, key=lambda r: r[key])
        return {"gain": w[key], "frequency_hz": w["frequency_hz"],
                "amplitude_scale": w["amplitude_scale"], "status": w["status"],
                "hypotheses_hold": w["hypotheses"]["hold"],
                "below_gamma": bool(w[key] < gamma)}

    out: dict[str, Any] = {"gamma": gamma, "rows": rows, "sweep": {}}
    for variant in variants:
        sel = [r for r in rows if r["variant"] == variant and "gain" in r
               and r["status"] in FINISHED]
        out["sweep"][variant] = {
            "finished": worst(sel),
            "finished_over_weightings": worst(sel, "gain_over_weightings"),
            "hypotheses_hold": worst([r for r in sel if r["hypotheses"]["hold"]]),
            "hypotheses_broken": [(r["frequency_hz"], r["amplitude_scale"])
                                  for r in sel if not r["hypotheses"]["hold"]],
            "not_finished": [(r["frequency_hz"], r["amplitude_scale"], r["status"])
                             for r in rows if r["variant"] == variant
                             and r["status"] not in FINISHED]}
    return out


def worst_case(variant: str, duration: float, sweep_worst: dict[str, Any],
               rms_w: float, iterations: int, segment: int, out: Path) -> dict[str, Any]:
    """The searched worst disturbance of one variant (:mod:`sim.studies.worst_case`): the
    linearised gains (design weighting, the family, the null direction), then gradient
    ascent from the linearised worst input at the sweep's worst rms w, at the design
    weighting and over the family. Writes ``worst_input_<variant>.npz``."""
    sc = _base(variant, duration)
    gamma = sc.controller.gamma
    prob = WorstCaseProblem.build(sc, segment=segment)
    lin = linearisation(prob)
    betas = tuple(gamma**2 * f for f in BETA_FRACTIONS)
    ent = linearised_gains(prob, lin, prob.entering, betas)
    null = linearised_gains(prob, lin, prob.null, (0.5 * gamma**2,))[0][0]
    frozen = frozen_hinf(prob, lin, 0, betas)
    design = ent[BETA_FRACTIONS.index(0.5)]
    # start: the linearised worst input at the sweep's worst rms w
    c0 = design[1] * (rms_w * np.sqrt(duration / (prob.dt * prob.segment))
                      / np.linalg.norm(design[1]))
    fns = prob.functions()
    small = search(prob, SMALL * c0, 0.5 * gamma**2, 0, fns)["gain"]
    at_design = search(prob, c0, 0.5 * gamma**2, iterations, fns)
    family = search(prob, at_design["c"], None, max(1, iterations // 2), fns)
    tau = prob.expand(family["c"], prob.entering)
    r = prob.setup.constraint.r
    res = {"duration_s": duration, "segment_s": segment * prob.dt,
           "rms_w": rms_w, "searched_gain": at_design["gain"],
           "searched_gain_over_weightings": family["gain"],
           "beta_star": family["beta"], "history": at_design["history"],
           "history_over_weightings": family["history"],
           "worst_case_gain": max(at_design["gain"], sweep_worst["gain"]),
           "max_gain_over_weightings": max(family["gain"], at_design["gain"],
                                           sweep_worst["gain_over_weightings"]),
           "linearised_gain": design[0], "small_amplitude_gain": small,
           "hinf_norm_at_start": frozen[BETA_FRACTIONS.index(0.5)],
           "hinf_norm_at_start_over_weightings": max(frozen),
           "hinf_norm_at_start_by_beta": {f"{f:g} gamma^2": g for f, g in
                                          zip(BETA_FRACTIONS, frozen, strict=True)},
           "linearised_gain_over_weightings": max(g for g, _ in ent),
           "linearised_by_beta": {f"{f:g} gamma^2": g for f, (g, _) in
                                  zip(BETA_FRACTIONS, ent, strict=True)},
           "null_direction_gain_per_nm": null,
           "hypotheses": _hypotheses_of(prob, family["Y"])}
    np.savez(out / f"worst_input_{variant}.npz", t=np.arange(prob.N) * prob.dt,
             tau_d=tau, w=prob.expand(family["c"], np.broadcast_to(np.eye(r), (prob.N, r, r))),
             gain=family["gain"])
    return res


def _hypotheses_of(prob: WorstCaseProblem, Y: Any) -> dict[str, Any]:
    """:func:`hypotheses` on the log rows (ny, N) of a compiled run."""
    sl, Ym = prob.layout.slices(), np.asarray(Y)
    return hypotheses(Ym[sl["det_j"]][0], Ym[sl["ratio_nominal"]][0],
                      Ym[sl["theta_norm"]][0], Ym[sl["lam"]].T,
                      prob.setup.scenario.controller.M_theta,
                      prob.setup.scenario.sim.min_hadamard)


def run_study(out: Path = STUDY_ROOT / "attenuation",
              frequencies: tuple[float, ...] = FREQUENCIES,
              amplitudes: tuple[float, ...] = AMPLITUDES,
              variants: tuple[str, ...] = VARIANTS, duration: float | None = None,
              show_progress: bool = True, search_duration: float = 4.0,
              iterations: int = 12, segment: int = 20) -> dict[str, Any]:
    """Run the sweep and the search, write ``summary.json``, ``attenuation.png/svg`` and the
    worst inputs (``iterations = 0``: no search)."""
    rows: list[dict[str, Any]] = []
    bases: dict[tuple[str, float], RunResult] = {}
    grid = [(v, f, a) for v in variants for f in frequencies for a in amplitudes]
    for i, (variant, f, a) in enumerate(grid):
        T = duration if duration is not None else _duration(f)
        progress(show_progress, i, len(grid), f"attenuation {variant} f = {f:g} Hz, "
                 f"amplitude x{a:g}")
        if (variant, T) not in bases:
            bases[(variant, T)] = simulate(_base(variant, T), backend="compiled")
        base = bases[(variant, T)]
        sc = _base(variant, T).replace(disturbance={
            "kind": "paper", "t_on": 0.0, "decay": 0.0, "frequency": f,
            "amplitude": (0.02 * a, 0.01 * a), "time_origin": "onset"})
        res = simulate(sc, backend="compiled")
        row: dict[str, Any] = {"variant": variant, "frequency_hz": f, "amplitude_scale": a,
                               "duration_s": T, "status": res.status, "reason": res.reason,
                               "baseline_status": base.status}
        if res.log.count > 10:
            ent = entering_disturbance(res)
            row.update(l2_gains(res, base, ent))
            row["hypotheses"] = run_hypotheses(res, ent["ratio"])
        rows.append(row)
    gamma = load_scenario("paper_nominal").controller.gamma
    summary = summarize(rows, gamma, variants)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary["worst_case"] = {}
    for variant in variants if iterations > 0 else ():
        sw = summary["sweep"][variant]["finished"]
        if sw is None:
            continue
        progress(show_progress, 0, 1, f"attenuation {variant}: worst-case search")
        worst_row = max((r for r in rows if r["variant"] == variant and "gain" in r
                         and r["status"] in FINISHED), key=lambda r: r["gain"])
        rms_w = worst_row["w_l2"] / np.sqrt(worst_row["duration_s"])
        sw = {"gain": worst_row["gain"],
              "gain_over_weightings": summary["sweep"][variant]
              ["finished_over_weightings"]["gain"]}
        summary["worst_case"][variant] = worst_case(variant, search_duration, sw, rms_w,
                                                    iterations, segment, out)
    summary["worst_case_gain"] = {v: w["worst_case_gain"]
                                  for v, w in summary["worst_case"].items()}
    summary["max_gain_over_weightings"] = {v: w["max_gain_over_weightings"]
                                           for v, w in summary["worst_case"].items()}
    summary["linearised_gain"] = {v: w["linearised_gain"]
                                  for v, w in summary["worst_case"].items()}
    summary["hinf_norm_at_start"] = {v: w["hinf_norm_at_start"]
                                     for v, w in summary["worst_case"].items()}
    write_study(out, "attenuation", summary,
                lambda: _figure(rows, gamma, variants, amplitudes, summary))
    return summary


def _figure(rows: list[dict[str, Any]], gamma: float, variants: tuple[str, ...],
            amplitudes: tuple[float, ...], summary: dict[str, Any]) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for variant in variants:
        for a in amplitudes:
            sel = [r for r in rows if r["variant"] == variant and r["amplitude_scale"] == a
                   and "gain" in r]
            ls = "-" if variant == "paper" else "--"
            ax.loglog([r["frequency_hz"] for r in sel], [r["gain"] for r in sel], ls,
                      marker="o", label=f"{variant}, amplitude x{a:g}")
            brk = [r for r in sel if not r["hypotheses"]["hold"]]
            ax.loglog([r["frequency_hz"] for r in brk], [r["gain"] for r in brk], "ks", ms=9,
                      mfc="none")
            bad = [r for r in sel if r["status"] not in FINISHED]
            ax.loglog([r["frequency_hz"] for r in bad], [r["gain"] for r in bad], "kx", ms=10)
    for variant, w in summary.get("worst_case", {}).items():
        ax.axhline(w["worst_case_gain"], color="tab:gray", lw=1.0,
                   ls="-" if variant == "paper" else "--",
                   label=f"{variant}: worst case found {w['worst_case_gain']:.3g}")
    ax.axhline(gamma, color="tab:red", lw=1.2, label=f"gamma = {gamma:g}")
    ax.set_xlabel("disturbance frequency [Hz]")
    ax.set_ylabel("incremental L2 gain w -> (s~, u~) (a lower bound)")
    ax.set_title("sinusoid sweep and worst case found (square: a hypothesis broken; "
                 "x: diverged, up to the failure)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
