"""The verdict, the measures and the metrics of a run equal those of the implementation they
replaced (frozen in :mod:`twin_evaluation` and :mod:`twin_tracking`), on runs of every kind:
the paper's scenarios on the DEM and SM plants, a contact run, a one-sided contact, a spatial
plane, a plant surface the controller does not know, a degraded, a contact-lost and a
diverged run; and :func:`first_failure` on logs broken on purpose, check by check.

Every metric to 1e-12 relative (NaN where the twin has NaN), every status and reason exactly."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import twin_evaluation as twin
import twin_tracking

from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.evaluation.outcome import classify_log, measures_of
from pin_dem.sim.loop.compiled.checks import first_failure
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario

RTOL = 1e-12


def _tight(name: str) -> Any:  # every tolerance exceeded: a long reason
    return load_scenario(name).replace(tolerances={
        "rms_tracking_m": 1e-9, "max_torque_nm": 1e-4, "base_attitude": 1e-9,
        "final_tracking": 1e-9, "final_tracking_trend": 1e-12, "final_force_trend": 1e-12,
        "force_floor": 1e-9, "force_relative": 1e-9})


RUNS = {
    "paper_nominal": lambda: load_scenario("paper_nominal"),
    "paper_disturbed": lambda: load_scenario("paper_disturbed"),
    "paper_disturbed_sm": lambda: load_scenario("paper_disturbed_sm"),
    "contact_sm_short": lambda: load_scenario("contact_sm_short"),
    # the plant's surface tilted and offset: the tracking error along it, not the controller's
    "plant_surface": lambda: load_scenario("paper_disturbed").replace(
        constraint={"plant_tilt_rad": 0.017, "plant_offset_m": 0.0019}),
    "spatial_plane": lambda: load_scenario("spatial_plane").replace(sim={"duration": 3.4}),
    "degraded": lambda: _tight("paper_disturbed"),
    "degraded_sm": lambda: _tight("contact_sm_short"),
    "contact_lost": lambda: load_scenario("paper_force"),
    # one-sided and finished: the separation measures
    "one_sided": lambda: load_scenario("paper_force").replace(contact={"pull_tolerance": 1e3}),
    "bilateral_force": lambda: load_scenario("paper_force").replace(
        contact={"unilateral": False}),
    "diverged": lambda: load_scenario("paper_nominal").replace(  # blows up in 4 samples
        sim={"duration": 0.5}, controller={"k0": 1e7}),
    "drifted": lambda: load_scenario("paper_disturbed").replace(  # stopped at 0.39 s
        sim={"duration": 0.5, "max_constraint_violation": 1e-13}),
}


@pytest.fixture(scope="module")
def runs() -> dict[str, Any]:
    return {name: simulate(make()) for name, make in RUNS.items()}


def _same(new: dict[str, Any], old: dict[str, Any], where: str) -> None:
    assert list(new) == list(old), f"{where}: keys {set(new) ^ set(old)} or their order"
    for key, b in old.items():
        a = new[key]
        if isinstance(b, float) and not isinstance(a, bool):
            assert isinstance(a, (float, int)), f"{where}: {key} = {a!r}, twin {b!r}"
            if math.isnan(b):
                assert math.isnan(a), f"{where}: {key} = {a!r}, twin NaN"
            else:
                assert a == b or abs(a - b) <= RTOL * max(abs(a), abs(b)), \
                    f"{where}: {key} = {a!r}, twin {b!r}"
        else:
            assert type(a) is type(b) and a == b, f"{where}: {key} = {a!r}, twin {b!r}"


def test_the_runs_cover_every_outcome(runs):
    statuses = {name: res.status for name, res in runs.items()}
    assert statuses["degraded"] == statuses["degraded_sm"] == "degraded"
    assert statuses["contact_lost"] == "contact_lost"
    assert statuses["diverged"] == statuses["drifted"] == "diverged"
    assert statuses["paper_disturbed"] == "ok" and statuses["one_sided"] in ("ok", "degraded")
    assert runs["plant_surface"].setup.plant_constraint is not None
    assert runs["spatial_plane"].setup.nominal.n_base == 3


@pytest.mark.parametrize("name", list(RUNS))
def test_verdict_and_metrics_equal_the_twin(runs, name):
    res = runs[name]
    L = res.log.trimmed()
    if res.status in ("ok", "degraded"):  # the verdict the run was given, the twin's
        assert (res.status, res.reason) == twin.classify_log(res.setup, L)
        _same(measures_of(res.setup, L), twin.measures_of(res.setup, L), name)
    _same(compute_metrics(res), twin.compute_metrics(res), name)
    saved, res.measures = res.measures, None  # the metrics measuring themselves
    try:
        _same(compute_metrics(res), twin.compute_metrics(res), f"{name} (no verdict)")
    finally:
        res.measures = saved


@pytest.mark.parametrize("name", ["bilateral_force", "paper_disturbed", "contact_sm_short"])
def test_one_sided_verdict_of_a_bilateral_log_equals_the_twin(runs, name):
    # the pressing study judges a bilateral run as if one-sided: separations, never touched
    res = runs[name]
    L = res.log.trimmed()
    m_new: dict[str, float] = {}
    m_old: dict[str, float] = {}
    assert classify_log(res.setup, L, one_sided=True, measured=m_new) == \
        twin.classify_log(res.setup, L, one_sided=True, measured=m_old)
    _same(m_new, m_old, name)
    for cut in (1, 2, 7):  # a log cut short: no final window, one sample
        Lc = {k: v[:cut] for k, v in L.items()}
        assert classify_log(res.setup, Lc, one_sided=True) == \
            twin.classify_log(res.setup, Lc, one_sided=True)
        _same(measures_of(res.setup, Lc), twin.measures_of(res.setup, Lc), f"{name}[:{cut}]")


def _buffer(res: Any) -> tuple[np.ndarray, dict[str, slice]]:
    from pin_dem.sim.loop.compiled.loop import CompiledLoop

    buf = res.log.data["t"].base
    assert buf is not None and buf.shape[1] == CompiledLoop.build(res.setup).layout.ny
    return buf[: res.log.count].copy(), CompiledLoop.build(res.setup).layout.slices()


@pytest.mark.parametrize("name", ["paper_disturbed", "one_sided", "paper_disturbed_sm"])
def test_first_failure_equals_the_twin_on_broken_logs(runs, name):
    pytest.importorskip("casadi", reason="the [fast] extra (casadi) is not installed")
    res = runs[name]
    assert res.backend.startswith("compiled")  # generated C or the VM: one buffer
    B, sl = _buffer(res)
    sc, setup = res.scenario, res.setup
    assert first_failure(B.T, sl, sc, setup) is None is twin_tracking.first_failure(
        B.T, sl, sc, setup)
    N = B.shape[0]
    breaks = {  # (column block, value) written at a sample
        "nan_q": ("q", np.nan), "nan_tau": ("tau", np.nan), "inf_tau": ("tau", np.inf),
        "drift": ("phi", 1.0), "drift_neg": ("phi", -1.0), "pull": ("lam", -1e4),
        "nan_lam": ("lam", np.nan), "singular": ("ratio", 0.0),
        "singular_nominal": ("ratio_nominal", 0.0), "nan_ratio": ("ratio_nominal", np.nan),
    }
    seen = set()
    for k in (0, 1, N // 3, N - 1):
        for what, (block, value) in breaks.items():
            for also in (None, "nan_q", "drift", "singular_nominal"):
                Y = B.copy()
                Y[k, sl[block]] = value
                if also is not None:  # a second break at the next sample or the same one
                    b2, v2 = breaks[also]
                    Y[min(k + (also == "drift"), N - 1), sl[b2]] = v2
                got = first_failure(Y.T, sl, sc, setup)
                assert got == twin_tracking.first_failure(Y.T, sl, sc, setup), (what, also, k)
                if got is None:  # a bilateral contact may pull; a NaN lambda alone passes
                    assert also is None and (what == "nan_lam" or (
                        what == "pull" and not sc.contact.unilateral)), (what, k)
                    continue
                seen.add(got[1].split(":")[0])
    assert {"SimulationDiverged", "SingularConfigurationError", "ControllerError"} <= seen
    if sc.contact.unilateral:
        assert "ContactLost" in seen


@pytest.mark.parametrize("name", ["spatial_plane", "paper_disturbed", "contact_sm_short"])
def test_a_log_with_non_finite_samples_equals_the_twin(runs, name):
    # the masked paths: NaN and inf rows in p, the reference, lambda, q_dem, tau_d (as a
    # failed run leaves its last sample, and worse), on a copy of the run's log
    from pin_dem.sim.loop.runlog import RunLog, RunResult

    res = runs[name]
    log = res.log
    data = {k: v.copy() for k, v in log.data.items()}
    n = log.count
    data["p"][n - 1] = np.nan
    data["p"][n // 2, -1] = np.inf
    data["x1d"][n // 3] = np.nan
    data["lam"][5] = np.nan
    data["q_dem"][n - 2] = np.nan
    data["taud"][7, 0] = np.nan
    bad = RunResult(res.setup, RunLog(log.n_samples, log.sizes, data, n), "failed", "x", 1.0)
    L = bad.log.trimmed()
    _same(measures_of(bad.setup, L), twin.measures_of(bad.setup, L), name)
    assert classify_log(bad.setup, L) == twin.classify_log(bad.setup, L)
    with np.errstate(all="ignore"):
        new, old = compute_metrics(bad), twin.compute_metrics(bad)
    _same(new, old, name)
    if name == "spatial_plane":  # a NaN end-effector angle counts as a rotation of pi
        assert new["max_orientation_error_rad"] == pytest.approx(np.pi)
