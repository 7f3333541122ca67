"""The compiled batch path (``pip install 'pin-dem[fast]'``): the whole closed loop of a DEM
scenario as one CasADi function per control period, built on Pinocchio's own algorithms
(:mod:`pin_dem.casadi_terms`), run over whole trajectories in chunks (CasADi VM or generated
C) and over many trials at once. The function takes the setup's numbers (masses, lengths,
gains, disturbance, surface: :mod:`sim.loop.compiled.numbers`) as an input, so it is built once per
robot structure and controller kind and cached in memory and on disk
(:mod:`sim.loop.compiled.cache`).
:func:`sim.loop.run.simulate` dispatches here with ``backend="auto"`` (the default),
``"compiled"`` or ``"compiled-c"``."""

from __future__ import annotations

import sys
from typing import Any

from pin_dem.casadi_terms import CompiledPathUnavailable

__all__ = ["CompiledPathUnavailable", "auto_backend", "available", "c_compiler",
           "try_compiled"]


def available() -> str | None:
    """None when the extra is installed, else why not (one line)."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        from pin_dem.install import install_hint

        return f"casadi is not installed ({install_hint('fast')})"
    return None


def auto_backend(setup: Any) -> tuple[str, str]:
    """(the backend ``simulate(backend="auto")`` runs, why not generated C): ``compiled-c``
    with the extra, a C compiler and a compiled scenario; ``compiled`` (CasADi's VM) without
    the compiler; ``python`` otherwise. Says on stderr why a scenario is not compiled (the
    extra missing is silent: the Python loop is then the installed choice)."""
    why = available()
    if why is not None:
        return "python", why
    why = _unsupported(setup)
    if why is not None:
        why = f"not compiled: {why}"
        print(f"pin-dem: compiled backend unavailable ({why}); running the Python loop",
              file=sys.stderr)
        return "python", why
    if c_compiler() is not None:
        return "compiled-c", ""
    return "compiled", "no C compiler for the generated C: CasADi's virtual machine"


#: the C compiler found, by (CC, PATH): looked up once per process and environment
_COMPILERS: dict[tuple[str | None, str | None], str | None] = {}


def c_compiler() -> str | None:
    """The path of ``$CC`` (``gcc``, else ``cc``, when unset) on ``PATH``, or None; looked up
    once per value of the two variables."""
    import os

    wanted, path = os.environ.get("CC"), os.environ.get("PATH")
    key = (wanted, path)
    if key not in _COMPILERS:
        import shutil

        _COMPILERS[key] = shutil.which(wanted) if wanted \
            else shutil.which("gcc") or shutil.which("cc")
    return _COMPILERS[key]


def _unsupported(setup: Any) -> str | None:
    """Why ``setup`` does not run compiled: the MuJoCo plant with the compiled controller
    (:mod:`sim.loop.compiled.mujoco_loop`), every other plant as the compiled period."""
    if setup.scenario.plant_kind == "mujoco":
        from pin_dem.sim.loop.compiled.mujoco_loop import mujoco_unsupported

        return mujoco_unsupported(setup)
    from pin_dem.sim.loop.compiled.period import unsupported

    return unsupported(setup)


def _build_loop(setup: Any, codegen: bool, pristine: bool = False) -> Any:
    """The compiled loop of ``setup``: the MuJoCo loop or the compiled period's
    (``pristine``: the setup is as built, :meth:`CompiledLoop.build`)."""
    if setup.scenario.plant_kind == "mujoco":
        from pin_dem.sim.loop.compiled.mujoco_loop import MuJoCoLoop

        return MuJoCoLoop.build(setup, codegen=codegen)
    from pin_dem.sim.loop.compiled.loop import CompiledLoop

    loop = CompiledLoop.build(setup, codegen=codegen, pristine=pristine)
    if codegen:
        loop.prepare()
    return loop


def try_compiled(setup: Any, progress: bool = False, codegen: bool = False,
                 noted: bool = False, pristine: bool = False) -> Any:
    """The run on the compiled path, or None after one stderr line saying why not (the
    caller then runs the Python loop). ``noted``: ``(run or None, note)``, the note saying
    why the run is not on the path asked for ("" when it is). ``pristine``: ``setup`` is as
    :func:`sim.setup.build.build` made it, changed by nobody since (its models' numbers are
    then its model part's, computed once)."""
    note = ""
    why = available()
    if why is None:
        try:
            if codegen:
                try:
                    loop = _build_loop(setup, True, pristine)
                except CompiledPathUnavailable as exc:
                    if str(exc).startswith("not compiled"):
                        raise
                    loop = _build_loop(setup, False, pristine)
                    note = f"generated C unavailable ({exc}); CasADi's virtual machine"
                    print(f"pin-dem: generated C unavailable ({exc}); running the compiled "
                          "period in CasADi's virtual machine", file=sys.stderr)
            else:
                loop = _build_loop(setup, False, pristine)
            res = loop.run(progress)
            res.backend = "compiled-c" if loop.codegen else "compiled"
            return (res, note) if noted else res
        except CompiledPathUnavailable as exc:
            why = str(exc)
    print(f"pin-dem: compiled backend unavailable ({why}); running the Python loop",
          file=sys.stderr)
    return (None, why) if noted else None
