"""Pinocchio's own algorithms on CasADi symbols: a robot structure's dynamics terms as a
``casadi.Function`` of the configuration, the velocity and the model's parameters, generated
once per structure and cached (the ``[fast]`` extra).

No pip wheel ships the Python module ``pinocchio.casadi``, but the ``pin`` wheel ships
Pinocchio's headers with ``pinocchio/autodiff/casadi.hpp`` (the algorithms templated on
``casadi::SX``). A small C++ program (``casadi_gen/generator.cpp``) is compiled once per
machine against those headers, the ``casadi`` wheel's headers and ``libcasadi``, and Eigen's
headers from ``cmeel-eigen``. It reads a kinematic tree (:func:`model_text`), rebuilds it
with ``addJoint`` / ``appendBodyToJoint`` / ``addFrame``, makes every joint placement, body
inertia and the frame placement a symbol, runs ``crba``, ``nonLinearEffects``,
``computeJointJacobians`` and the frame algorithms on symbols and saves

``terms(q, v, theta) -> (M, nle, pos, rot, J, acc, C, dJ)``

M(q) [kg m^2] (symmetric), nle = C(q, v) v [N m] (gravity is zero), and for one frame its
position [m], rotation, LOCAL_WORLD_ALIGNED Jacobian [linear; angular] and classical
acceleration at qddot = 0 [linear; angular] (the drift Jdot v) [m/s^2, rad/s^2]; C the
Coriolis matrix and dJ the frame Jacobian's time variation. ``theta`` (:func:`model_params`)
holds per joint the placement (R row-major, t [m]) and the inertia (m [kg], centre of mass
[m], Ixx Ixy Iyy Ixz Iyz Izz [kg m^2] about it), then the frame's placement: one function
serves every model of a structure (joint types, parents, axes, the frame's joint:
:func:`model_structure`), e.g. every trial of a campaign that draws masses and lengths.

Cache: ``$PIN_DEM_CACHE`` or ``~/.cache/pin-dem``. The generator binary is keyed by its source
and the pin / casadi versions, a structure's terms by the hash of :func:`model_structure` and
the generator key (on disk, and in memory per process).

Beside the terms the generator writes the structure's configuration-space maps,
``lie(q, omega) -> (integrate(q, omega), dIntegrate(q, omega, ARG1))`` (:func:`structure_lie`:
Pinocchio's ``integrate`` on the free-flyer's quaternion and the planar root's (cos, sin), the
right Jacobian w.r.t. the increment), which the compiled free-floating SM plant integrates
with (:mod:`sim.loop.compiled.sm_period`).
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import PinDemError

_SOURCE = Path(__file__).with_name("casadi_gen") / "generator.cpp"
_DEFINES = ["-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
            "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"]
_JOINTS = {"JointModelRX": "RX", "JointModelRY": "RY", "JointModelRZ": "RZ",
           "JointModelRevoluteUnaligned": "RU", "JointModelSphericalZYX": "SZYX",
           "JointModelPlanar": "PL", "JointModelFreeFlyer": "FF"}


class CompiledPathUnavailable(PinDemError):
    """The compiled path cannot run here (extra not installed, no C++ compiler, a build or
    model the generator does not support); the message says why in one line."""


def cache_dir() -> Path:
    """``$PIN_DEM_CACHE`` or ``~/.cache/pin-dem`` (created). Raises
    :class:`CompiledPathUnavailable` naming the variable when it cannot be used."""
    env = os.environ.get("PIN_DEM_CACHE")
    d = Path(env or Path.home() / ".cache" / "pin-dem")
    where = f"PIN_DEM_CACHE={env}" if env else f"the cache folder {d} (set PIN_DEM_CACHE)"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = "is a file" if d.is_file() else (exc.strerror or str(exc))
        raise CompiledPathUnavailable(f"{where}: {reason}; give a writable folder") from None
    if not os.access(d, os.W_OK | os.X_OK):
        raise CompiledPathUnavailable(f"{where}: not writable; give a writable folder")
    return d


def _casadi() -> Any:
    try:
        import casadi
    except ImportError:
        from .install import install_hint

        raise CompiledPathUnavailable(
            f"casadi is not installed ({install_hint('fast')})") from None
    return casadi


def _prefixes() -> tuple[Path, Path]:
    """(cmeel prefix with Pinocchio's and Eigen's headers, casadi package folder)."""
    casadi = _casadi()
    cas = Path(casadi.__file__).parent
    prefix = Path(pin.__file__).resolve()
    while prefix.name and not (prefix / "cmeel.prefix").is_dir():
        prefix = prefix.parent
    cm = prefix / "cmeel.prefix"
    if not (cm / "include" / "pinocchio" / "autodiff" / "casadi.hpp").is_file():
        raise CompiledPathUnavailable("the pin wheel's C++ headers (cmeel.prefix/include/"
                                      "pinocchio/autodiff/casadi.hpp) were not found")
    if not (cm / "include" / "eigen3" / "Eigen").is_dir():
        raise CompiledPathUnavailable("Eigen's headers are missing (pip install cmeel-eigen)")
    if not (cas / "include" / "casadi" / "casadi.hpp").is_file():
        raise CompiledPathUnavailable("the casadi wheel has no C++ headers")
    return cm, cas


@functools.lru_cache(maxsize=1)
def generator_key() -> str:
    """Hash of the generator source, the pin and casadi versions and the compiler."""
    h = hashlib.sha256(_SOURCE.read_bytes())
    for dist in ("pin", "casadi", "cmeel-eigen"):
        try:
            h.update(f"{dist}={metadata.version(dist)};".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist}=?;".encode())
    h.update(" ".join(_DEFINES).encode())
    return h.hexdigest()[:16]


@contextlib.contextmanager
def _lock(path: Path, what: str = "", verbose: bool = True) -> Iterator[None]:
    """An exclusive file lock (two processes never build the same thing at once); says on
    stderr when it waits for another process to release it."""
    with open(path, "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if verbose:
                print(f"pin-dem: waiting for another process building {what or path} (lock "
                      f"{path}; up to a few minutes)", file=sys.stderr, flush=True)
            fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def generator_path(build: bool = True, verbose: bool = True) -> Path:
    """The generator binary, built into the cache on first use (2-3 min of CPU and 3.9 GB of
    memory at -O1). Raises :class:`CompiledPathUnavailable`."""
    key = generator_key()
    d = cache_dir() / f"generator-{key}"
    exe = d / "pin_dem_casadi_gen"
    if exe.is_file():
        return exe
    if not build:
        raise CompiledPathUnavailable(f"the term generator is not built ({exe})")
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if cxx is None:
        raise CompiledPathUnavailable("no C++ compiler (g++) to build the term generator")
    cm, cas = _prefixes()
    d.mkdir(parents=True, exist_ok=True)
    with _lock(d / ".lock", "the CasADi term generator", verbose):
        if exe.is_file():
            return exe
        tmp = d / f"pin_dem_casadi_gen.{os.getpid()}.tmp"
        cmd = [cxx, "-std=c++17", "-O1", *_DEFINES, f"-I{cm / 'include'}",
               f"-I{cm / 'include' / 'eigen3'}", f"-I{cas / 'include'}", str(_SOURCE),
               "-o", str(tmp), f"-L{cas}", "-lcasadi", f"-Wl,-rpath,{cas}"]
        if verbose:
            print("pin-dem: building the CasADi term generator once (2-3 min of CPU, 4 GB "
                  f"of memory) into {d}", file=sys.stderr, flush=True)
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            (d / "build.log").write_text(proc.stderr)
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), "")
            raise CompiledPathUnavailable(f"building the term generator failed: {first[:200]} "
                                          f"(log: {d / 'build.log'})")
        tmp.replace(exe)
    return exe


def _num(x: Any) -> str:
    return " ".join(repr(float(a)) for a in np.asarray(x, dtype=float).ravel())


def _joint_kind(jm: Any) -> str:
    """The generator's name of a joint model's type (``CompiledPathUnavailable`` if none)."""
    kind = _JOINTS.get(jm.shortname())
    if kind is None:
        raise CompiledPathUnavailable(f"joint type {jm.shortname()} is not supported by "
                                      "the term generator")
    return kind


def model_text(model: pin.Model, frame: int) -> str:
    """The kinematic tree of ``model`` and frame ``frame`` as the generator reads it: per
    joint its type, parent, placement (R row-major, t) and inertia (m, com, Ixx Ixy Iyy Ixz
    Iyz Izz about the com); then the frame's parent joint and placement. Exact decimal
    round-trip of every number (``repr``)."""
    if np.any(np.asarray(model.gravity.linear) != 0.0):
        raise CompiledPathUnavailable("the generator assumes zero gravity")
    lines = ["pin-dem-model 1", f"joints {model.njoints - 1}"]
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind = _joint_kind(jm)
        M, Y = model.jointPlacements[i], model.inertias[i]
        In = np.asarray(Y.inertia)
        sym6 = [In[0, 0], In[0, 1], In[1, 1], In[0, 2], In[1, 2], In[2, 2]]
        row = (f"joint {kind} {model.parents[i]} {_num(M.rotation)} {_num(M.translation)} "
               f"{_num(Y.mass)} {_num(Y.lever)} {_num(sym6)}")
        if kind == "RU":
            row += " " + _num(jm.extract().axis)
        lines.append(row)
    f = model.frames[frame]
    lines.append(f"frame {f.parentJoint} {_num(f.placement.rotation)} "
                 f"{_num(f.placement.translation)}")
    return "\n".join(lines) + "\n"


def model_structure(model: pin.Model, frame: int) -> str:
    """What shapes the generated terms (:func:`model_text` without its numbers): per joint
    its type, parent and (unaligned revolute) axis, then the frame's parent joint."""
    if np.any(np.asarray(model.gravity.linear) != 0.0):
        raise CompiledPathUnavailable("the generator assumes zero gravity")
    lines = [f"joints {model.njoints - 1}"]
    for i in range(1, model.njoints):
        jm = model.joints[i]
        kind = _joint_kind(jm)
        row = f"joint {kind} {model.parents[i]}"
        if kind == "RU":
            row += " " + _num(jm.extract().axis)
        lines.append(row)
    lines.append(f"frame {model.frames[frame].parentJoint}")
    return "\n".join(lines) + "\n"


def rotation_entries(njoints: int) -> np.ndarray:
    """Indices of :func:`model_params` that hold rotations (the joints' placements and the
    frame's): fixed by a structure (:mod:`sim.loop.compiled.period` keys on their values)."""
    return np.concatenate([22 * j + np.arange(9) for j in range(njoints + 1)])


def model_params(model: pin.Model, frame: int) -> np.ndarray:
    """``theta`` of the generated terms (module doc): 22 numbers per joint (placement R
    row-major, t [m]; mass [kg], centre of mass [m], Ixx Ixy Iyy Ixz Iyz Izz [kg m^2]), then
    the frame placement (R row-major, t [m])."""
    nj = model.njoints - 1
    out = np.empty(22 * nj + 12)
    for i in range(1, model.njoints):  # filled in place: a campaign reads it per trial
        M, Y = model.jointPlacements[i], model.inertias[i]
        o = 22 * (i - 1)
        out[o:o + 9] = M.rotation.ravel()
        out[o + 9:o + 12] = M.translation
        out[o + 12] = Y.mass
        out[o + 13:o + 16] = Y.lever
        out[o + 16:o + 22] = Y.inertia[_SYM6]
    f = model.frames[frame].placement
    out[22 * nj:22 * nj + 9] = f.rotation.ravel()
    out[22 * nj + 9:] = f.translation
    return out


#: the entries Ixx Ixy Iyy Ixz Iyz Izz of a 3 x 3 inertia
_SYM6 = (np.array([0, 0, 1, 0, 1, 2]), np.array([0, 1, 1, 2, 2, 2]))


def n_model_params(model: pin.Model) -> int:
    """The length of :func:`model_params` of ``model``."""
    return 22 * (model.njoints - 1) + 12


def model_key(model: pin.Model, frame: int) -> str:
    """Content hash of a structure's terms (:func:`model_structure` and generator)."""
    h = hashlib.sha256(model_structure(model, frame).encode())
    h.update(generator_key().encode())
    return h.hexdigest()[:24]


#: terms and lie functions loaded in this process, by :func:`model_key` (and "lie")
_LOADED: dict[str, Any] = {}


def _generated(model: pin.Model, frame: int, verbose: bool) -> tuple[Path, Path]:
    """(terms file, lie file) of the structure of ``model`` in the disk cache, generated now
    when either is missing."""
    key = model_key(model, frame)
    d = cache_dir() / "terms"
    d.mkdir(parents=True, exist_ok=True)
    out, lie = d / f"{key}.casadi", d / f"{key}.lie.casadi"
    if not (out.is_file() and lie.is_file()):
        text = model_text(model, frame)
        exe = generator_path(verbose=verbose)
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            src, dst = Path(tmp) / "model.txt", Path(tmp) / "terms.casadi"
            dst_lie = Path(tmp) / "lie.casadi"
            src.write_text(text)
            # this environment's libcasadi first (the binary's rpath names the venv that
            # built it, which may be gone; the key pins the casadi version)
            _, cas = _prefixes()
            env = dict(os.environ)
            env["LD_LIBRARY_PATH"] = os.pathsep.join(
                [str(cas)] + ([env["LD_LIBRARY_PATH"]] if env.get("LD_LIBRARY_PATH") else []))
            proc = subprocess.run([str(exe), str(src), str(dst), str(dst_lie)],
                                  capture_output=True, text=True, env=env)
            if proc.returncode != 0:
                raise CompiledPathUnavailable(f"term generation failed: "
                                              f"{proc.stderr.strip()[:200]}")
            (d / f"{key}.txt").write_text(model_structure(model, frame))
            dst_lie.replace(lie)
            dst.replace(out)
    return out, lie


def structure_terms(model: pin.Model, frame: int, verbose: bool = True) -> Any:
    """``terms(q, v, theta) -> (M, nle, pos, rot, J, acc, C, dJ)`` of the structure of
    ``model`` (module doc) as a ``casadi.Function``, from memory, the disk cache or
    generated now."""
    casadi = _casadi()
    key = model_key(model, frame)
    if key in _LOADED:
        return _LOADED[key]
    out, _ = _generated(model, frame, verbose)
    f = casadi.Function.load(str(out))
    _LOADED[key] = f
    return f


def structure_lie(model: pin.Model, frame: int, verbose: bool = True) -> Any:
    """``lie(q, omega) -> (q_next, Jr)`` of the structure of ``model``: Pinocchio's
    ``integrate(model, q, omega)`` and ``dIntegrate(model, q, omega, ARG1)`` on symbols (module
    doc), from memory, the disk cache or generated now."""
    casadi = _casadi()
    key = model_key(model, frame) + ":lie"
    if key in _LOADED:
        return _LOADED[key]
    _, lie = _generated(model, frame, verbose)
    f = casadi.Function.load(str(lie))
    _LOADED[key] = f
    return f


def model_terms(model: pin.Model, frame: int, verbose: bool = True) -> Any:
    """``terms(q, v) -> (M, nle, pos, rot, J, acc, C, dJ)`` of ``model`` itself: the
    structure's terms (:func:`structure_terms`) at this model's :func:`model_params`."""
    casadi = _casadi()
    f = structure_terms(model, frame, verbose)
    q = casadi.SX.sym("q", model.nq)
    v = casadi.SX.sym("v", model.nv)
    out = f(q=q, v=v, theta=casadi.DM(model_params(model, frame)))
    names = list(f.name_out())
    return casadi.Function("terms", [q, v], [out[k] for k in names], ["q", "v"], names)
