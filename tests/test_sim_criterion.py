"""Criterion (21) on a run: the identified unknown term against an independent construction."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.control.reduced_model import reduced_order_model
from pin_dem.sim.evaluation.criterion import hinf_criterion, identify_unknown_term
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario


def test_identified_term_is_F_a_plus_E_u_on_the_nominal_plant():
    """Plant = nominal model and no disturbance, so omega_x = 0 and the term identified from
    the closed loop must be L^T (F_a + E_u) of eq. (10), built here from the model and the
    reference with pddot_u by finite differences of the logged pdot."""
    res = simulate(load_scenario("paper_nominal").replace(sim={"duration": 0.5}))
    assert res.status == "ok"
    t, LtH, _, _ = identify_unknown_term(res)
    L = res.log.trimmed()
    setup = res.setup
    con, dem, ref = setup.constraint, setup.nominal, setup.reference
    p = setup.scenario.controller.p
    pddot = np.gradient(L["pdot"], t, axis=0)
    x1i = list(con.x1_index)
    expect = np.zeros_like(LtH)
    for k in range(len(t)):
        td = dem.task_dynamics(L["q"][k], L["v"][k])
        p_a, pdot_a = L["p"][k, 1:], L["pdot"][k, 1:]
        rom = reduced_order_model(td, con, p_a[x1i], pdot_a[x1i], p_a)
        x1d, x1d_dot, x1d_ddot, _ = ref.sample(t[k])
        s1 = p_a[x1i] - x1d
        s1dot = pdot_a[x1i] - x1d_dot
        F_a = td.M_efaa @ (rom.L @ (x1d_ddot - p * s1dot)) + rom.C_L @ (x1d_dot - p * s1)
        E_u = td.M_efau @ pddot[k, :1] + td.C_efau @ L["pdot"][k, :1]
        expect[k] = rom.L.T @ (F_a + E_u)
    inner = slice(5, -5)  # one-sided differences at the ends
    scale = np.abs(expect[inner]).max()
    assert scale > 1e-4  # the term is not trivially zero
    err = np.abs(LtH[inner] - expect[inner]).max() / scale
    # measured 1.6e-3: both sides differentiate logged 1 kHz signals across the held-torque
    # kinks. A wrong sign on the tau term (~100 % of the scale) or on M_bar s2dot (~20 %) is
    # caught; C_bar s2 is only ~5e-6 of the scale on this slow task.
    assert err < 3e-3


def test_criterion_is_evaluated_on_a_failed_run_up_to_the_failure():
    sc = load_scenario("paper_nominal").replace(controller={"Z_inv": 1e7, "M_theta": 1e9},
                                                sim={"duration": 0.5})
    res = simulate(sc)
    assert res.status == "diverged"
    out = hinf_criterion(res)
    assert np.isfinite(out["hinf_criterion_lhs"]) and np.isfinite(out["hinf_criterion_rhs"])
    assert 5 <= out["hinf_criterion_samples"] <= res.log.count
    assert "wiring" in out["hinf_criterion_kind"]


def _flip_network_sign(ctrl):
    """Mis-wire the paper law: tau = J_bar_aa^{-1}[-Xi Theta - k0 T s2 - J_c^T lambda_c]
    (the sign of the network term of eq. (23) flipped; the adaptive law (22) unchanged)."""
    net = ctrl._network_term
    ctrl._network_term = lambda meas, reference=False: -net(meas, reference)
    return ctrl


def test_wiring_check_21_holds_on_the_law_and_fails_on_a_miswired_one():
    """The check that (21) is: the same run (disturbed case, 2 s) with the law as written
    satisfies it, with the network term's sign flipped it does not. Measured: lhs/rhs = 0.76
    wired, 1.03 mis-wired (the flipped run still finishes: the failure is the inequality's)."""
    from pin_dem.sim.setup.build import build

    sc = load_scenario("paper_disturbed").replace(sim={"duration": 2.0})
    good = hinf_criterion(simulate(sc))
    setup = build(sc)
    _flip_network_sign(setup.controller)
    bad_run = simulate(setup)
    bad = hinf_criterion(bad_run)
    assert good["hinf_criterion_holds"]
    assert good["hinf_criterion_lhs"] < 0.9 * good["hinf_criterion_rhs"]
    assert bad_run.log.count == 2001
    assert not bad["hinf_criterion_holds"]
    assert bad["hinf_criterion_lhs"] > bad["hinf_criterion_rhs"]


def _worst_relative(a, b) -> float:
    """Largest |a - b| over the largest |b| (0 for empty arrays)."""
    if b.size == 0:
        return 0.0
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize("controller", [{}, {"kind": "hinf_no_nn"}, {"variant": "coupled"},
                                        {"Z_inv": 1e7, "M_theta": 1e9}])
def test_batched_identification_equals_the_per_sample_one(controller):
    """The reduced model (8) formed for all samples at once equals the clear per-sample
    construction through reduced_order_model to 1e-12 (with the network, without it, the
    coupled variant, and a run that diverges: the same truncation)."""
    from pin_dem.sim.evaluation.criterion import identify_unknown_term_per_sample

    sc = load_scenario("paper_disturbed").replace(sim={"duration": 0.3}, controller=controller)
    res = simulate(sc)
    fast, slow = identify_unknown_term(res), identify_unknown_term_per_sample(res)
    assert fast[0].shape[0] > 5
    for a, b in zip(fast, slow, strict=True):
        assert a.shape == b.shape
        assert _worst_relative(a, b) < 1e-12


def test_batched_identification_on_a_curved_constraint():
    """Circle: L varies and Ldot is not zero, so the per-sample constraint path is used; it
    equals the per-sample construction to 1e-12, and the C_bar term is not trivially zero."""
    from pin_dem.sim.evaluation.criterion import identify_unknown_term_per_sample

    sc = load_scenario("paper_nominal").replace(
        constraint={"kind": "circle", "normal": (-1.0, -1.0), "radius": 0.3},
        sim={"duration": 0.3})
    res = simulate(sc, backend="python")
    assert not res.setup.constraint.is_affine
    fast, slow = identify_unknown_term(res), identify_unknown_term_per_sample(res)
    assert fast[0].shape[0] == res.log.count
    for a, b in zip(fast, slow, strict=True):
        assert _worst_relative(a, b) < 1e-12
