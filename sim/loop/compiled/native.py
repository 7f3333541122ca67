"""The compiled chunk as native code and its caller: the generated C of a CasADi function
compiled with ``cc`` (:data:`CFLAGS`) and cached on disk, and a zero-copy caller through
CasADi's buffer interface (no DM conversions)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import time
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


def compile_c(F: Any, verbose: bool, key: str | None = None) -> Any:
    """``F`` as generated C compiled with ``cc`` and :func:`cflags`, cached on disk by ``key`` (a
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
    so = d / f"{F.name()}_{key}_{_FLAGS_TAG}.so"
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
        proc = subprocess.run([cc, *cflags(src), "-shared", "-fPIC", str(src), "-o", str(out),
                               "-lm"], capture_output=True, text=True)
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
