"""The verdicts of a finished run (sim.evaluation.outcome.classify_finished,
sim.setup.tolerances): every
tolerance fails a constructed log that breaks it (``degraded``, the reason naming the key, the
value and the limit) and passes one just inside it; bad values are refused naming the key;
the older key names its replacement, and the replacement it suggests works; the defaults are
documented; the compiled loop gives the Python loop's verdict."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pin_dem.control import LineConstraint
from pin_dem.errors import ScenarioError
from pin_dem.sim.docgen import scenario_keys as scenario_doc
from pin_dem.sim.evaluation.outcome import (
    attitude_excursion,
    classify_finished,
    outcome_measures,
    separations,
    slope,
)
from pin_dem.sim.setup.scenario import load_scenario, scenario_from_dict
from pin_dem.sim.setup.tolerances import TolerancesConfig

REPO = Path(__file__).resolve().parents[1]
DT = 1e-3
T = np.arange(0.0, 3.0 + DT / 2, DT)  # a 3 s run sampled at 1 kHz
LINE = LineConstraint.paper(np.array([0.3, 0.4]))  # x + y = 0.7, x1 = x


def _log(e_along=None, lam=None, lamd=None, tau=None, q_b=None) -> dict:
    """A run on the paper's line: the end-effector ``e_along(t)`` [m] along the line from its
    reference, the given multiplier, reference, torque and base attitude (default: exact
    tracking, lambda = lambda_d = 0.05, tau = 0.01 N m, a still base)."""
    N = T.size
    x1d = (0.3 + 0.02 * T)[:, None]
    e = np.zeros(N) if e_along is None else e_along
    x = x1d[:, 0] + e / math.sqrt(2.0)  # along = sqrt(2) (x1 - x1^d) on this line
    p_a = np.column_stack([x, 0.7 - x])
    lamd = np.full((N, 1), 0.05) if lamd is None else lamd
    lam = lamd.copy() if lam is None else lam
    tau = np.full((N, 2), 0.01) if tau is None else tau
    q_b = np.full((N, 1), 0.785) if q_b is None else q_b
    return {"con": LINE, "t": T, "p_a": p_a, "x1d": x1d, "lam": lam, "lamd": lamd,
            "tau": tau, "q_b": q_b}


def _verdict(log: dict, one_sided: bool = True, **tol) -> tuple[str, str | None]:
    return classify_finished(TolerancesConfig(**tol), planar=True, one_sided=one_sided, **log)


def test_a_clean_run_is_ok():
    assert _verdict(_log()) == ("ok", None)


def _ramp_after(t0: float, rate: float) -> np.ndarray:
    return rate * np.clip(T - t0, 0.0, None)


D = TolerancesConfig()
#: key -> (log that breaks the default by ~2x, log just inside the default, tolerances set
#: apart to isolate the key: a trend over the whole window also moves the final error)
CASES = {
    "rms_tracking_m": (_log(e_along=np.where(T < 2.0, 2 * D.rms_tracking_m, 0.0)),
                       _log(e_along=0.9 * D.final_tracking * np.sin(40 * T)), {}),
    "force_relative": (  # a spike of 2 allowances in mid-run, then back on lambda_d
        _log(lam=0.05 + np.where(abs(T - 1.0) < 0.01, 2 * D.force_allowed(0.05), 0)[:, None]),
        _log(lam=0.05 + np.where(abs(T - 1.0) < 0.01, 0.9 * D.force_allowed(0.05), 0)[:, None]),
        {}),
    "base_attitude": (_log(q_b=(0.785 + 2 * D.base_attitude * np.sin(T))[:, None]),
                      _log(q_b=(0.785 + 0.9 * D.base_attitude * np.sin(T))[:, None]), {}),
    "final_tracking": (  # a constant offset over the last second, inside the RMS tolerance
        _log(e_along=np.where(T > 2.0, 2 * D.final_tracking, 0.0)),
        _log(e_along=np.where(T > 2.0, 0.9 * D.final_tracking, 0.0)), {}),
    "final_tracking_trend": (  # an error leaving at 2x the rate over the whole last second
        _log(e_along=_ramp_after(2.0, 2 * D.final_tracking_trend)),
        _log(e_along=_ramp_after(2.0, 0.9 * D.final_tracking_trend)), {"final_tracking": 1.0}),
    "final_force": (
        _log(lam=0.05 + np.where(T > 2.0, 2 * D.force_allowed(0.05, True), 0.0)[:, None]),
        _log(lam=0.05 + np.where(T > 2.0, 0.9 * D.force_allowed(0.05, True), 0.0)[:, None]),
        {}),
    "final_force_trend": (  # the force error growing at 2x the limit over the last second
        _log(lam=(0.05 + _ramp_after(2.0, 2 * D.final_force_trend))[:, None]),
        _log(lam=(0.05 + _ramp_after(2.0, 0.9 * D.final_force_trend))[:, None]),
        {"final_force": 1.0}),
    "max_torque_nm": (_log(tau=np.full((T.size, 2), 2 * D.max_torque_nm)),
                      _log(tau=np.full((T.size, 2), 0.9 * D.max_torque_nm)), {}),
}


@pytest.mark.parametrize("key", sorted(CASES))
def test_each_tolerance_can_fail(key):
    bad, good, apart = CASES[key]
    status, reason = _verdict(bad, **apart)
    assert status == "degraded" and f"tolerances.{key} =" in reason, reason
    # that key alone (a force bound also names force_floor and force_relative)
    others = {"force_relative": 1, "final_force": 2}.get(key, 0)
    assert reason.count("tolerances.") == 1 + others and ";" not in reason, reason
    assert _verdict(good, **apart) == ("ok", None), key


def _lam_with_gaps(n_gaps: int, gap_samples: int) -> np.ndarray:
    lam = np.full(T.size, 0.05)
    lam[:5] = 0.0  # the approach: before the first touch nothing counts
    for i in range(n_gaps):
        k = 1000 + 300 * i
        lam[k:k + gap_samples] = -1e-4 if i % 2 else 0.0
    return lam[:, None]


def test_separations_count_after_the_first_touch_on_one_sided_contacts():
    lam = _lam_with_gaps(2, 4)
    assert separations(T, lam) == (2, pytest.approx(0.008))
    log = _log(lam=lam)
    loose = {"force_floor": 1.0}  # a gap is also a force error of lambda_d: set that apart
    st, why = _verdict(log, **loose)
    assert st == "degraded" and "separations after the first touch 2 > tolerances.separations" \
        " = 0" in why and "tolerances.separation_time" not in why  # 8 ms < 10 ms
    assert _verdict(log, separations=2, **loose) == ("ok", None)
    st, why = _verdict(log, separations=2, separation_time=0.005, **loose)
    assert st == "degraded" and "time out of contact after the first touch 8.000e-03 s > " \
        "tolerances.separation_time = 0.005 s" in why
    # a bilateral guide never separates; the approach before the first touch is no gap
    assert _verdict(log, one_sided=False, **loose) == ("ok", None)
    assert _verdict(_log(lam=_lam_with_gaps(0, 0)), **loose) == ("ok", None)
    assert _verdict(log)[1].startswith("max |lambda - lambda_d| 5.010e-02")
    assert separations(T, np.zeros((T.size, 1))) == (1, pytest.approx(T.size * DT))


def test_the_final_window_is_the_end_of_the_hold():
    """The final window starts no earlier than the reference's hold (t_hold); a run that
    ends before the hold has no final checks."""
    log = _log(e_along=np.where((T > 2.0) & (T < 2.5), 2 * D.final_tracking, 0.0))
    assert _verdict(log)[0] == "degraded"
    assert classify_finished(D, planar=True, t_hold=2.5, **log) == ("ok", None)
    m = outcome_measures(D, planar=True, one_sided=False, t_hold=2.5, **log)
    assert m["final_window"] == pytest.approx(0.5)
    cut = {k: (v[: 2400] if isinstance(v, np.ndarray) else v) for k, v in log.items()}
    assert "final_tracking" not in outcome_measures(D, planar=True, one_sided=False,
                                                    t_hold=3.0, **cut)
    assert classify_finished(D, planar=True, t_hold=3.0, **cut) == ("ok", None)


def test_measures_against_closed_forms():
    y = 0.3 + 2.5e-3 * T + 1e-4 * np.sin(2 * np.pi * 10 * T)  # whole periods: the sine's
    assert slope(T, y) == pytest.approx(2.5e-3, rel=2e-3)      # projection on t is ~0
    # spatial: a rotation of 0.3 rad about a fixed axis, through ZYX angles
    from pin_dem.euler import rotation_to_zyx

    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R0 = np.diag([1.0, 1.0, 1.0])
    ang = [rotation_to_zyx(R0 @ (np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K))
           for a in (0.0, 0.1, 0.3)]
    np.testing.assert_allclose(attitude_excursion(np.array(ang), planar=False),
                               [0.0, 0.1, 0.3], atol=1e-12)
    m = outcome_measures(D, planar=True, one_sided=False,
                         **_log(e_along=np.where(T > 2.0, 1e-4, 0.0)))
    assert m["final_tracking"] == pytest.approx(1e-4)
    share = np.count_nonzero(T > 2.0) / T.size
    assert m["rms_tracking_m"] == pytest.approx(1e-4 * math.sqrt(share))
    assert "separations" not in m


@pytest.mark.parametrize("key,value", [
    ("rms_tracking_m", 0.0), ("force_floor", -1.0), ("force_relative", -0.1),
    ("base_attitude", 0.0), ("separations", -1), ("separations", 1.5),
    ("separation_time", -0.01), ("final_window", 0.0), ("final_tracking", -1e-3),
    ("final_tracking_trend", 0.0), ("final_force", 0.0), ("final_force_trend", -1.0),
    ("max_torque_nm", 0.0)])
def test_bad_values_are_refused_naming_the_key(key, value):
    sc = load_scenario("paper_nominal")
    with pytest.raises(ScenarioError, match=re.escape(f"tolerances.{key}")):
        sc.replace(tolerances={key: value})
    with pytest.raises(ScenarioError, match=re.escape(f"tolerances.{key}")):
        TolerancesConfig(**{key: value})


def test_the_old_force_key_names_its_replacement_and_the_replacement_works():
    data = {"name": "x", "initial": {"q": [0.785, 1.6, 1.2]},
            "tolerances": {"max_force_error": 0.1}}
    with pytest.raises(ScenarioError, match="tolerances.max_force_error") as err:
        scenario_from_dict(data)
    msg = str(err.value)
    assert "force_floor = X" in msg and "force_relative = 0" in msg
    data["tolerances"] = {"force_floor": 0.1, "force_relative": 0.0}  # the suggestion
    tol = scenario_from_dict(data).tolerances
    assert tol.force_allowed(0.05) == tol.force_allowed(5.0) == 0.1  # the old absolute limit


def test_defaults_are_documented():
    """Every key in the generated scenario table (a unit or a meaning) and on the explanation
    page with its default."""
    rows = {r["key"]: r for r in scenario_doc.keys()}
    page = (REPO / "docs" / "explanation" / "verdicts.md").read_text()
    for f in dataclasses.fields(TolerancesConfig):
        row = rows[f"tolerances.{f.name}"]
        assert row["meaning"] != "-", f.name
        assert f"`{f.name}`" in page, f.name
        assert f"| `{f.name}` | {row['default'].strip('`')} |" in page, (f.name, row["default"])


@pytest.mark.slow
def test_the_compiled_loop_gives_the_python_verdict():
    """The compiled closed loop (sim.loop.compiled) and the Python loop judge one log the same:
    a run degraded by the new tolerances (base attitude, the final window) and one ok."""
    pytest.importorskip("casadi", reason="the [fast] extra (casadi) is not installed")
    import shutil

    if shutil.which("g++") is None:
        pytest.skip("no g++ to build the CasADi term generator")
    from pin_dem.sim.loop.compiled.loop import CompiledLoop
    from pin_dem.sim.loop.run import simulate
    from pin_dem.sim.setup.build import build

    sc = load_scenario("paper_nominal")
    tight = sc.replace(tolerances={"base_attitude": 1e-3, "final_tracking": 1e-5,
                                   "final_window": 0.5})
    for s, want in ((sc, "ok"), (tight, "degraded")):
        py = simulate(s)
        comp = CompiledLoop.build(build(s)).run()
        assert (comp.status, comp.reason) == (py.status, py.reason)
        assert py.status == want
    assert "tolerances.base_attitude" in py.reason and "tolerances.final_tracking" in py.reason


def test_tracking_is_measured_along_the_plants_own_surface():
    """On a tilted, offset plant surface the target is the point of that surface with the
    commanded x1^d: an end-effector there has no tracking error, while measured along the
    controller's surface it would carry the surface's geometry (the tangent part of the gap
    between the two lifts, computed here independently)."""
    from types import SimpleNamespace

    from pin_dem.sim.evaluation.tracking import along_across, tracking_constraint
    from pin_dem.sim.setup.build import make_constraint
    from pin_dem.sim.setup.scenario import load_scenario

    sc = load_scenario("paper_disturbed").replace(
        constraint={"plant_tilt_rad": 0.017, "plant_offset_m": 0.0019})
    p0 = np.array([0.3, 0.2])
    nominal, real = make_constraint(sc, p0), make_constraint(sc, p0, real=True)
    x1d = np.linspace(0.3, 0.4, 11).reshape(-1, 1)
    on_real = np.array([real.lift(x) for x in x1d])
    setup = SimpleNamespace(constraint=nominal, plant_constraint=real)
    along, _ = along_across(tracking_constraint(setup), on_real, x1d)
    assert np.abs(along).max() < 1e-12
    along_nominal, _ = along_across(nominal, on_real, x1d)
    gap = on_real - np.array([nominal.lift(x) for x in x1d])
    n = np.asarray(sc.constraint.normal, dtype=float) / np.linalg.norm(sc.constraint.normal)
    tangent_gap = np.linalg.norm(gap - np.outer(gap @ n, n), axis=1)
    np.testing.assert_allclose(np.abs(along_nominal), tangent_gap, rtol=1e-9, atol=1e-15)
    assert tangent_gap.max() > 1e-3  # the geometry the controller cannot know: millimetres
    assert tracking_constraint(SimpleNamespace(constraint=nominal, plant_constraint=None)) \
        is nominal
