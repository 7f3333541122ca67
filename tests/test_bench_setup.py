"""``pin-dem bench --only setup`` measures what it names (quick run)."""

from __future__ import annotations

import pytest

from pin_dem.sim.bench import setup


@pytest.mark.slow  # builds (or loads) the compiled chunks of two structures
def test_the_setup_section_times_every_step_of_both_cases() -> None:
    pytest.importorskip("casadi")
    out = setup.bench_setup(quick=True)
    assert out["available"] and out["calls"] == 20
    steps = {(r["case"], r["step"]) for r in out["rows"]}
    assert ("new gain", "build") in steps and ("new trial", "CompiledLoop.noise") in steps
    assert all(0 < r["best_ms"] <= r["median_ms"] for r in out["rows"])
    text = setup.table(out)
    assert "| new trial | trial_scenario |" in text and "CPU time per call [ms]" in text
