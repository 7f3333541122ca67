"""The contact controller's law (control.contact_law) traced on CasADi
(sim.loop.compiled.contact) against the numpy controller that evaluates the same source:
along the Python loop's runs of contact_sm (rigid SM plant), contact_mujoco (MuJoCo plant)
and contact_spatial (spatial arm, SM plant), every sample's tau, next controller state, s~
and lambda_c agree to 1e-10 in units of max |x| (relative to the quantity's own size), and an
edit of the shared source moves both (and the MuJoCo loop's controller function built on the
trace)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi", reason="the [fast] extra (casadi) is not installed")

from pin_dem.control import contact_law  # noqa: E402
from pin_dem.sim.loop.compiled.contact import (  # noqa: E402
    contact_function,
    contact_numbers,
    controller_state,
    set_controller_state,
)
from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.setup.build import build  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

TOL = 1e-10


def _recorded_run(name: str, duration: float, contact: dict | None = None):
    """(setup, [(measurement, z before, tau, z after, s~, lambda_c)]) of a Python run
    (``contact``: switches of the contact controller's ablation)."""
    if name.endswith("mujoco"):
        pytest.importorskip("mujoco")
    sc = load_scenario(name).replace(sim={"duration": duration})
    if contact:
        sc = sc.replace(controller={"contact": contact})
    setup = build(sc)
    ctrl = setup.controller
    records = []
    step = ctrl.step

    def recording(meas, ref):
        z0 = controller_state(ctrl)
        tau = step(meas, ref).copy()
        records.append(((meas.t, meas.q.copy(), meas.qdot_m.copy(), meas.p.copy(),
                         meas.pdot.copy(), meas.lam.copy()), z0, tau, controller_state(ctrl),
                        ctrl.s_tilde.copy(), ctrl.lambda_c.copy()))
        return tau

    ctrl.step = recording
    res = simulate(setup, backend="python")
    assert res.status == "ok" or contact, res.reason  # an ablation may lose the contact
    return setup, records


def _scaled(a: np.ndarray) -> float:
    """The quantity's own size (the contact signals are small: tau ~ 1e-2 N m)."""
    return float(np.abs(a).max())


ABLATION = {"coupled": False, "consistent": False, "com": False}


@pytest.mark.parametrize(("name", "contact"), [
    ("contact_sm", None), ("contact_mujoco", None), ("contact_spatial", None),
    *[("contact_sm", {k: False}) for k in ABLATION]], ids=str)
def test_casadi_contact_law_equals_the_controller_along_a_run(name: str,
                                                              contact: dict | None) -> None:
    setup, records = _recorded_run(name, 0.6 if name != "contact_spatial" and not contact
                                   else 0.2, contact)
    cf = contact_function(setup)
    theta = contact_numbers(setup)
    f = cf.F
    cols = list(zip(*records, strict=True))
    meas = [np.array([r[i] for r in cols[0]]).reshape(len(records), -1) for i in range(6)]
    Z0 = np.array(cols[1])
    out = f.map(len(records))(*[m.T for m in meas], Z0.T, theta)
    for k, (what, want) in enumerate((("tau", cols[2]), ("z_next", cols[3]),
                                      ("s_tilde", cols[4]), ("lam_c", cols[5]))):
        want = np.array(want)
        got = np.asarray(out[k]).T
        diff = float(np.abs(got - want).max())
        assert diff <= TOL * _scaled(want), f"{name} {what}: {diff:.2e}"
    # the nominal Jacobian's Hadamard ratio, as the controller's singularity check reads it
    from pin_dem.task_space import hadamard_ratio

    ratio = np.asarray(out[6]).ravel()
    for i in (0, len(records) - 1):
        J = setup.nominal.task_jacobian(meas[1][i])
        assert ratio[i] == pytest.approx(hadamard_ratio(J)[1], rel=1e-12)
    # the run exercised the law: it pressed (lambda_c > 0), adapted and moved the CoM
    lam_c, z = np.array(cols[5]), np.array(cols[3])
    P, m = cf.n_theta, cf.m
    assert lam_c.max() > 0.0
    parts = {"Theta": slice(0, P), "xi": slice(P, P + m),
             "mu_hat": slice(P + m, P + m + 1), "cdot": slice(P + m + 1, None)}
    if contact == {"com": False}:
        del parts["cdot"]  # no CoM prediction: c' stays 0
    for part, sl in parts.items():
        assert np.abs(z[:, sl]).max() > 0.0, f"{part} never moved"


def test_an_edit_of_the_contact_law_moves_numpy_and_casadi(monkeypatch) -> None:
    """Patch control.contact_law.step (tau plus a constant): the numpy controller and the
    CasADi function traced afterwards both move by exactly that constant."""
    setup, records = _recorded_run("contact_sm", 0.01)
    m0, z0, tau0 = records[-1][0], records[-1][1], records[-1][2]
    theta = contact_numbers(setup)
    orig = contact_law.step
    delta = np.array([0.01, -0.02])

    def edited(xp, *a, **k):
        out = orig(xp, *a, **k)
        return out._replace(tau=out.tau + xp.asarray(delta))

    monkeypatch.setattr(contact_law, "step", edited)
    ctrl = setup.controller
    set_controller_state(ctrl, z0)
    from pin_dem.control import Measurement

    tau_np = ctrl.step(Measurement(*m0), setup.reference)  # the controller's own step
    tau_ca = np.asarray(contact_function(setup).F(*m0, z0, theta)[0]).ravel()
    np.testing.assert_allclose(tau_np - tau0, delta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tau_ca - tau0, delta, rtol=0, atol=1e-10)
    # the controller function of the compiled MuJoCo loop, built now, wraps the same trace
    from pin_dem.sim.loop.compiled.controller_fn import (
        build_controller_graph,
        controller_numbers,
    )

    fresh = build(setup.scenario)  # the recorded one's step is replaced on the instance
    G = build_controller_graph(fresh, verbose=False)
    tau_g = np.asarray(G(m0[0], np.concatenate(m0[1:]), z0, controller_numbers(fresh))[0])
    np.testing.assert_allclose(tau_g.ravel() - tau0, delta, rtol=0, atol=1e-10)
