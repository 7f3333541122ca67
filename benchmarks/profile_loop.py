"""Where a period of ``simulate`` goes: pyinstrument's flat self-time profile of the loop only
(build and imports excluded).

    python benchmarks/profile_loop.py [SCENARIO] [--baseline] [--top N]

pyinstrument only sees Python frames (its overhead doubles the period); for the split by
library (numpy, Pinocchio, interpreter) use py-spy with native frames and
``benchmarks/spy_summary.py``.

``--baseline`` profiles the frozen copy of the loop before issue 11
(``benchmarks/baseline_loop.py``) instead of today's Python loop
(``simulate(backend="python")``; the default backend would run generated C, which no Python
profiler sees into).
"""

from __future__ import annotations

import argparse
import sys
from functools import partial

from pyinstrument import Profiler
from pyinstrument.renderers import ConsoleRenderer

from pin_dem.sim.bench.timing import BASELINE_ABSENT, baseline_loop
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="paper_disturbed")
    ap.add_argument("--baseline", action="store_true")
    ap.add_argument("--top", type=int, default=30)
    args = ap.parse_args(argv)
    setup = build(load_scenario(args.scenario))
    run = baseline_loop() if args.baseline else partial(simulate, backend="python")
    assert run is not None, BASELINE_ABSENT
    prof = Profiler(interval=1e-4)
    prof.start()
    res = run(setup)
    prof.stop()
    print(f"{args.scenario}: {1e6 * res.wall_time / res.log.count:.1f} us per period "
          f"(under the profiler)")
    text = prof.output(ConsoleRenderer(flat=True, show_all=True, unicode=False, color=False,
                                       time="percent_of_total"))
    print("\n".join(text.splitlines()[: args.top + 8]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
