"""The benchmark script runs (``--quick``) and writes the JSON it promises, so it cannot rot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def test_bench_dynamics_quick(tmp_path: Path) -> None:
    out = tmp_path / "dynamics.json"
    proc = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "bench_dynamics.py"), "--quick", "-o", str(out)],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    rows = {(r["model"], r["query"]): r for r in report["results"]}
    for query in ("mass_matrix", "coriolis_matrix", "forward_dynamics", "inverse_dynamics",
                  "forward_dynamics_derivatives", "task_vector", "task_jacobian", "task_mass",
                  "task_dynamics"):
        assert ("uarm_dem", query) in rows
    assert ("ur5_sm", "forward_dynamics") in rows and ("ur5_dem", "mass_matrix") in rows
    assert all(r["wrapper_us"] > 0 and r["raw_us"] > 0 for r in rows.values())
    assert "task_dynamics" in proc.stdout  # the table is printed
    assert report["meta"]["quick"] is True


def test_bench_mujoco_plant_quick(tmp_path: Path) -> None:
    import pytest

    pytest.importorskip("mujoco")
    out = tmp_path / "mujoco_plant.json"
    proc = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "bench_mujoco_plant.py"), "--quick", "-o",
         str(out)], capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    rows = {r["plant"]: r for r in report["results"]}
    assert set(rows) == {"dem", "sm", "mujoco"}
    assert all(r["us_per_period"] > 0 and r["plant_step_us"] > 0 for r in rows.values())
    assert "| mujoco |" in proc.stdout


@pytest.mark.slow
def test_bench_campaign_quick(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "campaign.json"
    proc = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "bench_campaign.py"), "--quick", "-o",
         str(out)], capture_output=True, text=True, timeout=180, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert [(r["backend"], r["workers"]) for r in report["results"]][:2] == [
        ("python", 1), ("python", 2)]
    assert all(r["trials_per_s"] > 0 and r["statuses"] == ["ok"] for r in report["results"])
    assert report["per_run_s"] > 0 and "cluster estimate" in proc.stdout


def test_bench_evaluation_quick(tmp_path: Path) -> None:
    out = tmp_path / "evaluation.json"
    proc = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "bench_evaluation.py"), "--quick", "-o",
         str(out)], capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    rows = report["evaluation"]
    assert set(rows) == {"paper_disturbed", "paper_disturbed_sm", "contact_sm_short",
                         "spatial_plane"}
    assert all(r["verdict_ms"] > 0 and r["metrics_ms"] > 0 for r in rows.values())
    assert rows["paper_disturbed"].get("first_failure_ms", 1.0) > 0  # a compiled run
    assert report["whole"]["campaign_row_ms"] > 0 and report["repeat"] == 5
