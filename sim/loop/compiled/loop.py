"""Run the compiled period over whole trajectories: ``mapaccum`` chunks in CasADi's virtual
machine (no C compiler at run time) or as generated C (``gcc -O3``), ``map`` over trials.

The checks of :func:`sim.loop.run.simulate` (non-finite state or torque, constraint drift, a
near-singular task Jacobian of the plant or of the nominal model) run on each chunk's log
rows; the first failing sample is found exactly (every sample of the chunk is logged) and the
run keeps the samples up to it, as the Python loop does.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.casadi_terms import CompiledPathUnavailable, cache_dir
from pin_dem.errors import (
    ContactLost,
    ControllerError,
    SimulationDiverged,
    SingularConfigurationError,
)
from pin_dem.sim.evaluation.outcome import status_of_exception
from pin_dem.sim.loop.compiled.cache import parametric_period
from pin_dem.sim.loop.compiled.numbers import period_numbers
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


def _compile_c(F: Any, verbose: bool, key: str | None = None) -> Any:
    """``F`` as generated C compiled with ``cc -O3``, cached on disk by ``key`` (a
    structure's :func:`~sim.loop.compiled.cache.period_key` and the chunk length) or by the
    function's content."""
    wanted = os.environ.get("CC")
    cc = shutil.which(wanted) if wanted else shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise CompiledPathUnavailable(f"no C compiler ({'CC=' + wanted if wanted else 'gcc'}) "
                                      "for the generated C")
    key = key or hashlib.sha256(F.serialize().encode()).hexdigest()[:24]
    d = cache_dir() / "periods"
    d.mkdir(parents=True, exist_ok=True)
    so = d / f"{F.name()}_{key}.so"
    if not so.is_file():
        t0 = time.perf_counter()
        cwd = os.getcwd()
        tmp = d / f"tmp_{key}_{os.getpid()}"
        tmp.mkdir(exist_ok=True)
        try:
            os.chdir(tmp)
            F.generate(f"{F.name()}_{key}.c")
        finally:
            os.chdir(cwd)
        src = tmp / f"{F.name()}_{key}.c"
        out = tmp / so.name
        proc = subprocess.run([cc, "-O3", "-shared", "-fPIC", str(src), "-o", str(out), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompiledPathUnavailable(f"compiling the generated C failed: "
                                          f"{proc.stderr.strip()[:200]}")
        out.replace(so)
        shutil.rmtree(tmp, ignore_errors=True)
        if verbose:
            print(f"pin-dem: compiled the closed-loop period to C in "
                  f"{time.perf_counter() - t0:.1f} s (once per robot structure and "
                  f"controller, cached in {d})", file=sys.stderr)
    return ca.external(F.name(), str(so))


class _Evaluator:
    """Calls a chunk function through CasADi's buffer interface (no DM conversions):
    ``(X, Y) = ev(x0, s, w, theta)`` with X (nx, chunk T), Y (ny, chunk T) views of its
    buffers.

    ``ev.into(x0, s, Y, w, theta)`` writes the chunk's outputs straight into ``Y`` (chunk,
    ny), a C-contiguous block of rows of the caller's own array (the run's log: no copy)."""

    def __init__(self, f: Any, nx: int, ny: int, chunk: int, trials: int) -> None:
        self._buf, self._eval = f.buffer()
        self._x = np.zeros(nx * trials)
        self._s = np.zeros(chunk * trials)
        nw = f.size1_in(2)
        # CasADi's column-major (rows, cols) is numpy's C-order (cols, rows)
        self._w = np.zeros((chunk * trials, nw))  # sensor noise per period (zeros: none)
        self._th = np.zeros((trials, f.size1_in(3)))  # each trial's numbers
        self._X = np.zeros((chunk * trials, nx))
        self._Y = np.zeros((chunk * trials, ny))
        self._buf.set_arg(0, self._x.data)
        self._buf.set_arg(1, self._s.data)
        self._buf.set_arg(2, self._w.reshape(-1).data)
        self._buf.set_arg(3, self._th.reshape(-1).data)
        self._buf.set_res(0, self._X.reshape(-1).data)
        self._buf.set_res(1, self._Y.reshape(-1).data)
        self._T = trials

    def __call__(self, x0: np.ndarray, s: np.ndarray, w: np.ndarray | None = None,
                 theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``w``: sensor noise (chunk T, nw), trial after trial (zeros when None);
        ``theta``: the numbers (ntheta, T) or (ntheta,) for every trial."""
        self._x[:] = np.asarray(x0).ravel(order="F")
        self._s[:] = np.tile(s, self._T) if self._T > 1 else s
        self._w[:] = 0.0 if w is None else w
        if theta is not None:
            th = np.asarray(theta, dtype=float)
            self._th[:] = th.T if th.ndim == 2 else th
        self._eval()
        return self._X.T, self._Y.T

    def into(self, x0: np.ndarray, s: np.ndarray, Y: np.ndarray,
             w: np.ndarray | None = None, theta: np.ndarray | None = None) -> np.ndarray:
        """One trial's chunk with its outputs written into ``Y`` (chunk, ny), its sensor
        noise ``w`` (chunk, nw; None: zeros) and its numbers ``theta`` (None: as last
        time); returns the state after the chunk's last period (a view of the buffer)."""
        if self._T != 1 or Y.shape != self._Y.shape or not Y.flags.c_contiguous:
            raise ValueError("into() needs one trial and a C-contiguous (chunk, ny) block")
        self._x[:] = x0
        self._s[:] = s
        self._w[:] = 0.0 if w is None else w
        if theta is not None:
            self._th[0] = theta
        self._buf.set_res(1, Y.reshape(-1).data)
        try:
            self._eval()
        finally:
            self._buf.set_res(1, self._Y.reshape(-1).data)
        return self._X[-1]

    def state(self, periods: int) -> np.ndarray:
        """The state after ``periods`` periods of the last one-trial call (a view)."""
        return self._X[periods - 1]


#: chunk functions and their callers shared by every loop of a structure in this process,
#: by (period key, length, C or VM[, trials, threads])
_CHUNKS: dict[tuple[Any, ...], Any] = {}
_EVALUATORS: dict[tuple[Any, ...], _Evaluator] = {}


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
              verbose: bool = True) -> CompiledLoop:
        par = parametric_period(setup, verbose=verbose)
        sc = setup.scenario
        periods = int(round(sc.sim.duration / sc.sim.dt_control))  # between N samples
        # in the VM a run shorter than one chunk is one chunk of its own periods, plus the
        # last sample's remainder of one; as C every run uses the one full chunk (compiled
        # once per structure) and keeps the rows it needs of a shorter one
        return cls(setup, par.layout, par.F,
                   int(chunk) if codegen else max(1, min(int(chunk), periods)), codegen,
                   period_numbers(setup), par.key)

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
            _CHUNKS[k] = _compile_c(f, True, f"{self.key}_{length}") if c else f
        return _CHUNKS[k]

    def _chunk_key(self, length: int) -> tuple[Any, ...]:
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
            self._one_trial(self._length(length))
        return self

    def _length(self, take: int) -> int:
        """The chunk that runs ``take`` periods: the full C chunk (its first rows kept), or
        a VM chunk of exactly ``take``."""
        return self.chunk if self.codegen else take

    def _one_trial(self, length: int) -> _Evaluator:
        k = (*self._chunk_key(length), 1, 1)
        if k not in _EVALUATORS:
            _EVALUATORS[k] = _Evaluator(self.chunk_fn(length), self.layout.nx,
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
                  length: int | None = None) -> _Evaluator:
        """A zero-copy caller of the chunk function (``length`` periods, the loop's chunk by
        default; mapped over ``trials``)."""
        length = self.chunk if length is None else int(length)
        f = self.chunk_fn(length) if trials == 1 else self.batch_fn(trials, threads, length)
        return _Evaluator(f, self.layout.nx, self.layout.ny, length, trials)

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
        """The whole trajectory of the setup (one trial), checked chunk by chunk."""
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
        scratch: np.ndarray | None = None
        status, error = "ok", None
        t_wall = time.perf_counter()
        k = 0
        try:
            for take in self.lengths():
                length = self._length(take)
                Y = buf[k:k + take]
                w = None if W is None else W[k:k + take]
                if length == take:
                    x_end = self._one_trial(take).into(x, s_chunk[:take] + k * S, Y, w,
                                                       self.theta)
                else:  # the full chunk into a scratch block, its first rows kept
                    if scratch is None:
                        scratch = np.empty((length, lay.ny))
                    if w is not None:
                        w = np.vstack([w, np.zeros((length - take, w.shape[1]))])
                    ev = self._one_trial(length)
                    ev.into(x, s_chunk + k * S, scratch, w, self.theta)
                    Y[:] = scratch[:take]
                    x_end = ev.state(take)
                fail = _first_failure(Y.T, sl, sc, setup)
                stop = take if fail is None else fail[0]
                log.count = k + stop
                if fail is not None:
                    status, error = "failed", fail[1]
                    break
                x = x_end.copy()
                k += take
                if progress:
                    progress_line(sc.name, min(k, N) - 1, N, t_wall)
        except KeyboardInterrupt:
            status, error = "interrupted", "KeyboardInterrupt"
        buf[log.count:] = np.nan  # nothing past the last kept sample is a result
        wall = time.perf_counter() - t_wall
        if progress:
            print("", file=sys.stderr)
        from pin_dem.sim.evaluation.outcome import with_outcome

        return with_outcome(RunResult(setup, log, status, error, wall))


def _first_failure(Y: np.ndarray, sl: dict[str, slice], sc: Scenario,
                   setup: Setup) -> tuple[int, str] | None:
    """(number of samples to keep, error) at the first failing sample of a chunk, or None.

    As :func:`sim.loop.run.simulate`: a singular nominal Jacobian or a non-finite torque stops the
    controller before the sample is logged; non-finite state, drift and a near-singular plant
    Jacobian stop after it is logged, and so does a one-sided contact that would pull
    (``[contact] unilateral``: lambda below ``-pull_tolerance``, :class:`ContactLost`), in
    the Python loop's order (non-finite, drift, pull, singular)."""
    tol = setup.nominal.singular_tol
    pull_tol = -sc.contact.pull_tolerance if sc.contact.unilateral else -math.inf
    # the usual chunk passes every check: one reduction per check on the (samples, ny) rows
    # (a NaN fails each comparison, so it always takes the exact search below)
    Yc = Y.T
    if (np.isfinite(Yc[:, sl["tau"]]).all() and np.isfinite(Yc[:, sl["q"]]).all()
            and np.abs(Yc[:, sl["phi"]]).max() <= sc.sim.max_constraint_violation
            and Yc[:, sl["lam"]].min() >= pull_tol
            and Yc[:, sl["ratio_nominal"].start].min() >= tol
            and Yc[:, sl["ratio"].start].min() >= sc.sim.min_hadamard):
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
            exc = SingularConfigurationError(q[:, k], float(det_nom[k]), float(rn[k]), tol)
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
        key = (*loop._chunk_key(take), T, threads)
        if key not in _EVALUATORS:  # the mapped function, built once per shape
            _EVALUATORS[key] = loop.evaluator(T, threads, take)
        X, _ = _EVALUATORS[key](x, np.arange(k, k + take) * float(S), None, th)
        x = X.reshape(nx, T, take)[:, :, take - 1].copy()
        k += take
    return x
