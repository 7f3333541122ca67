"""sim.tune.explore: the knobs map onto the scenario as documented, and moving a slider re-runs the
closed loop (the result equals a direct simulate() at those values) and redraws."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.errors import PinDemError
from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario
from pin_dem.sim.tune.explore import KNOBS, Explorer, knob_values, scenario_at

BASE = load_scenario("paper_disturbed").replace(sim={"duration": 1.5})  # disturbance from 1 s


def test_knobs_map_onto_the_scenario():
    assert set(knob_values(BASE)) == {k.name for k in KNOBS}
    assert scenario_at(BASE, **knob_values(BASE)) == BASE  # the own values change nothing
    sc = scenario_at(BASE, p=3.0, k0=100.0, k_lambda=1.0, Z_inv=5.0, duration=2.5)
    c = sc.controller
    assert (c.p, c.k0, c.k_lambda, c.Z_inv, sc.sim.duration) == (3.0, 100.0, 1.0, 5.0, 2.5)
    assert c.gamma == BASE.controller.gamma
    amp = np.array(BASE.disturbance.amplitude)
    assert np.allclose(scenario_at(BASE, disturbance=2.5).disturbance.amplitude, 2.5 * amp)
    u0 = BASE.uncertainty
    assert scenario_at(BASE, uncertainty=0.0).uncertainty.nominal
    u2 = scenario_at(BASE, uncertainty=2.0).uncertainty
    for f in ("mass", "inertia", "length", "com"):
        assert getattr(u2, f) == pytest.approx(1.0 + 2.0 * (getattr(u0, f) - 1.0))


def test_bad_knobs_are_named():
    with pytest.raises(PinDemError, match="unknown knob.*'kp'"):
        scenario_at(BASE, kp=1.0)
    with pytest.raises(PinDemError, match="k0"):
        scenario_at(BASE, k0=-1.0)
    with pytest.raises(PinDemError, match="disturbance"):
        scenario_at(BASE, disturbance=-1.0)
    with pytest.raises(PinDemError, match="mass"):  # 1 + 4 (0.7 - 1) < 0
        scenario_at(BASE, uncertainty=4.0)


def test_disturbance_knob_scales_the_applied_torque():
    """tau_d is linear in the amplitude: factor 2 doubles the logged disturbance, 0 removes it."""
    ex = Explorer(BASE, backend="python")
    taud1 = ex.baseline[0].log.trimmed()["taud"]
    assert np.abs(taud1).max() > 1e-3  # the disturbance is on after t_on = 1 s
    taud2 = ex.run(disturbance=2.0)[0].log.trimmed()["taud"]
    np.testing.assert_allclose(taud2, 2.0 * taud1, rtol=1e-12, atol=1e-15)
    # the own gains' run is redone at the new disturbance (the same run here: own gains)
    np.testing.assert_array_equal(ex.baseline[0].log.trimmed()["taud"], taud2)
    ex.run(k0=200.0)  # a gain alone keeps the baseline
    np.testing.assert_array_equal(ex.baseline[0].log.trimmed()["taud"], taud2)
    assert ex.baseline[0].scenario.controller.k0 == BASE.controller.k0
    assert not ex.run(disturbance=0.0)[0].log.trimmed()["taud"].any()


def test_moving_a_slider_resimulates_and_redraws(tmp_path, capsys):
    pytest.importorskip("ipywidgets", reason="notebook extra not installed (ipywidgets)")
    ex = Explorer(BASE, out_dir=tmp_path)  # backend "auto"
    ui = ex.widget()  # ipywidgets.interactive runs the callback once at the sliders' values
    assert ex.last is not None and ex.figure is not None
    rms0 = ex.last[1]["rms_tracking_error_m"]
    assert rms0 == pytest.approx(ex.baseline[1]["rms_tracking_error_m"], rel=1e-9)
    fig0 = ex.figure
    png = tmp_path / "interactive.png"
    assert png.stat().st_size > 5_000
    sliders = {s.description: s for s in ui.kwargs_widgets}
    sliders["k0"].value = 200.0  # what a user's release of the k0 slider does
    res, m = ex.last
    assert ex.values["k0"] == 200.0 and res.scenario.controller.k0 == 200.0
    ref = compute_metrics(simulate(BASE.replace(controller={"k0": 200.0}), backend="python"))
    assert m["rms_tracking_error_m"] == pytest.approx(ref["rms_tracking_error_m"], rel=1e-6)
    assert abs(m["rms_tracking_error_m"] - rms0) > 0.1 * rms0  # a stiffer gain, another error
    assert ex.figure is not fig0
    line0 = fig0.axes[0].get_lines()[1].get_ydata()
    line1 = ex.figure.axes[0].get_lines()[1].get_ydata()
    assert not np.allclose(line0, line1)  # the "sliders" curve was redrawn from the new run
    assert "status ok" in capsys.readouterr().out


def test_rejected_values_print_one_line(capsys):
    ex = Explorer(BASE, backend="python")
    ex.update(k0=-1.0)
    assert ex.error is not None and "k0" in ex.error
    out = capsys.readouterr().out
    assert out.startswith("rejected:") and "Traceback" not in out
