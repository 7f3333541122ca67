"""The compiled batch path (``pip install 'pin-dem[fast]'``): the whole closed loop of a DEM
scenario as one CasADi function per control period, built on Pinocchio's own algorithms
(:mod:`pin_dem.casadi_terms`), run over whole trajectories in chunks (CasADi VM or generated
C) and over many trials at once. :func:`sim.run.simulate` dispatches here with
``backend="compiled"``."""

from __future__ import annotations

import sys
from typing import Any

from pin_dem.casadi_terms import CompiledPathUnavailable

__all__ = ["CompiledPathUnavailable", "available", "try_compiled"]


def available() -> str | None:
    """None when the extra is installed, else why not (one line)."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        from pin_dem.install import install_hint

        return f"casadi is not installed ({install_hint('fast')})"
    return None


def try_compiled(setup: Any, progress: bool = False, codegen: bool = False) -> Any:
    """The run on the compiled path, or None after one stderr line saying why not (the
    caller then runs the Python loop)."""
    why = available()
    if why is None:
        from .loop import CompiledLoop
        try:
            loop = CompiledLoop.build(setup, codegen=False)
            if codegen:
                try:
                    loop.codegen = True
                    loop.prepare()
                except CompiledPathUnavailable as exc:
                    loop.use_vm()
                    print(f"pin-dem: generated C unavailable ({exc}); running the compiled "
                          "period in CasADi's virtual machine", file=sys.stderr)
            return loop.run(progress)
        except CompiledPathUnavailable as exc:
            why = str(exc)
    print(f"pin-dem: compiled backend unavailable ({why}); running the Python loop",
          file=sys.stderr)
    return None
