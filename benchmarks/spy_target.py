"""Three full paper_disturbed runs, today's Python loop or (``--baseline``) the frozen
pre-issue-11 one: the target of ``py-spy record`` (see ``spy_summary.py``)."""

from __future__ import annotations

import sys
from functools import partial

from pin_dem.sim.bench.timing import baseline_loop
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

if __name__ == "__main__":
    run = baseline_loop() if "--baseline" in sys.argv else partial(simulate, backend="python")
    assert run is not None
    sc = load_scenario("paper_disturbed")
    for _ in range(3):
        run(build(sc))
