"""Run outcomes: one-sided contact, tolerances, exception -> status; the error measures
along and across the constraint against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.control import CircleConstraint, LineConstraint, PlaneConstraint
from pin_dem.errors import ContactLost, ScenarioError, SimulationDiverged
from pin_dem.sim.evaluation import tracking
from pin_dem.sim.evaluation.outcome import STATUSES, status_of_exception
from pin_dem.sim.evaluation.tracking import (
    along_across,
    along_across_per_sample,
    contact_force_n,
    pulling_stats,
)
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario


def test_scenario_contact_and_tolerance_keys():
    sc = load_scenario("paper_force")
    assert sc.contact.unilateral is True
    assert load_scenario("paper_nominal").contact.unilateral is False
    assert "bilateral guide" in load_scenario("paper_nominal").description
    with pytest.raises(ScenarioError, match="contact.unilateral"):
        sc.replace(contact={"unilateral": 1})
    with pytest.raises(ScenarioError, match="tolerances.max_torque_nm"):
        sc.replace(tolerances={"max_torque_nm": 0.0})
    with pytest.raises(ScenarioError, match="contact.pull_tolerance"):
        sc.replace(contact={"pull_tolerance": -1.0})


def test_exceptions_map_to_statuses():
    assert status_of_exception(ContactLost(0.1, "pulls", [-1.0]))[0] == "contact_lost"
    st, why = status_of_exception(SimulationDiverged(0.2, "non-finite state"))
    assert st == "diverged" and "non-finite state" in why
    assert status_of_exception(KeyboardInterrupt())[0] == "interrupted"
    assert status_of_exception(ValueError("x"))[0] == "failed"
    assert set(STATUSES) == {"ok", "degraded", "contact_lost", "diverged", "interrupted",
                             "failed"}


def test_unilateral_contact_stops_where_the_surface_would_pull():
    sc = load_scenario("paper_force").replace(sim={"duration": 0.3})
    bil = simulate(sc.replace(contact={"unilateral": False}))
    lam = bil.log.trimmed()["lam"][:, 0]
    first = int(np.argmax(lam < 0.0))
    assert lam[first] < 0.0  # the bilateral plant pulls (the premise)
    uni = simulate(sc)
    assert uni.status == "contact_lost" and "would pull" in uni.reason
    assert uni.log.count == first + 1  # stopped on the first pulling sample, kept it
    np.testing.assert_array_equal(uni.log.trimmed()["lam"][:, 0], lam[: first + 1])
    ref = simulate(sc, reference=True)  # the slow twin stops at the same sample
    assert ref.status == "contact_lost" and ref.log.count == uni.log.count
    # a tolerance above the largest pull lets it finish
    tol = float(-lam.min()) * 1.01
    assert simulate(sc.replace(contact={"pull_tolerance": tol})).status == "ok"


def test_tolerances_make_a_finished_run_degraded_with_the_reason():
    sc = load_scenario("paper_nominal").replace(sim={"duration": 0.3})
    assert simulate(sc).status == "ok"
    res = simulate(sc.replace(tolerances={"max_torque_nm": 1e-4}))
    assert res.status == "degraded"
    assert "tolerances.max_torque_nm" in res.reason and "rms_tracking" not in res.reason


def test_along_and_across_on_a_line_and_a_circle():
    line = LineConstraint.paper(np.array([0.3, 0.4]))  # x + y = 0.7, tangent (1, -1)/sqrt 2
    p_a = np.array([[0.35, 0.35], [0.25, 0.45 + 0.01]])
    x1d = np.array([[0.3], [0.3]])
    along, across = along_across(line, p_a, x1d)
    assert along[0] == pytest.approx(np.sqrt(2) * 0.05)  # arc = sqrt(2) (x1 - x1^d)
    assert across[0] == pytest.approx(0.0, abs=1e-15)
    # off the line by 0.01 along y: across = 0.01/sqrt 2, along from the in-line part only
    assert across[1] == pytest.approx(0.01 / np.sqrt(2))
    assert along[1] == pytest.approx(-0.11 / np.sqrt(2))  # tangent part of (-0.05, 0.06)
    circ = CircleConstraint(center=np.array([0.0, 0.0]), radius=0.5)
    th, thd = 1.2, 1.0
    p = 0.5 * np.array([[np.cos(th), np.sin(th)]])
    a2, c2 = along_across(circ, p, np.array([[0.5 * np.cos(thd)]]))
    assert abs(a2[0]) == pytest.approx(0.5 * (th - thd))  # rho times the angle
    assert c2[0] == pytest.approx(0.0, abs=1e-15)
    f = contact_force_n(line, p_a, np.array([[0.02], [-0.01]]))
    np.testing.assert_allclose(f[:, 0], [0.02 * np.sqrt(2), -0.01 * np.sqrt(2)])


def test_pulling_stats():
    t = np.arange(10) * 0.1
    lam = np.array([1, -1, -1, 1, -1, -1, -1, 1, 1, 1], dtype=float)[:, None]
    frac, longest = pulling_stats(t, lam)
    assert frac == pytest.approx(0.5)
    assert longest == pytest.approx(0.3)


@pytest.mark.parametrize("con", [
    LineConstraint.paper(np.array([0.3, 0.1])),
    LineConstraint(point=np.array([0.2, -0.1]), normal=np.array([0.3, -1.0]), x1_index=(1,)),
    PlaneConstraint(point=np.array([0.1, 0.2, 0.3]), normal=np.array([0.2, -0.4, 1.0])),
], ids=["paper_line", "tilted_line_x1_is_y", "plane"])
@pytest.mark.parametrize("unfinished", [True, False], ids=["nan_rows", "all_finite"])
def test_vectorised_along_across_equals_the_per_sample_loop(con, unfinished):
    """The affine fast path of along_across against the general per-sample loop, on points on
    and off the constraint (both sides), with and without unfinished (NaN) rows (the two
    branches of the fast path)."""
    rng = np.random.default_rng(3)
    N = 200
    p_a = con.point + rng.normal(scale=0.05, size=(N, con.n))
    x1d = p_a[:, list(con.x1_index)] + rng.normal(scale=0.01, size=(N, con.r))
    if unfinished:
        p_a[-7:] = np.nan
        x1d[5] = np.nan
    fast = along_across(con, p_a, x1d)
    slow = along_across_per_sample(con, p_a, x1d)
    for a, b in zip(fast, slow, strict=True):
        assert np.array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("con", [
    LineConstraint.paper(np.array([0.3, 0.1])),
    LineConstraint(point=np.array([0.2, -0.1]), normal=np.array([0.3, -1.0]), x1_index=(1,)),
    PlaneConstraint(point=np.array([0.1, 0.2, 0.3]), normal=np.array([0.2, -0.4, 1.0])),
    CircleConstraint(center=np.array([0.0, 0.0]), radius=0.5),
], ids=["paper_line", "tilted_line", "plane", "circle_general_path"])
@pytest.mark.parametrize("unfinished", [True, False], ids=["nan_rows", "all_finite"])
def test_vectorised_force_and_distance_equal_the_per_sample_loops(con, unfinished):
    """contact_force_n and distance_across (metrics of every run and campaign trial) against
    their per-sample loops, with and without unfinished rows; the circle takes the general
    path (its J_c varies)."""
    rng = np.random.default_rng(5)
    N = 120
    centre = getattr(con, "point", np.array([0.5, 0.0]))
    p_a = centre + rng.normal(scale=0.05, size=(N, con.n))
    lam = rng.normal(scale=0.02, size=(N, con.m))
    phi = rng.normal(scale=1e-4, size=(N, con.m))
    if unfinished:
        p_a[-4:] = np.nan
        p_a[3, 0] = np.inf
    for fast, slow, arg in ((contact_force_n, tracking.contact_force_n_per_sample, lam),
                            (tracking.distance_across, tracking.distance_across_per_sample,
                             phi)):
        a, b = fast(con, p_a, arg), slow(con, p_a, arg)
        assert np.array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=1e-12, atol=0)
