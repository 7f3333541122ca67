"""Playback of a run in meshcat: the DEM and the SM it stands for, side by side.

Needs the ``viz`` extra (meshcat: ``pip install "pin-dem[viz]"``, or ``pip install -e ".[viz]"``
in a source checkout). Modules:

- :mod:`sim.viz.replay`: a run directory -> per-frame body placements of the DEM and the SM,
  end-effector, reference point and contact force (no meshcat needed);
- :mod:`sim.viz.meshes`: the SM URDF's visuals (the arm's meshes) placed on the bodies;
- :mod:`sim.viz.scene`: the geometry (meshes or primitives) and its per-frame transforms;
- :mod:`sim.viz.recording`: an offline meshcat window, whose ``static_html`` is the
  self-contained animation (no server, no network);
- :mod:`sim.viz.server`: the meshcat server bound to one address (127.0.0.1 by default),
  run as a child process that dies with its parent;
- :mod:`sim.viz.chromium`: headless Chromium driven over a DevTools pipe (tests, screenshots);
- :mod:`sim.cli.viz`: ``pin-dem viz``.
"""

from __future__ import annotations

from pin_dem.sim.viz.replay import Replay, load_replay

__all__ = ["Replay", "export_html", "load_replay"]


def export_html(run_dir: str, fps: float = 30.0, urdf: str | None = None) -> str:
    """Return the self-contained HTML animation of a run directory (see :mod:`sim.viz.scene`;
    the SM drawn with the visuals of ``urdf`` or of the shipped arm, :mod:`sim.viz.meshes`)."""
    from pin_dem.sim.viz.meshes import find_visuals
    from pin_dem.sim.viz.scene import export_html as _export

    replay = load_replay(run_dir, fps=fps)
    return _export(replay, find_visuals(replay, urdf)[0])
