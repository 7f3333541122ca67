"""The CPU time of what runs after the chunks of a run: the verdict, the metrics, the checks.

    python benchmarks/bench_evaluation.py            # ~1 min, writes results/bench/evaluation.json
    python benchmarks/bench_evaluation.py --quick    # a few seconds

On one finished run per scenario (4 s runs; ``spatial_plane`` on the Python loop), the
process CPU time (best of many calls: the machine may be shared) of

- ``verdict``: :func:`sim.evaluation.outcome.classify_log` as the compiled loop calls it
  (``with_outcome``: the measures kept for the metrics);
- ``metrics``: :func:`sim.evaluation.metrics.compute_metrics` after that verdict;
- ``first_failure``: :func:`sim.loop.compiled.checks.first_failure` on the run's buffer
  (compiled runs);

then the whole of one campaign row (:func:`sim.campaign.trial.run_trial`) and one
``simulate(paper_disturbed)`` call. Run it with an older checkout first on ``PYTHONPATH`` for
the numbers before a change (it runs on code without ``outcome.Measures`` too).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "evaluation.json"
SCENARIOS = {"paper_disturbed": {}, "paper_disturbed_sm": {}, "contact_sm_short": {},
             "spatial_plane": {}}


def best_cpu(f: Callable[[], Any], repeat: int) -> float:
    """The smallest process CPU time [s] of ``repeat`` calls of ``f`` (after one warm-up)."""
    f()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        f()
        best = min(best, time.process_time() - t0)
    return best


def evaluation_times(repeat: int) -> dict[str, dict[str, float]]:
    """{scenario: {quantity: CPU ms}} of the verdict, metrics and checks (module doc)."""
    from pin_dem.sim import simulate
    from pin_dem.sim.setup.scenario import load_scenario

    return {name: _times(simulate(load_scenario(name).replace(**over)), repeat)
            for name, over in SCENARIOS.items()}


def _times(res: Any, repeat: int) -> dict[str, float]:
    from pin_dem.sim.evaluation import outcome
    from pin_dem.sim.evaluation.metrics import compute_metrics
    from pin_dem.sim.loop.compiled.checks import first_failure

    Measures = getattr(outcome, "Measures", dict)  # an older checkout: a plain dict

    L = res.log.trimmed()
    row: dict[str, float] = {"samples": float(res.log.count)}

    def verdict() -> None:
        m = Measures()
        outcome.classify_log(res.setup, L, measured=m)
        res.measures = (res.log.count, m)

    verdict()
    row["verdict_ms"] = 1e3 * best_cpu(verdict, repeat)
    row["metrics_ms"] = 1e3 * best_cpu(lambda: compute_metrics(res), repeat)
    if res.backend.startswith("compiled"):  # the compiled loop (C or the VM)
        from pin_dem.sim.loop.compiled.loop import CompiledLoop

        sl = CompiledLoop.build(res.setup).layout.slices()
        Y = res.log.data["t"].base[: res.log.count].T
        row["first_failure_ms"] = 1e3 * best_cpu(
            lambda: first_failure(Y, sl, res.scenario, res.setup), repeat)
    return row


def whole_times(repeat: int) -> dict[str, float]:
    """CPU ms of one campaign row and one ``simulate(paper_disturbed)`` call (k0 = 50)."""
    from pin_dem.sim import simulate
    from pin_dem.sim.campaign.spec import CampaignSpec
    from pin_dem.sim.campaign.trial import chain_sizes, run_trial
    from pin_dem.sim.setup.scenario import load_scenario

    base = CampaignSpec(load_scenario("paper_disturbed"), 10, ("paper",), seed=0,
                        backend="compiled-c").base
    nb, _ = chain_sizes(base)
    trial = iter(range(10**9))
    sc = load_scenario("paper_disturbed").replace(controller={"k0": 50.0})
    return {
        "campaign_row_ms": 1e3 * best_cpu(
            lambda: run_trial(base, 0, next(trial) % 10, "paper", "compiled-c", nb), repeat),
        "simulate_paper_disturbed_ms": 1e3 * best_cpu(lambda: simulate(sc), repeat),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few repeats (a smoke test)")
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args(argv)
    repeat = 5 if args.quick else 200
    report = {"evaluation": evaluation_times(repeat),
              "whole": whole_times(3 if args.quick else repeat), "repeat": repeat}
    for name, row in report["evaluation"].items():
        print(name, " ".join(f"{k}={v:.3f}" for k, v in row.items()))
    print(" ".join(f"{k}={v:.2f}" for k, v in report["whole"].items()))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
