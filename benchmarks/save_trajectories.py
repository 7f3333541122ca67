"""Save (or check) the trajectories of every shipped scenario (the Python fast path unless
``--backend`` names another).

    python benchmarks/save_trajectories.py                 # write results/baseline/<name>.npz
    python benchmarks/save_trajectories.py --check DIR     # compare today's runs against DIR

Every log of ``simulate`` (q, v, tau, lambda, p, s~, Theta norm, det J, ...) over the
scenario's full duration. Saved before a change to the loop, checked after it: the maximum
difference per log in units of max(max |x|, 1) (SI units: relative for logs above 1, absolute
below; lambda and tau carry alpha^2 times phi's rounding, ~1e-13 N, whatever the
implementation), phi absolutely [m].
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
DEFAULT_DIR = REPO / "results" / "baseline"
SCENARIOS = sorted(p.stem for p in (REPO / "sim" / "scenarios").glob("*.toml"))


def trajectories(name: str, reference: bool = False,
                 backend: str = "python") -> tuple[dict[str, np.ndarray], str]:
    res = simulate(load_scenario(name), reference=reference, backend=backend)
    return res.log.trimmed(), res.status


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dir", type=Path, default=DEFAULT_DIR)
    ap.add_argument("--check", action="store_true", help="compare against the saved files")
    ap.add_argument("--reference", action="store_true", help="run simulate(reference=True)")
    ap.add_argument("--backend", default="python",
                    help="simulate's backend (default: the Python fast path)")
    args = ap.parse_args(argv)
    args.dir.mkdir(parents=True, exist_ok=True)
    worst = 0.0
    for name in SCENARIOS:
        logs, status = trajectories(name, args.reference, args.backend)
        path = args.dir / f"{name}.npz"
        if not args.check:
            np.savez(path, status=np.array(status), **logs)
            print(f"{name}: {status}, {len(logs['t'])} samples -> {path}")
            continue
        if not path.is_file():
            print(f"{name}: no saved trajectories in {args.dir}")
            continue
        saved = np.load(path)
        errs = {}
        for key, ref in logs.items():
            old = saved[key]
            if old.shape != ref.shape:
                errs[key] = np.inf
                continue
            diff = float(np.abs(ref - old).max()) if old.size else 0.0
            errs[key] = diff if key == "phi" else diff / max(float(np.abs(old).max()), 1.0)
        key = max(errs, key=lambda k: errs[k])
        worst = max(worst, max(v for k, v in errs.items() if k != "phi"))
        print(f"{name}: status {status} (saved {saved['status']}), worst difference "
              f"{errs[key]:.2e} in {key}, phi {errs.get('phi', 0.0):.2e} m")
    if args.check:
        print(f"worst difference over all scenarios and logs: {worst:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
