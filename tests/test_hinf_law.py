"""The control law's one source (control.hinf_law) and its three evaluations.

``hinf_law.step`` evaluated on numpy (the controller's fast namespace and its clear twin's)
equals its CasADi evaluation to 1e-12 at random states covering the three branches of the
adaptive law (inside the ball, the tangent projection on the sphere, the radial map after a
step outside); and an edit of the shared source changes the controller's ``step``, its
``step_reference`` and the compiled period alike (the three paths evaluate one function:
none keeps a copy of its own).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from pin_dem.control import Measurement, baseline_law, hinf_law
from pin_dem.control.xp import NUMPY, NUMPY_REFERENCE

TOL = 1e-12


def _case(rng: np.random.Generator, n: int, network: bool, radius: str) -> tuple:
    """(numbers, arguments of hinf_law.step) for a random state; ``radius``: where Theta
    sits relative to the ball ("inside", "sphere" or "edge" = just inside)."""
    r, m = n - 1, 1
    sizes = (7,) * n
    offsets = tuple(int(o) for o in np.cumsum((0,) + sizes))
    P = offsets[-1]
    M_theta = 2.0
    num = hinf_law.HinfNumbers(
        p=1.5, k0T=hinf_law.gain_matrix(rng.normal(size=(n, r)), rng.uniform(5, 60, r)),
        k_lambda=0.5, dt=1e-3,
        W=rng.normal(size=(P, 5 * n)) if network else None,
        b=rng.normal(size=P) if network else None,
        offsets=offsets if network else (), Z_inv=rng.uniform(0.5, 2e3), M_theta=M_theta)
    Theta = rng.normal(size=P if network else 0)
    if network:
        scale = {"inside": 0.3, "sphere": 1.0, "edge": 1.0 - 1e-6}[radius]
        Theta *= scale * M_theta / np.linalg.norm(Theta)
    G = rng.normal(size=(n, n)) + 3.0 * np.eye(n)
    state = dict(x1=rng.normal(size=r), x1dot=rng.normal(size=r), x1d=rng.normal(size=r),
                 x1d_dot=rng.normal(size=r), lam=rng.normal(size=m), lam_d=rng.normal(size=m),
                 L=rng.normal(size=(n, r)), J_c=rng.normal(size=(m, n)), G=G, Theta=Theta)
    net_in = tuple(rng.normal(size=n) for _ in range(5))
    return num, state, net_in


def _numpy_sample(xp, num, state, net_in):
    x_e, Xi, h = hinf_law.network_term(xp, num, net_in, state["Theta"])
    out = hinf_law.step(xp, num, **state, Xi=Xi, h=h)
    return out, x_e


def _casadi_sample(num, state, net_in):
    """hinf_law.step traced on SX symbols for every state input, evaluated at ``state``."""
    ca = pytest.importorskip("casadi")
    from pin_dem.control.xp_casadi import CASADI

    sym = {k: ca.SX.sym(k, *(np.shape(v) + (1,))[:2]) for k, v in state.items()}
    sym_in = tuple(ca.SX.sym(f"in{i}", v.size) for i, v in enumerate(net_in))
    x_e, Xi, h = hinf_law.network_term(CASADI, num, sym_in if num.W is not None else None,
                                       sym["Theta"])
    out = hinf_law.step(CASADI, num, **sym, Xi=Xi, h=h)
    proj = ca.SX(float(out.projected)) if isinstance(out.projected, bool) else out.projected
    f = ca.Function("law", [*sym.values(), *sym_in],
                    [out.tau, out.Theta_next, Xi, out.s1, out.s2, out.lam_c, proj])
    return [np.asarray(v) for v in f(*state.values(), *net_in)]


def _close(a, b, what: str) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.size == b.size, what
    scale = max(float(np.abs(b).max()) if b.size else 0.0, 1.0)
    diff = float(np.abs(a.ravel() - b.ravel()).max()) if b.size else 0.0
    assert diff <= TOL * scale, f"{what}: {diff:.2e}"


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("network", [True, False], ids=["network", "no_network"])
def test_numpy_equals_casadi_evaluation_at_random_states(n: int, network: bool) -> None:
    pytest.importorskip("casadi")
    rng = np.random.default_rng(20 + n)
    branches = set()
    for k in range(30):
        radius = ("inside", "sphere", "edge")[k % 3]
        num, state, net_in = _case(rng, n, network, radius)
        fast, x_e = _numpy_sample(NUMPY, num, state, net_in)
        ref, _ = _numpy_sample(NUMPY_REFERENCE, num, state, net_in)
        sym = _casadi_sample(num, state, net_in)
        for i, name in enumerate(("tau", "Theta_next", "Xi", "s1", "s2", "lam_c")):
            _close(getattr(fast, name), sym[i], f"{name} (numpy vs casadi)")
            _close(getattr(ref, name), getattr(fast, name), f"{name} (reference vs fast)")
        assert bool(fast.projected) == bool(sym[6].item() > 0.5)
        if network:
            nrm0 = np.linalg.norm(state["Theta"])
            nrm1 = np.linalg.norm(fast.Theta_next)
            assert nrm1 <= num.M_theta * (1 + 1e-15)
            branches.add("inside" if not fast.projected else
                         "tangent" if nrm0 >= (1 - 1e-12) * num.M_theta else "radial")
            assert x_e is not None and x_e.shape == (5 * n,)
    if network:  # the random states reach every branch of eq. (22)
        assert branches == {"inside", "tangent", "radial"}, branches


def test_the_law_alone_against_eq23_by_hand() -> None:
    """tau and the Euler step of eq. (22) written out with numpy, independently."""
    rng = np.random.default_rng(3)
    num, state, net_in = _case(rng, 2, True, "inside")
    out, x_e = _numpy_sample(NUMPY, num, state, net_in)
    x_e_hand = np.concatenate(net_in)
    hid = np.tanh(num.W @ x_e_hand + num.b)
    Xi = np.zeros((2, 14))
    Xi[0, :7], Xi[1, 7:] = hid[:7], hid[7:]
    s1 = state["x1"] - state["x1d"]
    s2 = state["x1dot"] - state["x1d_dot"] + 1.5 * s1
    lam_c = state["lam_d"] - 0.5 * (state["lam"] - state["lam_d"])
    b = Xi @ state["Theta"] - num.k0T @ s2 - state["J_c"].T @ lam_c
    np.testing.assert_allclose(out.tau, np.linalg.solve(state["G"], b), rtol=1e-13, atol=0)
    Theta = state["Theta"] - num.dt * num.Z_inv * Xi.T @ state["L"] @ s2
    np.testing.assert_allclose(out.Theta_next, Theta, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(x_e, x_e_hand)


def test_control_does_not_import_casadi() -> None:
    """casadi (the [fast] extra) is imported only by control.xp_casadi, on demand."""
    code = ("import sys\nimport pin_dem.control, pin_dem.control.hinf_law\n"
            "import pin_dem.control.xp\nassert 'casadi' not in sys.modules, 'casadi imported'\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr


def _patched(name: str):
    """An edit of the shared source: the function ``name`` of control.hinf_law (or of
    control.baseline_law), changed."""
    mod = baseline_law if name in ("model_term", "pd_force") else hinf_law
    orig = getattr(mod, name)
    delta = np.array([0.3, -0.2])
    if name == "hinf_bracket":  # the bracket of eq. (23) plus a constant [N m]
        return mod, lambda xp, *a: orig(xp, *a) + xp.asarray(delta)
    if name == "regressor":     # the hidden layer doubled (eqs. 11-12)
        return mod, lambda xp, W, b, o, x_e: 2.0 * orig(xp, W, b, o, x_e)
    if name == "model_term":    # the baselines' model term plus a constant [N m]
        return mod, lambda *a: orig(*a) + _col(a[0], delta)
    if name == "pd_force":      # the PD baseline's torque plus a constant [N m]
        def pd(xp, *a):
            tau, *rest = orig(xp, *a)
            return (tau + xp.asarray(delta), *rest)
        return mod, pd
    # the adaptive law's Euler step, doubled (eq. 22)
    return mod, lambda xp, Theta, y, *a: orig(xp, Theta, 2.0 * y, *a)


def _col(like, v: np.ndarray):
    """``v`` shaped as ``like``'s vectors: 1-D for numpy, a column for CasADi."""
    return v if isinstance(like, np.ndarray) else v.reshape(-1, 1)


def _three_paths(sc) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(tau, Theta after the period) of the first sample: fast step, clear twin, compiled
    period, and the compiled controller alone (sim.loop.compiled.controller_fn)."""
    pytest.importorskip("casadi")
    from pin_dem.sim.loop.compiled.controller_fn import (
        build_controller_graph,
        controller_numbers,
    )
    from pin_dem.sim.loop.compiled.numbers import period_numbers
    from pin_dem.sim.loop.compiled.period import build_graph
    from pin_dem.sim.setup.build import build

    out = {}
    for path in ("step", "step_reference"):
        setup = build(sc)
        plant, ctrl = setup.plant, setup.controller
        plant.accel(plant.t, plant.q, plant.v, np.zeros(plant.n))
        o = plant.output()
        meas = Measurement(o.t, o.q_dem, o.qdot_m, o.p, o.pdot, o.lam)
        ctrl.reset(meas)
        tau = getattr(ctrl, path)(meas, setup.reference).copy()
        out[path] = (tau, ctrl.Theta.copy())
    setup = build(sc)
    F, lay = build_graph(setup, verbose=False)  # built now: no cache between the edits
    amp = np.asarray(sc.disturbance.amplitude, float)
    x0 = np.concatenate([setup.plant.q, setup.plant.v, np.zeros(lay.n),
                         setup.controller.Theta, amp])
    x_next, y = F(x0, 0.0, np.zeros(F.size1_in(2)), period_numbers(setup))
    nq, nv, n, nth = lay.nq, lay.nv, lay.n, lay.n_theta
    out["compiled"] = (np.asarray(y).ravel()[lay.slices()["tau"]],
                       np.asarray(x_next).ravel()[nq + nv + n:nq + nv + n + nth])
    # the compiled controller alone (the MuJoCo plant's): the same law.step
    setup = build(sc)
    plant = setup.plant
    plant.accel(plant.t, plant.q, plant.v, np.zeros(plant.n))
    o = plant.output()
    G = build_controller_graph(setup, verbose=False)
    tau, Th, _ = G(o.t, np.concatenate([o.q_dem, o.qdot_m, o.p, o.pdot, o.lam]),
                   setup.controller.Theta, controller_numbers(setup))
    out["compiled_controller"] = (np.asarray(tau).ravel(), np.asarray(Th).ravel())
    return out


@pytest.mark.parametrize(("kind", "name"), [
    ("adaptive_hinf", "hinf_bracket"), ("adaptive_hinf", "regressor"),
    ("adaptive_hinf", "adaptive_rate"), ("model_based", "model_term"),
    ("model_based", "hinf_bracket"), ("pd_force", "pd_force")])
def test_an_edit_of_the_shared_law_changes_all_three_paths(kind: str, name: str,
                                                           monkeypatch) -> None:
    """Patch one function of control.hinf_law: the fast step, the clear twin, the compiled
    period and the compiled controller (built afresh) all move, by the same amount (to
    1e-10, the compiled path's tolerance): there is no second copy of the law to forget."""
    from pin_dem.sim.setup.build import build
    from pin_dem.sim.setup.scenario import load_scenario

    sc = load_scenario("paper_disturbed").replace(sim={"duration": 0.01},
                                                  controller={"kind": kind})
    # a start moving along the line (s~2 != 0 at the first sample: eq. 22 acts at once)
    pdem = build(sc).plant_dem
    q0 = np.asarray(sc.initial.q, float)
    v0 = np.linalg.solve(pdem.task_jacobian(q0), [0.0, 0.05, -0.05])
    sc = sc.replace(initial={"v": v0.tolist()})
    before = _three_paths(sc)
    mod, edited = _patched(name)
    monkeypatch.setattr(mod, name, edited)
    after = _three_paths(sc)
    deltas = {}
    for path in before:
        for i, what in enumerate(("tau", "Theta")):
            d = after[path][i] - before[path][i]
            deltas[path, what] = d
    moved = [what for what in ("tau", "Theta")
             if deltas["step", what].size and np.abs(deltas["step", what]).max() > 1e-9]
    assert moved, f"patching {name} changed nothing"
    for what in moved:
        for path in ("step_reference", "compiled", "compiled_controller"):
            np.testing.assert_allclose(deltas[path, what], deltas["step", what], rtol=0,
                                       atol=1e-10, err_msg=f"{path} {what}")
