"""The Optuna study of a tuning run: its storage, its identity, resuming, and the ask/tell loop
that evaluates candidates on the campaigns' dask cluster (or in this process).

Resuming: ``--trials N`` is the number of finished candidates the study should hold; a rerun
of the same command runs only the missing ones. A candidate still ``RUNNING`` when a session
starts was left by a session that crashed or was interrupted (one session drives a study at a
time; the ``--out`` directory is locked): it is marked ``FAIL`` and its parameters are queued
again (``enqueue_trial``), so it is evaluated once more with the same gains and no finished
candidate is evaluated twice. The sampler is seeded from ``tune.seed`` and the number of
finished candidates, so a resumed session does not replay the first session's random start.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from pin_dem.errors import PinDemError
from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.setup.tune_config import TuneConfig, log_scale
from pin_dem.sim.tune.objective import candidate_value, evaluate_draw, gains_of

STUDY_PREFIX = "pin-dem-tune"


class TuneError(PinDemError):
    """A tuning run that cannot be carried out as asked (its storage, size or study)."""


def optuna_module() -> Any:
    """Optuna, or a TuneError naming the extra."""
    try:
        import optuna
    except ImportError:
        raise TuneError("pin-dem tune needs Optuna: pip install 'pin-dem[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def identity(base: Scenario, backend: str, cfg: TuneConfig) -> str:
    """A hash of what the values of a study's candidates depend on (scenario, draws, cost,
    backend): a study of another identity is refused, not mixed."""
    text = json.dumps({"scenario": base.replace(tune=cfg).to_dict(), "backend": backend},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def open_storage(url: str) -> Any:
    """Optuna's RDB storage at a SQLAlchemy ``url`` (one-line TuneError when unreachable)."""
    optuna = optuna_module()
    try:
        return optuna.storages.RDBStorage(url)
    except Exception as exc:  # sqlalchemy's OperationalError, ArgumentError, a missing driver
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TuneError(f"--storage {url!r}: cannot open the study database "
                        f"({type(exc).__name__}: {msg}); give a SQLAlchemy URL that is "
                        "reachable, e.g. sqlite:///DIR/study.db") from None


def sampler_for(cfg: TuneConfig, finished: int, parallel: int) -> Any:
    """TPE (multivariate, with a constant liar when candidates run in parallel) or CMA-ES,
    seeded from ``tune.seed`` and the number of finished candidates (the scenario's own gains
    are the study's first candidate, queued, for either)."""
    optuna = optuna_module()
    seed = int(np.random.SeedSequence([cfg.seed, finished]).generate_state(1)[0])
    if cfg.sampler == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True,
                                      constant_liar=parallel > 1)


def load_study(storage: Any, name: str, ident: str) -> Any:
    """The study ``name`` in ``storage`` (created if missing), refusing another identity."""
    optuna = optuna_module()
    study = optuna.create_study(study_name=name, storage=storage, direction="minimize",
                                load_if_exists=True)
    old = study.user_attrs.get("identity")
    if old is None and not study.trials:
        study.set_user_attr("identity", ident)
    elif old != ident:
        raise TuneError(f"the study {name!r} in this storage tuned another scenario, draw "
                        f"set, cost or backend (identity {old}, this one {ident}); use "
                        "another --out or --storage")
    return study


def requeue_running(study: Any, numbers: Sequence[int] | None = None) -> int:
    """Mark the ``RUNNING`` candidates (all, or ``numbers``) ``FAIL`` and queue their
    parameters again; returns how many."""
    optuna = optuna_module()
    running = [t for t in study.get_trials(deepcopy=False,
                                           states=(optuna.trial.TrialState.RUNNING,))
               if numbers is None or t.number in numbers]
    for t in running:  # the parameters it was given when queued, and those it drew
        params = {**t.system_attrs.get("fixed_params", {}), **t.params}
        study.tell(t.number, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
        study.enqueue_trial(params, user_attrs={"retry_of": t.number}, skip_if_exists=False)
    return len(running)


def finished(study: Any) -> list[Any]:
    """The finished (COMPLETE) candidates, in order."""
    optuna = optuna_module()
    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


class _Done:
    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self._fn, self._args, self._value = fn, args, None

    def done(self) -> bool:
        return True

    def result(self) -> Any:
        if self._value is None:
            self._value = self._fn(*self._args)
        return self._value


class Evaluator:
    """Runs evaluation tasks: on a dask ``client`` (futures) or, without one, in this process
    when their result is asked for."""

    def __init__(self, client: Any = None) -> None:
        self.client = client
        self.slots = 1 if client is None else max(1, int(sum(client.nthreads().values())))

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        if self.client is None:
            return _Done(fn, args)
        return self.client.submit(fn, *args, pure=False)

    def map(self, fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
        """``fn`` over ``args``, results in order."""
        futures = [self.submit(fn, *a) for a in args]
        return [f.result() for f in futures]


@contextmanager
def evaluator(workers: int | None, scheduler: str | None, timeout: float = 30.0
              ) -> Iterator[Evaluator]:
    """In this process for ``workers == 1`` without a scheduler, else on the campaigns'
    dask cluster (:func:`sim.campaign.cluster.connect`)."""
    if scheduler is None and workers == 1:
        yield Evaluator()
        return
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise TuneError("more than one worker needs the [dist] extra (dask.distributed): "
                        "pip install 'pin-dem[dist]', or give --workers 1") from None
    from pin_dem.sim.campaign.cluster import connect

    with connect(scheduler, None, workers, timeout) as client:
        yield Evaluator(client)


def _suggest(trial: Any, names: Sequence[str], cfg: TuneConfig) -> dict[str, float]:
    out = {}
    for name in names:
        lo, hi = cfg.ranges.range_of(name)
        out[name] = float(trial.suggest_float(name, lo, hi, log=log_scale(lo, hi)))
    return out


def optimise(study: Any, base: Scenario, names: Sequence[str], n_new: int, ev: Evaluator,
             backend: str, n_links: int, progress: bool = True) -> dict[str, Any]:
    """Ask, evaluate on the tuning draws and tell ``n_new`` candidates; a window of
    candidates in flight keeps every worker busy. Interrupted (Ctrl-C): the candidates in
    flight are requeued (FAIL + enqueue), then the interrupt goes on."""
    cfg = base.tune
    draws = list(range(cfg.draws))
    window = max(2, math.ceil(2 * ev.slots / len(draws))) if ev.client is not None else 1
    in_flight: dict[int, tuple[Any, list[Any]]] = {}
    asked = told = retried = 0
    t0 = time.perf_counter()
    best = math.inf
    try:
        while told < n_new:
            while asked < n_new and len(in_flight) < window:
                trial = study.ask()
                gains = _suggest(trial, names, cfg)
                futures = [ev.submit(evaluate_draw, base, gains, cfg.seed, d, backend,
                                     n_links) for d in draws]
                in_flight[trial.number] = (trial, futures)
                asked += 1
            ready = [n for n, (_, fs) in in_flight.items() if all(f.done() for f in fs)]
            if not ready:
                time.sleep(0.02)
                continue
            for number in ready:
                trial, futures = in_flight[number]
                try:  # an interrupt here leaves it in flight: requeued below
                    rows = [f.result() for f in futures]
                except Exception as exc:  # the cluster's failure (a lost worker), not a run's
                    del in_flight[number]
                    requeue_running(study, [number])
                    asked -= 1
                    retried += 1
                    if retried > 3 * n_new + 3:
                        raise TuneError(f"evaluations keep failing on the cluster "
                                        f"({type(exc).__name__}: {exc})") from None
                    continue
                del in_flight[number]
                value = candidate_value(rows, cfg)
                for key, v in value.items():
                    trial.set_user_attr(key, v)
                trial.set_user_attr("costs", [float(r["cost"]) for r in rows])
                trial.set_user_attr("statuses", [str(r["status"]) for r in rows])
                trial.set_user_attr("wall_time_s", float(sum(r["wall_time_s"] for r in rows)))
                notes = sorted({r["backend_note"] for r in rows if r["backend_note"]})
                if notes:
                    trial.set_user_attr("backend_note", notes[0][:300])
                study.tell(trial, value["value"])
                told += 1
                best = min(best, value["value"])
                if progress:
                    el = time.perf_counter() - t0
                    print(f"\r  candidate {told}/{n_new}  best {best:.4g}  "
                          f"{el / told:.2f} s/candidate", end="", file=sys.stderr, flush=True)
    finally:
        if in_flight:
            requeue_running(study, list(in_flight))
        if progress and told:
            print("", file=sys.stderr)
    return {"told": told, "wall_time_s": time.perf_counter() - t0, "retried": retried,
            "window": window}


def base_in_ranges(base: Scenario, names: Sequence[str]) -> dict[str, float] | None:
    """The scenario's own gains when every one lies in its search range, else None."""
    own = gains_of(base, names)
    for name, v in own.items():
        lo, hi = base.tune.ranges.range_of(name)
        if not lo <= v <= hi:
            return None
    return own
