"""The simulation layer: plants, the closed loop, scenarios, metrics, figures and the
``pin-dem`` command, grouped by role (``setup``, ``loop``, ``plants``, ``evaluation``,
``reporting``, ``studies``, ``campaign``, ``tune``, ``viz``, ``bench``, ``cli``).

The names a script needs most are importable from here::

    from pin_dem.sim import load_scenario, simulate, compute_metrics, write_run

They are loaded on first use (importing :mod:`pin_dem.sim` alone stays cheap, and a backend
module never pulls in the dispatcher).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pin_dem.sim.evaluation.metrics import compute_metrics
    from pin_dem.sim.loop.run import simulate
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.setup.build import build
    from pin_dem.sim.setup.scenario import Scenario, load_scenario

#: public name -> the module that defines it
_EXPORTS = {
    "simulate": "pin_dem.sim.loop.run",
    "load_scenario": "pin_dem.sim.setup.scenario",
    "Scenario": "pin_dem.sim.setup.scenario",
    "build": "pin_dem.sim.setup.build",
    "compute_metrics": "pin_dem.sim.evaluation.metrics",
    "write_run": "pin_dem.sim.reporting.outputs",
}

__all__ = ["Scenario", "build", "compute_metrics", "load_scenario", "simulate", "write_run"]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pin_dem.sim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
