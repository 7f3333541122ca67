"""Playback of a run in meshcat: the DEM and the SM it stands for, side by side.

Needs the ``viz`` extra (meshcat: ``pip install "pin-dem[viz]"``, or ``pip install -e ".[viz]"``
in a source checkout). Modules:

- :mod:`sim.viz.replay`: a run directory -> per-frame body placements of the DEM and the SM,
  end-effector, reference point and contact force (no meshcat needed);
- :mod:`sim.viz.scene`: the geometry (primitives only) and its per-frame transforms;
- :mod:`sim.viz.recording`: an offline meshcat window, whose ``static_html`` is the
  self-contained animation (no server, no network);
- :mod:`sim.viz.server`: the meshcat server bound to one address (127.0.0.1 by default),
  run as a child process that dies with its parent;
- :mod:`sim.viz.chromium`: headless Chromium driven over a DevTools pipe (tests, screenshots);
- :mod:`sim.viz.cli`: ``pin-dem viz``.
"""

from __future__ import annotations

from .replay import Replay, load_replay

__all__ = ["Replay", "export_html", "load_replay"]


def export_html(run_dir: str, fps: float = 30.0) -> str:
    """Return the self-contained HTML animation of a run directory (see :mod:`sim.viz.scene`)."""
    from .scene import export_html as _export

    return _export(load_replay(run_dir, fps=fps))
