"""Three full paper_disturbed runs, today's loop or (``--baseline``) the frozen pre-issue-11
one: the target of ``py-spy record`` (see ``spy_summary.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline_loop import simulate_baseline  # noqa: E402

if __name__ == "__main__":
    run = simulate_baseline if "--baseline" in sys.argv else simulate
    sc = load_scenario("paper_disturbed")
    for _ in range(3):
        run(build(sc))
