"""``pin-dem bench --only speed``: every speed target beside its measured value and the
frozen baseline loop, judged against its bound (never asserted on the timings themselves:
benchmarks are not tests)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pin_dem.sim.bench import speed, timing


def _data(quick: bool = False, baseline: bool = True, **measured: float) -> dict:
    """A speed section's data with the measured values given (the shape bench_speed makes)."""
    per_call = {"per_call_s": {"auto": measured.get("auto_s", 0.010)},
                "backend_used": {"auto": "compiled-c"}}
    if baseline:
        per_call["per_call_s"]["baseline"] = measured.get("baseline_s", 0.8)
        per_call["ratio_to_baseline"] = {
            b: v / per_call["per_call_s"]["baseline"] for b, v in per_call["per_call_s"].items()}
    return {"quick": quick, "per_call": per_call,
            "campaign": [{"scenario": "paper_disturbed", "backend": "compiled-c", "workers": 2,
                          "runs_per_s": measured.get("dem", 250.0)},
                         {"scenario": "paper_disturbed_sm", "backend": "auto", "workers": 2,
                          "runs_per_s": measured.get("sm", 10.0)}],
            "baseline_runs_per_s": {"paper_disturbed": 1.2, "paper_disturbed_sm": 0.9}
            if baseline else None,
            "paper_wall_s": {"auto": measured.get("paper", 30.0)}}


def test_targets_judge_each_value_against_its_bound() -> None:
    rows = {t["target"]: t for t in speed.targets(_data(auto_s=0.0079, baseline_s=0.8))}
    assert set(rows) == {t[0] for t in speed.TARGETS}
    assert rows["per_call_ratio"]["measured"] == pytest.approx(0.0079 / 0.8)
    assert rows["per_call_ratio"]["met"] is True  # 0.0099 <= 0.01
    assert rows["per_call_ms"]["measured"] == pytest.approx(7.9) and rows["per_call_ms"]["met"]
    assert rows["per_call_ms"]["baseline"] == pytest.approx(800.0)
    assert rows["campaign_dem"]["met"] is True and rows["campaign_sm"]["met"] is False
    assert rows["campaign_sm"]["baseline"] == 0.9
    assert rows["paper_wall"]["met"] is True  # the bound itself is met (<= 30 s)
    assert rows["paper_wall"]["baseline"] is None  # the frozen loop has no pin-dem paper
    worse = {t["target"]: t["met"] for t in speed.targets(
        _data(auto_s=0.0081, baseline_s=0.8, dem=199.9, paper=30.1))}
    assert worse == {"per_call_ratio": False, "per_call_ms": True, "campaign_dem": False,
                     "campaign_sm": False, "paper_wall": False}


def test_a_quick_run_is_not_judged_and_the_table_says_so() -> None:
    data = _data(quick=True)
    data["targets"] = speed.targets(data)
    assert all(t["met"] is None for t in data["targets"])
    data.update(duration_s=0.5, calls=2, first_call={}, scaling={"figures": None,
                                                                   "missing": "CMD"})
    data["campaign"] = [dict(r, runs=4, per_run_s=0.1, statuses=["ok"], backend_notes=[])
                        for r in data["campaign"]]
    text = speed.table(data)
    assert "not judged" in text and " met" not in text and "no figure yet (`CMD`)" in text


def test_without_the_baseline_file_its_columns_are_left_out(monkeypatch, tmp_path) -> None:
    """From an installed wheel there is no benchmarks/baseline_loop.py: no baseline, no
    ratio to it (never a made-up one), and the per-call bound still judged."""
    monkeypatch.setattr(timing, "BASELINE_FILE", tmp_path / "baseline_loop.py")
    assert timing.baseline_loop() is None
    rows = {t["target"]: t for t in speed.targets(_data(baseline=False))}
    assert rows["per_call_ratio"]["measured"] is None and rows["per_call_ratio"]["met"] is None
    assert rows["per_call_ms"]["baseline"] is None and rows["per_call_ms"]["met"] is True


@pytest.mark.slow
def test_bench_only_speed_quick_reports_every_target(tmp_path: Path) -> None:
    """The command end to end with tiny counts: campaigns of 4 trials on 2 workers, 0.5 s
    runs, a 0.3 s pin-dem paper; the scaling figure made in the same run is referenced."""
    pytest.importorskip("distributed")
    out = tmp_path / "speed.json"
    proc = subprocess.run(
        [sys.executable, "-m", "pin_dem.sim.cli", "bench", "--quick", "--only", "scaling",
         "speed", "--json", str(out), "--out", str(tmp_path / "fig")], capture_output=True,
        text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())["speed"]
    rows = {t["target"]: t for t in data["targets"]}
    assert set(rows) == {t[0] for t in speed.TARGETS}
    assert all(t["met"] is None for t in rows.values())  # --quick: not judged
    assert rows["per_call_ms"]["measured"] == pytest.approx(1e3 * data["per_call"][
        "per_call_s"]["auto"])
    # from this source checkout the frozen loop is there and measured beside each target
    assert data["baseline"] == "benchmarks/baseline_loop.py"
    assert rows["per_call_ratio"]["baseline"] == 1.0 and rows["per_call_ms"]["baseline"] > 0
    assert rows["campaign_dem"]["baseline"] > 0 and rows["campaign_sm"]["baseline"] > 0
    assert all(r["statuses"] == ["ok"] and r["runs_per_s"] > 0 for r in data["campaign"])
    assert data["paper_wall_s"]["auto"] > 0
    figures = data["scaling"]["figures"]
    assert figures == [str(tmp_path / "fig" / "scaling.png"), str(tmp_path / "fig" /
                                                                   "scaling.svg")]
    assert all(Path(f).is_file() for f in figures)
    assert "speed targets" in proc.stdout and figures[0] in proc.stdout


def test_a_part_left_out_leaves_its_targets_unjudged() -> None:
    """``bench_speed(parts=...)`` (``benchmarks/bench_speed.py --sections``) runs a subset:
    the targets of the parts not run are not judged, and the table still prints."""
    data = {"quick": False, "duration_s": 4.0, "calls": 7,
            "paper_wall_s": {"auto_first": 40.0, "auto": 31.0},
            "scaling": {"figures": None, "missing": "CMD"}}
    data["targets"] = speed.targets(data)
    assert {t["target"]: t["met"] for t in data["targets"]} == {
        "per_call_ratio": None, "per_call_ms": None, "campaign_dem": None,
        "campaign_sm": None, "paper_wall": False}
    text = speed.table(data)
    assert text.count("not judged") == 4 and "not met" in text and "auto 31.0 s" in text
    with pytest.raises(ValueError, match="unknown speed part 'percall'"):
        speed.bench_speed(parts=("percall",))
