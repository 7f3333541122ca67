"""The compiled chunk as native code and its caller: the generated C of a CasADi function
compiled with ``cc`` (:data:`CFLAGS`) and cached on disk, and a zero-copy caller through
CasADi's buffer interface (no DM conversions)."""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.casadi_terms import CompiledPathUnavailable, cache_dir

#: the C compiler's flags: ``-fno-math-errno`` lets sqrt be one instruction instead of a libm
#: call that sets errno (the same correctly rounded result; 6 % less time per period of the
#: paper's DEM, measured); ``-fno-semantic-interposition`` lets the compiler inline the
#: generated code's own helpers (``casadi_sq``, ``casadi_copy``), which ``-fPIC`` otherwise
#: calls through the PLT (the same results bit for bit; about 10 % less time per period of
#: the paper's DEM, measured: 1.01 -> 0.91 us); no ``-march`` (the cached .so may be loaded on
#: another machine of a cluster; its fused multiply-adds would also change the rounding) and
#: no ``-ffast-math`` (it would change the results)
CFLAGS = ("-O3", "-fno-math-errno", "-fno-semantic-interposition")
#: generated C of more lines than this is compiled with ``-O1`` in place of ``-O3``: on a
#: large straight-line file (the arms' periods: 40 000 lines for the UR5's) gcc's ``-O3``
#: takes about three times as long (13 s against 4.5 s for the UR5's chunk) for no faster
#: code (19.0 us per period either way), while a small file gains (0.90 against 0.97 us on the
#: paper's DEM). Both give the same results bit for bit (no ``-ffast-math``, no ``-march``:
#: neither reassociates nor fuses a floating-point operation), measured on both.
LARGE_LINES = 15_000
#: in the cached file's name: a change of flags (or of the rule above) compiles again
_FLAGS_TAG = hashlib.sha256(f"{' '.join(CFLAGS)} -O1>{LARGE_LINES}".encode()).hexdigest()[:6]


def cflags(source: Path) -> tuple[str, ...]:
    """:data:`CFLAGS` for the generated C file ``source``, ``-O1`` in place of ``-O3`` when it
    has more than :data:`LARGE_LINES` lines."""
    with open(source, "rb") as fh:
        lines = sum(1 for _ in fh)
    if lines <= LARGE_LINES:
        return CFLAGS
    return tuple("-O1" if f == "-O3" else f for f in CFLAGS)


def _c_compiler() -> str:
    wanted = os.environ.get("CC")
    cc = shutil.which(wanted) if wanted else shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise CompiledPathUnavailable(f"no C compiler ({'CC=' + wanted if wanted else 'gcc'}) "
                                      "for the generated C")
    return cc


def _shared_library(stem: str, write: Callable[[str], str], verbose: bool,
                    what: str = "the closed-loop period") -> Path:
    """The cached library ``$PIN_DEM_CACHE/periods/{stem}_{flags tag}.so``, compiled now when
    absent from the C file ``write(stem)`` writes in the current (a fresh temporary)
    directory and names."""
    cc = _c_compiler()
    d = cache_dir() / "periods"
    d.mkdir(parents=True, exist_ok=True)
    so = d / f"{stem}_{_FLAGS_TAG}.so"
    if so.is_file():
        return so
    t0 = time.perf_counter()
    cwd = os.getcwd()
    tmp = d / f"tmp_{stem}_{os.getpid()}"
    tmp.mkdir(exist_ok=True)
    try:
        os.chdir(tmp)
        src = tmp / write(stem)
    finally:
        os.chdir(cwd)
    out = tmp / so.name
    proc = subprocess.run([cc, *cflags(src), "-shared", "-fPIC", str(src), "-o", str(out),
                           "-lm"], capture_output=True, text=True)
    if proc.returncode != 0:
        raise CompiledPathUnavailable(f"compiling the generated C failed: "
                                      f"{proc.stderr.strip()[:200]}")
    out.replace(so)
    shutil.rmtree(tmp, ignore_errors=True)
    if verbose:
        print(f"pin-dem: compiled {what} to C in {time.perf_counter() - t0:.1f} s (once per "
              f"robot structure and controller, cached in {d})", file=sys.stderr)
    return so


def compile_c(F: Any, verbose: bool, key: str | None = None) -> Any:
    """``F`` as generated C compiled with ``cc`` and :func:`cflags`, cached on disk by ``key`` (a
    structure's :func:`~sim.loop.compiled.cache.period_key` and the chunk length) or by the
    function's content."""
    key = key or hashlib.sha256(F.serialize().encode()).hexdigest()[:24]

    def write(stem: str) -> str:
        F.generate(f"{stem}.c")
        return f"{stem}.c"

    return ca.external(F.name(), str(_shared_library(f"{F.name()}_{key}", write, verbose)))


#: the loop around the generated period (:class:`PeriodLoop`): period k reads the state the
#: period before wrote (x0 for the first), its own s and w, the one theta, and writes its
#: state and its log row straight into the caller's rows k of X and Y
_LOOP_C = """
int pin_dem_period_loop(const casadi_real* x0, const casadi_real* s, const casadi_real* w,
                        const casadi_real* theta, casadi_real* X, casadi_real* Y, long n) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real work[{sz_w}];
  long k;
  for (k = 0; k < n; ++k) {{
    arg[0] = k ? X + (k - 1) * {nx} : x0;
    arg[1] = s + k;
    arg[2] = w + k * {nw};
    arg[3] = theta;
    res[0] = X + k * {nx};
    res[1] = Y + k * {ny};
    if ({period}(arg, res, iw, work, 0)) return 1;
  }}
  return 0;
}}
"""


class PeriodLoop:
    """The structure's period ``F(x, s, w, theta) -> (x_next, y)`` as generated C with a plain
    C loop around it (:data:`_LOOP_C`), called through ctypes: ``n`` periods write their
    states and log rows straight into the caller's arrays, ``theta`` passed by address.

    This replaces CasADi's ``mapaccum`` of the period in the compiled runs: its generated
    code copies ``theta`` once per period into a (ntheta, chunk) block (1.4 MB per 500-period
    chunk of the paper's DEM) and copies each output once per level of its nesting. The
    period's own code is the same, so are the results, bit for bit (tested); the period costs
    about 0.74 us against 1.0-1.1 us (the paper's DEM, measured on 500-period calls)."""

    def __init__(self, F: Any, key: str, verbose: bool = True) -> None:
        if F.n_in() != 4 or F.n_out() != 2 or not all(
                F.sparsity_in(i).is_dense() for i in range(4)) or not all(
                F.sparsity_out(i).is_dense() for i in range(2)):
            raise CompiledPathUnavailable("the period loop needs F(x, s, w, theta) -> "
                                          "(x_next, y), all dense")
        self.nx, self.nw, self.ny = F.size1_in(0), F.size1_in(2), F.size1_out(1)
        self.ntheta = F.size1_in(3)
        name = F.name()
        fmt = {"period": name, "sz_arg": max(F.sz_arg(), 4), "sz_res": max(F.sz_res(), 2),
               "sz_iw": max(F.sz_iw(), 1), "sz_w": max(F.sz_w(), 1), "nx": self.nx,
               "nw": self.nw, "ny": self.ny}

        def write(stem: str) -> str:
            # one file, the period's code then the loop: :func:`cflags` counts its lines
            F.generate(f"{name}.c")
            with open(f"{name}.c") as src, open(f"{stem}.c", "w") as fh:
                fh.write(src.read())
                fh.write(_LOOP_C.format(**fmt))
            return f"{stem}.c"

        lib = ctypes.CDLL(str(_shared_library(f"loop_{key}", write, verbose)))
        fn = lib.pin_dem_period_loop
        fn.argtypes = [ctypes.c_void_p] * 6 + [ctypes.c_long]
        fn.restype = ctypes.c_int
        self._fn = fn
        self._lib = lib  # kept alive with the function

    def __call__(self, x0: np.ndarray, s: np.ndarray, w: np.ndarray, theta: np.ndarray,
                 X: np.ndarray, Y: np.ndarray) -> None:
        """``len(s)`` periods from ``x0`` (nx,): states into ``X`` (>= n, nx), log rows into
        ``Y`` (n, ny), ``w`` (>= n, nw), ``theta`` (ntheta,); every array C-contiguous
        float64 (checked)."""
        n = len(s)
        for a, shape in ((x0, (self.nx,)), (theta, (self.ntheta,))):
            if a.shape != shape:
                raise ValueError(f"expected shape {shape}, got {a.shape}")
        for a, cols in ((w, self.nw), (X, self.nx), (Y, self.ny)):
            if a.ndim != 2 or a.shape[1] != cols or a.shape[0] < n:
                raise ValueError(f"expected at least ({n}, {cols}), got {a.shape}")
        for a in (x0, s, w, theta, X, Y):
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError("the period loop takes C-contiguous float64 arrays")
        if Y.shape[0] != n:
            raise ValueError(f"Y must have {n} rows, got {Y.shape[0]}")
        if self._fn(x0.ctypes.data, s.ctypes.data, w.ctypes.data, theta.ctypes.data,
                    X.ctypes.data, Y.ctypes.data, n):
            raise RuntimeError("the generated period returned an error")


class LoopEvaluator:
    """:class:`Evaluator`'s one-trial ``into`` and ``state`` on a :class:`PeriodLoop`: any
    number of periods up to ``capacity`` per call (a run's remainder too), no copy of the
    outputs. The C runs without the GIL (ctypes releases it), so the state buffer is one per
    thread: runs of one structure in several threads of a process (a threaded dask worker)
    never share it."""

    def __init__(self, loop: PeriodLoop, capacity: int) -> None:
        self._loop = loop
        self._capacity = int(capacity)
        self._w0 = np.zeros((capacity, loop.nw))  # no sensor noise (read only)
        self._w0.setflags(write=False)
        self._local = threading.local()

    def _states(self) -> np.ndarray:
        X = getattr(self._local, "X", None)
        if X is None:
            X = self._local.X = np.zeros((self._capacity, self._loop.nx))
        return X

    def into(self, x0: np.ndarray, s: np.ndarray, Y: np.ndarray,
             w: np.ndarray | None = None, theta: np.ndarray | None = None) -> np.ndarray:
        """``len(Y)`` periods with their log rows written into ``Y`` (n, ny) (a C-contiguous
        block of the caller's rows), the sensor noise ``w`` (n, nw; None: zeros) and the
        numbers ``theta``; returns the state after the last period (a view of this thread's
        buffer)."""
        n = Y.shape[0]
        if theta is None:
            raise ValueError("the period loop needs theta on every call")
        if n > self._capacity:
            raise ValueError(f"{n} periods exceed the loop's {self._capacity}")
        X = self._states()
        self._loop(np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(s, dtype=float),
                   self._w0 if w is None else np.ascontiguousarray(w, dtype=float),
                   np.ascontiguousarray(theta, dtype=float), X, Y)
        return X[n - 1]

    def state(self, periods: int) -> np.ndarray:
        """The state after ``periods`` periods of this thread's last call (a view)."""
        return self._states()[periods - 1]


class Evaluator:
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
