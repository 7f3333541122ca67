"""Controllers: measurement-only inputs, eq. (23) by hand, closed loop on the paper's DEM."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from control_plant import KKTPlant, simulate

from pin_dem import DEMModel
from pin_dem.control import (
    AdaptiveNNHinfController,
    CircleConstraint,
    HinfController,
    LawGains,
    LineConstraint,
    Measurement,
    ModelBasedHinfController,
    NeuralNetwork,
    PDForceController,
    QuinticReference,
    input_map,
)
from pin_dem.errors import ControllerError, DimensionError

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {"t", "q", "qdot_m", "p", "pdot", "lam"}
Q0 = np.array([0.0, 1.6, 1.2])      # where J_bar_aa and the coupled map agree in sign


@pytest.fixture(scope="module")
def dem() -> DEMModel:
    return DEMModel.from_urdf(ROOT / "urdf" / "uarm_dem.urdf")


@pytest.fixture(scope="module")
def setup(dem: DEMModel):
    p0 = dem.task_vector(Q0)
    c = LineConstraint.paper(p0[1:])
    ref = QuinticReference([p0[1]], [p0[1] + 0.1], tf=3.0, lambda_d=lambda t: [0.2 * np.sin(t)])
    return c, ref


class Guarded:
    """A measurement proxy that raises on anything but the six sensor fields, private and
    dunder attributes included (``__getattribute__``, so nothing reads around it), and
    records which fields were read."""

    def __init__(self, meas: Measurement) -> None:
        object.__setattr__(self, "_m", meas)
        object.__setattr__(self, "_seen", set())

    def __getattribute__(self, name: str):
        if name not in ALLOWED:
            raise AttributeError(f"controller tried to read '{name}'")
        object.__getattribute__(self, "_seen").add(name)
        return getattr(object.__getattribute__(self, "_m"), name)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"controller tried to write '{name}'")


def _seen(g: Guarded) -> set[str]:
    return set(object.__getattribute__(g, "_seen"))


def _controllers(dem, c):
    net = NeuralNetwork.paper_default(2)
    return {
        "nn_paper": AdaptiveNNHinfController(dem, c, net, Z=0.01,
                                             Theta0=np.linspace(-1, 1, net.n_params)),
        "nn_coupled": AdaptiveNNHinfController(dem, c, net, Z=0.01, variant="coupled"),
        "hinf": HinfController(dem, c),
        "model": ModelBasedHinfController(dem, c),
        "pd": PDForceController(dem, c),
    }


def test_measurement_has_only_sensor_fields() -> None:
    assert {f.name for f in dataclasses.fields(Measurement)} == ALLOWED


#: what each law reads (without the per-step shape checks, which read every array's shape)
READS = {
    "nn_paper": ALLOWED,                          # qdot_m: network input, eq. (14)
    "nn_coupled": ALLOWED,
    "hinf": ALLOWED - {"qdot_m"},                 # no network: joint rates not needed
    "model": ALLOWED - {"qdot_m"},                # rates estimated as J^{-1} pdot
    "pd": ALLOWED - {"qdot_m"},
}


def test_controllers_read_only_the_measurement(dem, setup, monkeypatch) -> None:
    """Same torques from the measurement and from a guarded proxy of it, each controller on
    its own DEMModel (the plant's Pinocchio Data holds the plant's rates, so a shared model
    could leak them), and exactly the fields of READS read."""
    import pin_dem.control.controller as control_controller

    c, ref = setup
    rng = np.random.default_rng(3)
    plant = KKTPlant(dem, c, Q0, np.zeros(3))
    meas = plant.measure()
    meas = dataclasses.replace(meas, qdot_m=rng.normal(size=2) * 0.1,
                               pdot=np.concatenate([[0.1], c.L([0.0]) @ [0.05]]), lam=[0.3])
    for checked in (True, False):
        if not checked:   # the laws' own reads, without the shape checks of reset/step
            monkeypatch.setattr(control_controller, "check_measurement",
                                lambda *args, **kw: None)
        for name in READS:
            own_a = DEMModel.from_urdf(ROOT / "urdf" / "uarm_dem.urdf")
            own_b = DEMModel.from_urdf(ROOT / "urdf" / "uarm_dem.urdf")
            a, b = _controllers(own_a, c)[name], _controllers(own_b, c)[name]
            a.reset(meas)
            g = Guarded(meas)
            b.reset(g)  # type: ignore[arg-type]
            for _ in range(3):
                ta, tb = a.step(meas, ref), b.step(g, ref)  # type: ignore[arg-type]
                np.testing.assert_array_equal(ta, tb)
            assert _seen(g) == (ALLOWED if checked else READS[name]), name


def test_eq23_by_hand(dem, setup) -> None:
    """tau = J_bar_aa^{-1}[Xi Theta - k0 T s2 - J_c^T lambda_c], Theta advanced by eq. (22)."""
    c, ref = setup
    net = NeuralNetwork.paper_default(2)
    th0 = np.linspace(-1, 1, net.n_params)
    g = LawGains(p=1.5, k0=55.0, k_lambda=0.5)
    ctl = AdaptiveNNHinfController(dem, c, net, g, Z=0.5, Theta0=th0, dt=1e-3)
    q = Q0 + [0.05, 0.01, -0.02]
    p = dem.task_vector(q)
    meas = Measurement(t=0.7, q=q, qdot_m=[0.1, -0.2], p=p,
                       pdot=[0.3, 0.02, -0.01], lam=[0.4])
    ctl.reset(meas)
    tau = ctl.step(meas, ref)
    x1d, x1dd, x1ddd, lamd = ref.sample(0.7)
    x1, x1dot = p[1:2], np.array([0.02])
    s1 = x1 - x1d
    s2 = x1dot - x1dd + 1.5 * s1
    pad = np.array([x1d[0], c.sigma(x1d)[0]])
    x_e = np.concatenate([q[1:], [0.1, -0.2], pad, c.L(x1d) @ x1dd, c.L(x1d) @ x1ddd])
    Xi = net.Xi(x_e)
    lam_c = lamd - 0.5 * (0.4 - lamd)
    tm = dem.task_mass(q)
    b = Xi @ th0 - 55.0 * np.array([1.0, 0.0]) * s2[0] - np.array([-1.0, -1.0]) * lam_c[0]
    np.testing.assert_allclose(tau, np.linalg.solve(tm.J_bar_aa, b), rtol=1e-12)
    np.testing.assert_allclose(ctl.s_tilde, np.concatenate([s1, s2]), atol=1e-15)
    np.testing.assert_allclose(ctl.Theta, th0 - 1e-3 / 0.5 * Xi.T @ c.L(x1) @ s2, rtol=1e-12)
    # coupled map = J_bar_aa - M_au M_uu^{-1} J_bar_ua
    Jt = tm.J_bar_aa - tm.M_efau @ np.linalg.solve(tm.M_efuu, tm.J_bar_ua)
    np.testing.assert_allclose(input_map(tm, "coupled"), Jt, rtol=1e-12)


def test_state_is_read_only_and_order_enforced(dem, setup) -> None:
    c, ref = setup
    ctl = AdaptiveNNHinfController(dem, c, NeuralNetwork.paper_default(2))
    plant = KKTPlant(dem, c, Q0, np.zeros(3))
    with pytest.raises(ControllerError):
        ctl.step(plant.measure(), ref)
    ctl.reset(plant.measure())
    ctl.step(plant.measure(), ref)
    for arr in (ctl.Theta, ctl.s_tilde, ctl.lambda_c, ctl.tau):
        with pytest.raises(ValueError):
            arr[0] = 1.0
    bad = dataclasses.replace(plant.measure(), lam=[0.0, 0.0])
    with pytest.raises(DimensionError):
        ctl.reset(bad)
    with pytest.raises(ControllerError):
        AdaptiveNNHinfController(dem, c, None, variant="literal")  # type: ignore[arg-type]


def test_closed_loop_nominal_one_second(dem, setup) -> None:
    """Nominal plant, 1 s of the paper's task (lambda^d = 0.2 sin t): the model-based law is
    exact up to integration error; the fast network (Z^{-1} = 100) of the coupled law cuts the
    H-infinity-only RMS error by more than 5x; the weight bound holds with projection active."""
    c, _ = setup
    p0 = dem.task_vector(Q0)
    ref = QuinticReference([p0[1]], [p0[1] + 0.1], tf=3.0)
    res = {}
    net = NeuralNetwork.paper_default(2)
    for name, ctl in {
        "model": ModelBasedHinfController(dem, c),
        "hinf_coupled": HinfController(dem, c, variant="coupled"),
        "nn_coupled": AdaptiveNNHinfController(dem, c, net, Z=0.01, variant="coupled"),
        "nn_bounded": AdaptiveNNHinfController(dem, c, net, Z=0.01, variant="coupled",
                                               M_theta=1e-3),
    }.items():
        res[name] = simulate(KKTPlant(dem, c, Q0, np.zeros(3)), ctl, ref, T=1.0)
    assert res["model"].max_tracking_error < 1e-6
    assert res["model"].rms_force_error < 1e-4
    assert np.abs(res["model"].phi).max() < 1e-9
    r_h, r_nn = res["hinf_coupled"].rms_tracking_error, res["nn_coupled"].rms_tracking_error
    assert r_h < 1e-3
    assert r_nn < r_h / 5
    assert res["nn_bounded"].theta_norm.max() <= 1e-3 * (1 + 1e-15)
    assert res["nn_bounded"].theta_norm.max() > 0.99e-3          # projection really acted


def test_step_checks_shapes_and_reference(dem, setup) -> None:
    """Every step checks a user-built measurement (not a trusted one) and the reference's
    sizes: a 2-entry p, a wrong-length lam, a reference with wrong r or m, or a lambda^d(t)
    of the wrong length raise named errors instead of wrong torques or numpy errors."""
    from pin_dem.control.measurement import is_trusted

    c, ref = setup
    plant = KKTPlant(dem, c, Q0, np.zeros(3))
    good = plant.measure()
    for ctl in _controllers(dem, c).values():
        ctl.reset(good)
        ctl.step(good, ref)
        with pytest.raises(DimensionError, match="measurement.p"):
            ctl.step(dataclasses.replace(good, p=good.p[1:], pdot=good.pdot[1:]), ref)
        with pytest.raises(DimensionError, match="measurement.lam"):
            ctl.step(dataclasses.replace(good, lam=[0.1, 0.2]), ref)
        with pytest.raises(DimensionError, match="measurement.qdot_m"):
            ctl.step(dataclasses.replace(good, qdot_m=[0.1]), ref)
        with pytest.raises(DimensionError, match="reference"):
            ctl.step(good, QuinticReference([0.0, 0.0], [0.1, 0.1]))
        with pytest.raises(DimensionError, match="reference"):
            ctl.step(good, QuinticReference([0.0], [0.1], m=2))
        with pytest.raises(DimensionError, match="reference"):
            ctl.reset(good, QuinticReference([0.0], [0.1], m=2))
        with pytest.raises(ControllerError, match="Reference"):
            ctl.step(good, object())  # type: ignore[arg-type]
        bad_lam = QuinticReference([0.0], [0.1], lambda_d=lambda t: [0.0, 1.0])
        with pytest.raises(DimensionError, match="lambda_d"):
            ctl.step(good, bad_lam)
    tr = Measurement.trusted(good.t, good.q, good.qdot_m, good.p, good.pdot, good.lam)
    assert is_trusted(tr) and not is_trusted(good)
    assert not is_trusted(dataclasses.replace(tr, t=1.0))   # replace() validates again
    assert not is_trusted(Guarded(tr))  # type: ignore[arg-type]
    a, b = HinfController(dem, c), HinfController(dem, c)
    a.reset(good, ref)
    b.reset(good)
    np.testing.assert_array_equal(a.step(tr, ref), b.step(good, ref))


def _circle_setup(dem):
    p0 = dem.task_vector(Q0)
    c = CircleConstraint.through(p0[1:], p0[1:] + np.array([-0.15, -0.2]))
    return p0, c


@pytest.mark.parametrize("twin", [False, True], ids=["step", "step_reference"])
def test_eq23_by_hand_on_a_circle(dem, twin: bool) -> None:
    """Eq. (23) on a constraint with Ldot != 0 and a measured p_a *off* the constraint: L and
    J_c at the on-constraint point [x1; sigma(x1)], the network input of eq. (14) with
    pddot_a^d = L x1dddot^d + Ldot x1ddot^d, all written out by hand for the circle
    (Gamma = -(x - c_x)/(y - c_y), Gamma_dot = -rho^2 xdot / (y - c_y)^3)."""
    p0, c = _circle_setup(dem)
    cx, cy = c.center
    rho = c.radius
    ref = QuinticReference([p0[1]], [p0[1] + 0.05], tf=3.0, lambda_d=0.3)
    net = NeuralNetwork.paper_default(2)
    th0 = np.linspace(-1, 1, net.n_params)
    ctl = AdaptiveNNHinfController(dem, c, net, LawGains(1.5, 55.0, 0.5), Z=0.5, Theta0=th0)
    q = Q0 + [0.02, 0.01, -0.02]
    p = dem.task_vector(q) + [0.0, 0.0, 0.004]                 # y off the circle by ~mm
    meas = Measurement(t=0.7, q=q, qdot_m=[0.1, -0.2], p=p, pdot=[0.3, 0.02, -0.01],
                       lam=[0.4])
    assert abs(c.phi(p[1:])[0]) > 5e-4
    ctl.reset(meas)
    tau = ctl.step_reference(meas, ref) if twin else ctl.step(meas, ref)

    def y_on(x: float) -> float:
        return cy + np.sqrt(rho**2 - (x - cx) ** 2)

    def L_of(x: float) -> np.ndarray:
        return np.array([[1.0], [-(x - cx) / (y_on(x) - cy)]])

    x1d, x1dd, x1ddd, lamd = ref.sample(0.7)
    assert abs(x1dd[0]) > 1e-3
    x1, x1dot = p[1], 0.02
    s1 = x1 - x1d[0]
    s2 = x1dot - x1dd[0] + 1.5 * s1
    L = L_of(x1)                                               # at [x1; sigma(x1)], not p_a
    Jc = np.array([[x1 - cx, y_on(x1) - cy]]) / rho
    Ld = L_of(x1d[0])
    Ldot = np.array([[0.0], [-rho**2 * x1dd[0] / (y_on(x1d[0]) - cy) ** 3]])
    pad = [x1d[0], y_on(x1d[0])]
    x_e = np.concatenate([q[1:], [0.1, -0.2], pad, Ld[:, 0] * x1dd[0],
                          Ld[:, 0] * x1ddd[0] + Ldot[:, 0] * x1dd[0]])
    Xi = net.Xi(x_e)
    lam_c = lamd[0] - 0.5 * (0.4 - lamd[0])
    b = Xi @ th0 - 55.0 * np.array([1.0, 0.0]) * s2 - Jc[0] * lam_c
    tm = dem.task_mass(q)
    np.testing.assert_allclose(ctl.x_e, x_e, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(ctl.L, L, rtol=1e-13)
    np.testing.assert_allclose(ctl.J_c, Jc, rtol=1e-13)
    np.testing.assert_allclose(tau, np.linalg.solve(tm.J_bar_aa, b), rtol=1e-12)
    np.testing.assert_allclose(ctl.Theta, th0 - 1e-3 / 0.5 * Xi.T @ L[:, 0] * s2, rtol=1e-12)


def test_model_based_closed_loop_on_a_circle(dem) -> None:
    """Exact nominal model on a curved constraint, 1 s of the paper's 3 s, 0.1 m task: the
    model-based law tracks to 5.2e-7 m (2.0e-5 N RMS force error); without its
    Ldot (xdot^d - p s~1) term the error is 3.2e-5 m. The paper's line cannot check that term
    (Ldot = 0)."""
    p0, c = _circle_setup(dem)
    ref = QuinticReference([p0[1]], [p0[1] + 0.1], tf=3.0)
    log = simulate(KKTPlant(dem, c, Q0, np.zeros(3)), ModelBasedHinfController(dem, c), ref,
                   T=1.0)
    assert log.max_tracking_error < 1e-6
    assert log.rms_force_error < 1e-4
    assert np.abs(log.phi).max() < 1e-9
