"""Run the compiled period over whole trajectories: ``mapaccum`` chunks in CasADi's virtual
machine (no C compiler at run time) or as generated C (``gcc -O3``), ``map`` over trials.

The checks of :func:`sim.loop.run.simulate` (non-finite state or torque, constraint drift, a
near-singular task Jacobian of the plant or of the nominal model, :mod:`.checks`) run on the
log rows of every sample computed, once, when the run ends or one chunk after a chunk ends
in a non-finite state; the first failing sample is found exactly (every sample is logged) and the
run keeps the samples up to it, as the Python loop does (what a chunk computes past a
failure is dropped).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.casadi_terms import CompiledPathUnavailable
from pin_dem.sim.loop.compiled.cache import parametric_period
from pin_dem.sim.loop.compiled.checks import first_failure
from pin_dem.sim.loop.compiled.native import Evaluator, LoopEvaluator, PeriodLoop, compile_c
from pin_dem.sim.loop.compiled.numbers import law_constants, period_numbers
from pin_dem.sim.loop.compiled.period import Layout, extra_state
from pin_dem.sim.loop.runlog import RunLog, RunResult, progress_line
from pin_dem.sim.setup.build import Setup, build
from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.setup.sensors import noise_sequence

#: default number of periods per chunk: work lost past a failure (at most one chunk, ~1 us
#: per period as C) and the Python-side cost per chunk (~20-50 us) against the time CasADi
#: takes to build the mapaccum (measured with casadi 3.8: ~2 ms up to 512 periods, ~40 ms
#: from 1000 on, paid by every run of a new model, i.e. every campaign trial)
CHUNK = 500


#: chunk functions shared by every loop of a structure in this process, by (period key,
#: length, C or VM, CC); their callers (whose buffers are a call's inputs and outputs) by that
#: and (trials, threads, the calling thread), the period loops' by ("loop", key, CC, chunk)
_CHUNKS: dict[tuple[Any, ...], Any] = {}
_EVALUATORS: dict[tuple[Any, ...], Any] = {}
#: the structures' period loops as C (:class:`~sim.loop.compiled.native.PeriodLoop`), by
#: ("loop", period key, CC)
_LOOPS: dict[tuple[Any, ...], PeriodLoop] = {}


def _chunk_of(period: Any, length: int, name: str) -> Any:
    """``chunk(x0, s[1 x length], w[nw x length], theta) -> (X, Y)``: the parametric period
    accumulated over ``length`` periods, the same ``theta`` at every period."""
    f = period.mapaccum(name, length, [0], [0])
    x0 = ca.MX.sym("x0", period.sparsity_in(0))
    s = ca.MX.sym("s", 1, length)
    w = ca.MX.sym("w", period.size1_in(2), length)
    th = ca.MX.sym("theta", period.size1_in(3))
    X, Y = f(x0, s, w, ca.repmat(th, 1, length))
    return ca.Function(name, [x0, s, w, th], [X, Y], ["x0", "s", "w", "theta"], ["X", "Y"])


@dataclass
class CompiledLoop:
    """A setup's period, chunked (``chunk`` periods per call), in the VM or as C: the
    structure's parametric period (:func:`~sim.loop.compiled.cache.parametric_period`, shared by
    every loop of that structure in the process) at this setup's numbers ``theta``."""

    setup: Setup
    layout: Layout
    period: Any
    chunk: int
    codegen: bool
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    key: str = ""

    @classmethod
    def build(cls, setup: Setup, chunk: int = CHUNK, codegen: bool = False,
              verbose: bool = True, pristine: bool = False) -> CompiledLoop:
        """The loop of ``setup`` (``pristine``: as :func:`build` made it, changed by nobody
        since: :func:`~sim.loop.compiled.numbers.period_numbers`)."""
        K = law_constants(setup)  # once, as the numbers: the key reads both
        theta = period_numbers(setup, K, pristine)
        par = parametric_period(setup, verbose=verbose, numbers=theta, constants=K)
        sc = setup.scenario
        periods = int(round(sc.sim.duration / sc.sim.dt_control))  # between N samples
        # in the VM a run shorter than one chunk is one mapaccum chunk of its own periods,
        # plus the last sample's remainder of one; as C the period loop runs any number of
        # periods, at most ``chunk`` per call (the size of its state buffer)
        return cls(setup, par.layout, par.F,
                   int(chunk) if codegen else max(1, min(int(chunk), periods)), codegen,
                   theta, par.key)

    def chunk_fn(self, length: int | None = None) -> Any:
        """``chunk(x0, s[1 x length], w, theta) -> (X, Y)`` (mapaccum of the period over
        ``length`` periods, the loop's ``chunk`` by default), built (and compiled) once per
        structure and process (C: once per structure, on disk)."""
        length = self.chunk if length is None else int(length)
        k = self._chunk_key(length)
        c = k[2]
        if k not in _CHUNKS:
            name = "chunk" if length == self.chunk else f"chunk{length}"
            f = _chunk_of(self.period, length, name)
            _CHUNKS[k] = compile_c(f, True, f"{self.key}_{length}") if c else f
        return _CHUNKS[k]

    def _chunk_key(self, length: int) -> tuple[Any, ...]:
        # (the mapaccum chunks of run_trials and of the VM; a run's C is the period loop)
        # only the full chunk is compiled to C: a remainder (N mod chunk periods) of a
        # batch runs in the VM rather than costing a second gcc call
        c = self.codegen and length == self.chunk
        return (self.key, length, c, os.environ.get("CC") if c else None)

    def use_vm(self) -> CompiledLoop:
        """Run in CasADi's virtual machine from now on (e.g. when no C compiler works)."""
        self.codegen = False
        return self

    def lengths(self, periods: int | None = None) -> list[int]:
        """The chunk lengths of ``periods`` periods (one per sample of a run by default):
        whole chunks, then the remainder (a function of its own: nothing is computed past
        the run's last sample)."""
        N, C = self.n_samples() if periods is None else int(periods), self.chunk
        return [C] * (N // C) + ([N % C] if N % C else [])

    def prepare(self) -> CompiledLoop:
        """Build (and compile) every chunk function a run needs, e.g. before timing it."""
        for length in set(self.lengths()):
            self._one_trial(length)
        return self

    def _one_trial(self, length: int) -> Evaluator | LoopEvaluator:
        """The caller of ``length`` periods of one trial: as C the structure's period loop
        (one per structure and process, its state buffer of one chunk), in the VM the
        ``mapaccum`` chunk of that length."""
        if self.codegen:
            k: tuple[Any, ...] = ("loop", self.key, os.environ.get("CC"))
            ke = (*k, self.chunk)
            if ke not in _EVALUATORS:
                if k not in _LOOPS:
                    _LOOPS[k] = PeriodLoop(self.period, self.key)
                _EVALUATORS[ke] = LoopEvaluator(_LOOPS[k], self.chunk)
            return _EVALUATORS[ke]
        # one caller per thread: its buffers are the call's inputs and outputs
        k = (*self._chunk_key(length), 1, 1, threading.get_ident())
        if k not in _EVALUATORS:
            _EVALUATORS[k] = Evaluator(self.chunk_fn(length), self.layout.nx,
                                        self.layout.ny, length, 1)
        return _EVALUATORS[k]

    def batch_fn(self, trials: int, threads: int = 1, length: int | None = None) -> Any:
        """``map`` of the chunk (of ``length`` periods) over ``trials`` trials (columns)."""
        f = self.chunk_fn(length)
        return f.map(trials, "thread", threads) if threads > 1 else f.map(trials)

    def x0(self, amplitude: np.ndarray | None = None) -> np.ndarray:
        """Initial state [q, v, tau_prev = 0, Theta0, P, extra] of the setup's plant and
        controller, P = the disturbance amplitude (the scenario's unless given), extra the SM
        plant's base attitude branch (:func:`~sim.loop.compiled.period.extra_state`)."""
        p, c = self.setup.plant, self.setup.controller
        th = np.asarray(getattr(c, "_Theta0", np.zeros(0)))
        dist = self.setup.scenario.disturbance
        n = self.layout.n
        if amplitude is None:
            amplitude = np.asarray(dist.amplitude, float) if dist.kind != "none" \
                else np.zeros(n)
        return np.concatenate([p.q, p.v, np.zeros(n), th, amplitude,
                               extra_state(self.setup)])

    def evaluator(self, trials: int = 1, threads: int = 1,
                  length: int | None = None) -> Evaluator:
        """A zero-copy caller of the chunk function (``length`` periods, the loop's chunk by
        default; mapped over ``trials``)."""
        length = self.chunk if length is None else int(length)
        f = self.chunk_fn(length) if trials == 1 else self.batch_fn(trials, threads, length)
        return Evaluator(f, self.layout.nx, self.layout.ny, length, trials)

    def noise(self, seed: int | None = None) -> np.ndarray | None:
        """The run's sensor noise (samples, nw) (:func:`sim.setup.sensors.noise_sequence`, the
        scenario's seed unless given), None without ``[sensor]`` noise."""
        sc = self.setup.scenario
        cfg = sc.sensor
        if not (cfg.noise_q or cfg.noise_qdot or cfg.noise_lambda):
            return None
        lay = self.layout
        return noise_sequence(cfg, lay.nq_noise, lay.n, lay.m, self.n_samples(),
                              sc.seed if seed is None else seed)

    def n_samples(self) -> int:
        sc = self.setup.scenario
        return int(round(sc.sim.duration / sc.sim.dt_control)) + 1

    def run(self, progress: bool = False) -> RunResult:
        """The whole trajectory of the setup (one trial), checked (module doc)."""
        setup, lay = self.setup, self.layout
        sc = setup.scenario
        N, S, C = self.n_samples(), sc.sim.substeps, self.chunk
        sl = lay.slices()
        checks = ("ratio", "ratio_nominal", "det_nominal")  # not logged by simulate
        sizes = {k: s for k, s in lay.sizes.items()
                 if k not in checks and not (k == "Xi" and s == 0)}
        # the chunks write their outputs straight into one (samples, ny) buffer whose column
        # blocks are the log (views): no copy per chunk
        buf = np.empty((N, lay.ny))
        log = RunLog(N, sizes, {name: buf[:, sl[name]] for name in sizes})
        x = self.x0()
        W = self.noise()
        s_chunk = np.arange(C, dtype=float) * S  # substeps taken at each sample of a chunk
        status, error = "ok", None
        t_wall = time.perf_counter()
        k, blown = 0, False
        evaluators: dict[int, Any] = {}  # by chunk length, looked up once per run
        try:
            for take in self.lengths():
                if take not in evaluators:
                    evaluators[take] = self._one_trial(take)
                Y = buf[k:k + take]
                w = None if W is None else W[k:k + take]
                x_end = evaluators[take].into(x, s_chunk[:take] + k * S, Y, w, self.theta)
                k += take
                log.count = k
                if blown:  # the chunk after a non-finite state: its first row fails
                    break
                blown = not np.isfinite(x_end).all()
                x = x_end.copy()
                if progress:
                    progress_line(sc.name, min(k, N) - 1, N, t_wall)
        except KeyboardInterrupt:
            status, error = "interrupted", "KeyboardInterrupt"
        # the checks once over every sample computed (one pass, not one per chunk): the
        # first failing sample is the one a check after each chunk finds, the samples before
        # it the same, so the run keeps exactly what the Python loop keeps
        fail = first_failure(buf[:log.count].T, sl, sc, setup) if log.count else None
        if fail is not None:
            log.count = fail[0]
            status, error = "failed", fail[1]
        buf[log.count:] = np.nan  # nothing past the last kept sample is a result
        wall = time.perf_counter() - t_wall
        if progress:
            print("", file=sys.stderr)
        from pin_dem.sim.evaluation.outcome import with_outcome

        return with_outcome(RunResult(setup, log, status, error, wall))


def simulate_compiled(sc: Scenario | Setup, progress: bool = False, codegen: bool = False,
                      chunk: int = CHUNK) -> RunResult:
    """:func:`sim.loop.run.simulate` on the compiled period (raises CompiledPathUnavailable)."""
    setup = sc if isinstance(sc, Setup) else build(sc)
    return CompiledLoop.build(setup, chunk=chunk, codegen=codegen).run(progress)


def run_trials(loop: CompiledLoop, x0: np.ndarray, threads: int = 1,
               theta: np.ndarray | None = None) -> np.ndarray:
    """Many trials of one structure at once: ``map`` of the chunk over the columns of ``x0``
    (nx, T) (e.g. ``loop.x0(amplitude)`` per trial) and of ``theta`` (ntheta, T), each
    trial's numbers (:func:`~sim.loop.compiled.period.period_numbers` of its own setup: masses,
    lengths, gains...; the loop's own for every trial when None), whole trajectories (the
    N - 1 periods between a run's N samples); returns the final states (nx, T). No
    per-sample checks or logs (a campaign inspects the finals)."""
    T, nx = x0.shape[1], loop.layout.nx
    if loop.noise() is not None:
        raise CompiledPathUnavailable("run_trials draws no sensor noise: the scenario's "
                                      "[sensor] noise runs through CompiledLoop.run")
    th = np.tile(loop.theta[:, None], (1, T)) if theta is None else np.asarray(theta, float)
    if th.shape != (loop.theta.size, T):
        raise ValueError(f"theta must be ({loop.theta.size}, {T}), got {th.shape}")
    S = loop.setup.scenario.sim.substeps
    x, k = x0, 0
    for take in loop.lengths(loop.n_samples() - 1):
        key = (*loop._chunk_key(take), T, threads, threading.get_ident())
        if key not in _EVALUATORS:  # the mapped function, built once per shape
            _EVALUATORS[key] = loop.evaluator(T, threads, take)
        X, _ = _EVALUATORS[key](x, np.arange(k, k + take) * float(S), None, th)
        x = X.reshape(nx, T, take)[:, :, take - 1].copy()
        k += take
    return x
