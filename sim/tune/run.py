"""A tuning run (``pin-dem tune``): the study in ``DIR/study.db`` (or ``--storage``), then
``best.toml`` (the scenario with the best gains, which ``pin-dem run`` replays), ``best.json``,
the figures, the held-out comparison (``holdout.json``) and ``report.md``."""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Any

from pin_dem.sim.reporting.io import atomic_write_json, atomic_write_text
from pin_dem.sim.setup.scenario import Scenario, scenario_to_toml
from pin_dem.sim.tune.figures import history_figure, holdout_figure, pareto_figure
from pin_dem.sim.tune.holdout import draws_disjoint, holdout
from pin_dem.sim.tune.objective import TERMS, apply_gains, gains_of
from pin_dem.sim.tune.study import (
    STUDY_PREFIX,
    TuneError,
    base_in_ranges,
    evaluator,
    finished,
    identity,
    load_study,
    open_storage,
    optimise,
    requeue_running,
    sampler_for,
)

BACKENDS = ("auto", "python", "reference", "compiled", "compiled-c")
MAX_TRIALS = 100_000


def default_storage(out: Path) -> str:
    """``sqlite:///DIR/study.db`` (absolute)."""
    return f"sqlite:///{(Path(out) / 'study.db').resolve()}"


def check_request(base: Scenario, trials: int, backend: str) -> tuple[str, ...]:
    """Validate what is asked before anything is written; the searched gains."""
    if not 1 <= trials <= MAX_TRIALS:
        raise TuneError(f"--trials must be between 1 and {MAX_TRIALS:_}, got {trials}")
    if backend not in BACKENDS:
        raise TuneError(f"--backend must be one of {BACKENDS}, got {backend!r}")
    return base.tune.gains_for(base.controller.kind)


def run_tune(base: Scenario, out: Path, trials: int, storage: str | None = None,
             workers: int | None = None, scheduler: str | None = None,
             backend: str = "auto", progress: bool = True, timeout: float = 30.0,
             command: str = "") -> dict[str, Any]:
    """Bring the study to ``trials`` finished candidates, then write the outputs (see the
    module doc). Returns a summary (also in ``best.json``)."""
    from pin_dem.sim.campaign.cluster import check_workers
    from pin_dem.sim.campaign.lock import DirLock, check_unlocked
    from pin_dem.sim.campaign.trial import chain_sizes

    names = check_request(base, trials, backend)
    check_workers(workers)
    out = Path(out)
    check_unlocked(out) if out.exists() else None
    url = storage or default_storage(out)
    n_links, _ = chain_sizes(base)
    ident = identity(base, backend, base.tune)
    name = f"{STUDY_PREFIX}-{base.name}"
    out.mkdir(parents=True, exist_ok=True)
    with DirLock(out):
        st = open_storage(url)
        study = load_study(st, name, ident)
        stale = requeue_running(study)
        own = base_in_ranges(base, names)
        if not study.trials and own is not None:
            study.enqueue_trial(own, user_attrs={"baseline": True})
        done = len(finished(study))
        info: dict[str, Any] = {"storage": url, "study": name, "identity": ident,
                                "requeued_stale": stale, "already_done": done,
                                "to_run": max(0, trials - done), "gains": list(names)}
        if progress:
            print(f"tune {base.name}: {', '.join(names)} over {base.tune.draws} draws, "
                  f"{done} candidates in {url}, {info['to_run']} to run"
                  + (f" ({stale} left running by an earlier session, requeued)" if stale
                     else ""), flush=True)
        with evaluator(workers, scheduler, timeout) as ev:
            if info["to_run"]:
                study.sampler = sampler_for(base.tune, done, ev.slots)
                info.update(optimise(study, base, names, info["to_run"], ev, backend,
                                     n_links, progress))
            if progress and base.tune.holdout:
                print(f"held-out comparison: {2 * base.tune.holdout} runs (own and tuned "
                      f"gains on {base.tune.holdout} draws of seed {base.tune.holdout_seed}; "
                      "kept in holdout.json)", flush=True)
            summary = write_outputs(base, out, study, names, ev, backend, n_links, command)
    summary.update(run=info)
    atomic_write_json(out / "best.json", summary)
    return summary


def _baseline_trial(trials: list[Any]) -> Any:
    return next((t for t in trials if t.user_attrs.get("baseline")), None)


def write_outputs(base: Scenario, out: Path, study: Any, names: tuple[str, ...], ev: Any,
                  backend: str, n_links: int, command: str = "") -> dict[str, Any]:
    """best.toml, the figures, the held-out comparison and report.md of a study."""
    trials = finished(study)
    if not trials:
        raise TuneError("the study holds no finished candidate yet")
    best = min(trials, key=lambda t: t.value)
    tuned = {k: float(best.params[k]) for k in names}
    own = gains_of(base, names)
    cfg = base.tune
    best_sc = apply_gains(base, tuned)
    atomic_write_text(out / "best.toml", scenario_to_toml(best_sc, header=(
        f"the best gains of the tuning study in {out} (candidate {best.number}, objective "
        f"{cfg.objective} {best.value:.6g} over {cfg.draws} draws of seed {cfg.seed})\n"
        f"replay: pin-dem run {out / 'best.toml'}")))
    bl = _baseline_trial(trials)
    figs = out / "figures"
    history_figure(trials, None if bl is None else bl.value, figs,
                   f"{base.name}: {len(trials)} candidates, {cfg.sampler}, {cfg.objective} "
                   f"over {cfg.draws} draws")
    n_front = pareto_figure(trials, best.number, None if bl is None else bl.number, figs)
    summary: dict[str, Any] = {
        "scenario": base.name, "gains": list(names), "best_number": best.number,
        "best_value": best.value, "best_gains": tuned, "own_gains": own,
        "own_value": None if bl is None else bl.value, "candidates": len(trials),
        "pareto_front_size": n_front, "objective": cfg.objective, "sampler": cfg.sampler,
        "draws": cfg.draws, "seed": cfg.seed, "backend": backend,
        "best_terms": {k: best.user_attrs.get(k) for k in (*TERMS, "not_ok")},
        "weights_at_gamma": _weights(best_sc)}
    if cfg.holdout:
        summary["holdout"] = _holdout_cached(base, own, tuned, ev, backend, n_links, out)
        summary["holdout_disjoint"] = draws_disjoint(base, n_links)
        holdout_figure(summary["holdout"], figs)
    atomic_write_text(out / "report.md", report(summary, out, command))
    return summary


def _weights(sc: Scenario) -> dict[str, Any] | None:
    """The (Q, R) of the H-infinity design that gives the tuned (p, k0) at the scenario's
    gamma (:func:`control.gains.weights_from_gains`, r = 1)."""
    from pin_dem.control.gains import weights_from_gains

    c = sc.controller
    try:
        Q, R = weights_from_gains(c.gamma, c.p, c.k0)
    except Exception:
        return None
    return {"gamma": c.gamma, "Q": Q.tolist(), "R": R.tolist()}


def _holdout_cached(base: Scenario, own: dict[str, float], tuned: dict[str, float], ev: Any,
                    backend: str, n_links: int, out: Path) -> dict[str, Any]:
    path = out / "holdout.json"
    key = {"identity": identity(base, backend, base.tune), "own": own, "tuned": tuned}
    if path.is_file():
        try:
            old = json.loads(path.read_text())
            if old.get("key") == json.loads(json.dumps(key)):
                return dict(old["result"])
        except (ValueError, KeyError):
            pass
    result = holdout(base, own, tuned, ev, backend, n_links)
    atomic_write_json(path, {"key": key, "result": result})
    return result


def _fmt(x: Any) -> str:
    return "-" if x is None else f"{x:.4g}"


def report(s: dict[str, Any], out: Path, command: str = "") -> str:
    """The Markdown report of a tuning run."""
    L = [f"# Tuning: {s['scenario']}", "",
         f"{s['candidates']} candidates ({s['sampler']}), objective {s['objective']} of the "
         f"run cost over {s['draws']} campaign draws (seed {s['seed']}), backend "
         f"{s['backend']}.", ""]
    if command:
        L += ["Resume or extend (same draws, runs only the missing candidates):", "",
              f"    {command}", ""]
    L += ["| gain | own | tuned |", "|---|---|---|"]
    for g in s["gains"]:
        L.append(f"| {g} | {s['own_gains'][g]:.4g} | {s['best_gains'][g]:.4g} |")
    L += ["", f"Objective on the tuning draws: own gains {_fmt(s['own_value'])}, best "
          f"{_fmt(s['best_value'])} (candidate {s['best_number']}). Pareto front: "
          f"{s['pareto_front_size']} candidates.", ""]
    h = s.get("holdout")
    if h:
        cd, cr = h["cost_difference"], h["cost_ratio"]
        L += [f"## Held-out draws ({h['draws']}, seed {h['seed']}; disjoint from the tuning "
              f"draws: {s['holdout_disjoint']})", "",
              "| gains | ok | success rate [95% Wilson] | mean cost |", "|---|---|---|---|"]
        for n in ("own", "tuned"):
            lo, hi = h[n]["wilson95"]
            L.append(f"| {n} | {h[n]['ok']} | {h[n]['success_rate']:.3f} [{lo:.3f}, "
                     f"{hi:.3f}] | {h[n]['mean_cost']:.4g} |")
        L += ["", f"Paired cost difference tuned - own: mean {cd['mean']:.4g} "
              f"[{cd['t95'][0]:.4g}, {cd['t95'][1]:.4g}] (95% t), median {cd['median']:.4g}, "
              f"tuned better on {cd['tuned_better']} draws, own on {cd['own_better']}, "
              f"Wilcoxon p {_fmt(cd['wilcoxon_p'])}. Ratio of mean costs {cr['value']:.4g} "
              f"[{cr['bootstrap95'][0]:.4g}, {cr['bootstrap95'][1]:.4g}] (95% bootstrap). "
              f"McNemar exact p on success {h['mcnemar_exact_p']:.3g} (only tuned ok "
              f"{h['only_tuned_ok']}, only own ok {h['only_own_ok']}).", "",
              "| term | own mean | tuned mean | mean difference [95% t] |", "|---|---|---|---|"]
        for term, e in h["terms"].items():
            L.append(f"| {term} | {e['own_mean']:.4g} | {e['tuned_mean']:.4g} | "
                     f"{e['mean_difference']:.4g} [{e['t95'][0]:.4g}, {e['t95'][1]:.4g}] |")
        for n in ("own", "tuned"):
            if h[n]["not_ok"]:
                L.append(f"- {n}, runs not ok: " + "; ".join(
                    f"{k} ({v})" for k, v in h[n]["not_ok"].items()))
    L += ["", f"Replay the tuned gains: `pin-dem run {shlex.quote(str(out / 'best.toml'))}`. "
          "Figures: `figures/history`, `figures/pareto`, `figures/holdout` (PNG + SVG). The "
          "study: `optuna-dashboard` or `optuna.load_study` on the storage URL in "
          "`best.json`."]
    return "\n".join(L) + "\n"
