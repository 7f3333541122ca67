r"""Measured disturbance attenuation against the theorem's gamma (``pin-dem study attenuation``).

Theorem 3.1 promises, for the closed loop (15) with the law (22)-(23),

.. math::
    \int_0^T (\|\tilde s\|_Q^2 + \|\tilde u\|_R^2) dt \le \|\tilde s(0)\|_{P_0}^2
      + \|\tilde\Theta(0)\|_{Z_0}^2 + \gamma^2 \int_0^T \|\omega\|^2 dt      \quad (21)

Here it is measured instead of identified. The paper task (nominal plant, start on the
reference, so s~(0) = 0) is run with a sinusoidal joint disturbance
``tau_d = a sin(2 pi f t)`` from t = 0, and once without it. The disturbance that enters the
reduced error dynamics (10) is ``w = L^T J_bar_aa tau_d`` (eq. 7-8: omega_x = J_bar_aa
omega_tau_a, reduced by L^T), from the nominal model at the logged state. The empirical L2 gain

.. math::
    g = \sqrt{\int \|\Delta\tilde s\|_Q^2 + \|k_0 \Delta\tilde s_2\|_R^2 \, dt \,/\,
              \int \|w\|^2 dt}

uses the difference ``Delta s~`` between the disturbed and the undisturbed run, so the part of
s~ that the task causes without tau_d (the network's own estimation error) is not charged to
the disturbance; ``gain_total`` charges it (s~ of the disturbed run alone), ``gain_unweighted``
drops the weights (``|Delta s~|`` over ``|w|``). (Q, R) are those of the criterion:
:func:`control.weights_from_gains` for (gamma, p, k0), R = gamma^2 / 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.control import design_gains, weights_from_gains

from ..figures import plt, save
from ..io import atomic_write_json
from ..run import RunResult
from ..scenario import Scenario, load_scenario
from .common import STUDY_ROOT, progress, simulate

FREQUENCIES = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)  # [Hz]
AMPLITUDES = (1.0, 10.0)  # times the paper's (0.02, 0.01) N m
VARIANTS = ("paper", "coupled")


def _duration(f: float) -> float:
    """Run length [s]: the 4 s task, longer for slow sines (three periods, at most 20 s)."""
    return float(min(max(4.0, 3.0 / f), 20.0))


def _base(variant: str, duration: float) -> Scenario:
    return load_scenario("paper_nominal").replace(controller={"variant": variant},
                                                  sim={"duration": duration})


def entering_disturbance(res: RunResult) -> np.ndarray:
    """w = L^T J_bar_aa tau_d per sample (N, r), nominal model at the logged state."""
    L = res.log.trimmed()
    dem, con = res.setup.nominal, res.setup.constraint
    nb, nu = dem.nq - dem.n_active, dem.n_u
    x1i = list(con.x1_index)
    w = np.zeros((L["t"].shape[0], con.r))
    for k in range(w.shape[0]):
        _, J_inv = dem.task_jacobian_inverse(L["q_dem"][k])
        G = J_inv[nb:, nu:].T  # J_bar_aa
        p_a = L["p"][k, nu:]
        w[k] = con.L(p_a[x1i], p_a).T @ (G @ L["taud"][k])
    return w


def l2_gains(dist: RunResult, base: RunResult) -> dict[str, float]:
    """The gains of the module docstring over the samples both runs have."""
    sc = dist.scenario
    c, r = sc.controller, dist.setup.constraint.r
    Q, R = weights_from_gains(c.gamma, c.p, c.k0, r=r)
    g = design_gains(c.gamma, Q, R)
    Qs = g.Q_paper()
    Ld, Lb = dist.log.trimmed(), base.log.trimmed()
    n = min(Ld["t"].shape[0], Lb["t"].shape[0])
    dt = sc.sim.dt_control
    w = entering_disturbance(dist)[:n]
    ww = float(np.sum(w * w) * dt)

    def z2(s: np.ndarray) -> float:
        s2 = s[:, r:]
        return float((np.einsum("ti,ij,tj->", s, Qs, s)
                      + c.k0**2 * np.einsum("ti,ij,tj->", s2, g.R, s2)) * dt)

    ds = Ld["s_tilde"][:n] - Lb["s_tilde"][:n]
    return {"gain": float(np.sqrt(z2(ds) / ww)),
            "gain_total": float(np.sqrt(z2(Ld["s_tilde"][:n]) / ww)),
            "gain_unweighted": float(np.sqrt(np.sum(ds * ds) * dt / ww)),
            "w_l2": float(np.sqrt(ww)), "samples": int(n)}


def summarize(rows: list[dict[str, Any]], gamma: float, variants: tuple[str, ...]
              ) -> dict[str, Any]:
    """Worst gains per variant: over the runs within tolerances (``ok``), over every run that
    finished (``ok`` or ``degraded``), and the runs that did not finish."""

    def worst(sel: list[dict[str, Any]]) -> dict[str, Any] | None:
        if not sel:
            return None
        w = max(sel, key=lambda r: r["gain"])
        return {"gain": w["gain"], "frequency_hz": w["frequency_hz"],
                "amplitude_scale": w["amplitude_scale"], "status": w["status"],
                "below_gamma": bool(w["gain"] < gamma)}

    out: dict[str, Any] = {"gamma": gamma, "rows": rows, "worst": {}}
    for variant in variants:
        sel = [r for r in rows if r["variant"] == variant and "gain" in r]
        out["worst"][variant] = {
            "ok": worst([r for r in sel if r["status"] == "ok"]),
            "finished": worst([r for r in sel if r["status"] in ("ok", "degraded")]),
            "not_finished": [(r["frequency_hz"], r["amplitude_scale"], r["status"])
                             for r in rows if r["variant"] == variant
                             and r["status"] not in ("ok", "degraded")]}
    return out


def run_study(out: Path = STUDY_ROOT / "attenuation",
              frequencies: tuple[float, ...] = FREQUENCIES,
              amplitudes: tuple[float, ...] = AMPLITUDES,
              variants: tuple[str, ...] = VARIANTS, duration: float | None = None,
              show_progress: bool = True) -> dict[str, Any]:
    """Run the sweep, write ``summary.json`` and ``attenuation.png/svg``."""
    rows: list[dict[str, Any]] = []
    bases: dict[tuple[str, float], RunResult] = {}
    grid = [(v, f, a) for v in variants for f in frequencies for a in amplitudes]
    for i, (variant, f, a) in enumerate(grid):
        T = duration if duration is not None else _duration(f)
        progress(show_progress, i, len(grid), f"attenuation {variant} f = {f:g} Hz, "
                 f"amplitude x{a:g}")
        if (variant, T) not in bases:
            bases[(variant, T)] = simulate(_base(variant, T))
        base = bases[(variant, T)]
        sc = _base(variant, T).replace(disturbance={
            "kind": "paper", "t_on": 0.0, "decay": 0.0, "frequency": f,
            "amplitude": (0.02 * a, 0.01 * a), "time_origin": "onset"})
        res = simulate(sc)
        row: dict[str, Any] = {"variant": variant, "frequency_hz": f, "amplitude_scale": a,
                               "duration_s": T, "status": res.status, "reason": res.reason,
                               "baseline_status": base.status}
        row.update(l2_gains(res, base) if res.log.count > 10 else {})
        rows.append(row)
    gamma = load_scenario("paper_nominal").controller.gamma
    summary = summarize(rows, gamma, variants)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "summary.json", summary)
    save(_figure(rows, gamma, variants, amplitudes), out / "attenuation")
    return summary


def _figure(rows: list[dict[str, Any]], gamma: float, variants: tuple[str, ...],
            amplitudes: tuple[float, ...]) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for variant in variants:
        for a in amplitudes:
            sel = [r for r in rows if r["variant"] == variant and r["amplitude_scale"] == a
                   and "gain" in r]
            ls = "-" if variant == "paper" else "--"
            ax.loglog([r["frequency_hz"] for r in sel], [r["gain"] for r in sel], ls,
                      marker="o", label=f"{variant}, amplitude x{a:g}")
            deg = [r for r in sel if r["status"] == "degraded"]
            ax.loglog([r["frequency_hz"] for r in deg], [r["gain"] for r in deg], "ks", ms=9,
                      mfc="none")
            bad = [r for r in sel if r["status"] not in ("ok", "degraded")]
            ax.loglog([r["frequency_hz"] for r in bad], [r["gain"] for r in bad], "kx", ms=10)
    ax.axhline(gamma, color="tab:red", lw=1.2, label=f"gamma = {gamma:g}")
    ax.set_xlabel("disturbance frequency [Hz]")
    ax.set_ylabel("empirical L2 gain w -> (s~, u~)")
    ax.set_title("measured attenuation (square: degraded, beyond tolerances; x: diverged)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
