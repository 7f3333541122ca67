"""The names of ``pin-dem bench``'s sections, without importing them (the command line lists
them in its help; the sections import the loops, MuJoCo, dask...). :mod:`.report` holds the
sections themselves and checks that they are these."""

from __future__ import annotations

from pathlib import Path

#: every section, in the order they run
SECTION_NAMES = ("queries", "closed_loop", "floor", "external", "scaling", "trials",
                 "breakdown", "plants", "compiled", "setup", "mujoco_compiled", "sm_campaign",
                 "speed")
#: what a bare ``pin-dem bench`` runs (the others take ``--only``)
DEFAULT_SECTIONS = ("queries", "closed_loop", "floor", "external", "scaling", "trials")
#: the folder of the figures and JSON, relative to the working directory
DEFAULT_DIR = Path("results") / "bench"
