"""Write a run directory: trajectory.csv, plant.urdf, model.urdf, config.json, metrics.json
and the figures. Every file is written atomically."""

from __future__ import annotations

import io
import json
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from pin_dem import chain_to_urdf

from .criterion import hinf_criterion
from .figures import force_figure, paper_figure, save
from .io import atomic_write_json, atomic_write_text
from .metrics import compute_metrics
from .run import RunResult

#: log entries that go to the CSV (Xi, the regressor, is large and kept out)
CSV_LOGS = ("q", "v", "tau", "taud", "lam", "lamd", "x1", "x1d", "phi", "theta_norm", "p",
            "pdot", "s_tilde", "det_j", "q_dem")


def versions() -> dict[str, str]:
    """Versions of the packages a result depends on."""
    out = {"python": platform.python_version()}
    for pkg in ("pin-dem", "pin", "numpy", "scipy", "yourdfpy", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def trajectory_csv(res: RunResult) -> str:
    """The per-sample logs as CSV text (``%.12g``), one row per controller sample."""
    L = res.log.trimmed()
    cols = [c for c in res.log.columns() if c[1] == "t" or c[1] in CSV_LOGS]
    table = np.column_stack([L[name][:, i] for _, name, i in cols]) if L["t"].size else \
        np.zeros((0, len(cols)))
    buf = io.StringIO()
    buf.write(",".join(c[0] for c in cols) + "\n")
    np.savetxt(buf, table, delimiter=",", fmt="%.12g")
    return buf.getvalue()


def write_run(res: RunResult, out: Path, title: str | None = None,
              criterion: bool = True) -> dict[str, Any]:
    """Write every output of ``res`` into ``out``; return the metrics."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "trajectory.csv", trajectory_csv(res))
    setup = res.setup
    plant_chain = setup.sm_chain if setup.sm_chain is not None else setup.plant_chain
    atomic_write_text(out / "plant.urdf", chain_to_urdf(plant_chain, comment=(
        f"plant of scenario {res.scenario.name} ({res.scenario.plant_kind}), uncertainty "
        "applied")))
    atomic_write_text(out / "model.urdf", chain_to_urdf(setup.nominal_chain, comment=(
        f"controller's nominal model for scenario {res.scenario.name}")))
    config = {"scenario": res.scenario.to_dict(), "seed": res.scenario.seed,
              "versions": versions()}
    atomic_write_json(out / "config.json", config)
    crit = hinf_criterion(res) if criterion and res.log.count > 4 else {}
    metrics = compute_metrics(res, crit)
    atomic_write_json(out / "metrics.json", metrics)
    contact = getattr(setup.plant, "contact_events", None)
    if contact is not None:  # one-sided surface: the event list next to the metrics
        atomic_write_json(out / "contact_events.json", {"events": contact()})
    label = title or res.scenario.name
    save(paper_figure(res, label), out / "trajectory")
    save(force_figure(res, label), out / "force")
    return metrics


def read_metrics(out: Path) -> dict[str, Any]:
    """metrics.json of a run directory."""
    return json.loads((Path(out) / "metrics.json").read_text())
