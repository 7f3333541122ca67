"""The closed loop's fast path against its slow, clear twin (Crocoddyl's habit of checking each
fast model against a straightforward one): ``simulate(reference=True)`` runs the validated
measurement, ``plant.step_reference`` (checked constraint calls, a separate zero-acceleration
pass for the drift, :func:`pin_dem.integrators.rk4_step`), ``controller.step_reference``
(``numpy.linalg``, the generic constraint path) and det J from a fresh task Jacobian.
Every logged quantity must agree to 1e-12 in units of max(max |x|, 1) (SI: relative above 1,
absolute below), phi (at rounding level) to 1e-13 m, over 0.2 s of the paper cases and over the
full run of every shipped scenario. lambda is held to 3e-12 N: the Baumgarte term alpha^2 phi
(alpha = 50/s) turns phi's rounding (~3e-16 m) into ~1e-12 N whatever the implementation (the
twin and the pre-issue-11 loop already differed by 1.2e-12 N on spatial_plane)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pin_dem import linalg
from pin_dem.control import Measurement
from pin_dem.errors import PinDemError
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.reporting.paper import _sc
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario
from pin_dem.task_space import hadamard_ratio

TOL = 1e-12
#: phi sits at rounding level (~1e-16 m) [m]; lambda carries alpha^2 times its rounding [N]
ATOL = {"phi": 1e-13, "lam": 3e-12}
#: shipped scenarios with a clear twin (the MuJoCo plant's reference step is its own step)
SHIPPED = sorted(p.stem for p in (Path(__file__).resolve().parent.parent / "sim" /
                                  "scenarios").glob("*.toml")
                 if load_scenario(p.stem).plant_kind != "mujoco")
CASES = [
    ("nominal", "dem", {"variant": "paper"}),
    ("nominal", "dem", {"variant": "coupled"}),
    ("nominal", "dem", {"variant": "paper", "kind": "hinf_no_nn"}),
    ("disturbed", "dem", {"variant": "paper"}),
    ("disturbed", "dem", {"variant": "coupled", "kind": "hinf_no_nn"}),
    ("disturbed", "dem", {"kind": "model_based"}),
    ("disturbed", "dem", {"kind": "pd_force"}),
    ("nominal", "sm", {}),
    ("disturbed", "sm", {}),
]


#: the arms with six and seven joints: the plant's fast step and its twin differ by rounding,
#: which the held wrist rows amplify by 1 / M_bar (reduced inertia down to 1.4e-4 kg m^2)
ARM_FACTOR = {"ur5_press": 10.0, "ur5_press_disturbed": 10.0, "kinova_press": 10.0,
              "xarm7_press": 100.0}


def _compare(fast: dict[str, np.ndarray], slow: dict[str, np.ndarray],
             factor: float = 1.0) -> None:
    assert fast.keys() == slow.keys()
    for key, ref in slow.items():
        got = fast[key]
        assert got.shape == ref.shape, key
        diff = float(np.abs(got - ref).max()) if ref.size else 0.0
        scale = max(float(np.abs(ref).max()) if ref.size else 0.0, 1.0)
        tol = factor * ATOL.get(key, TOL) * (1.0 if key in ATOL else scale)
        assert diff <= tol, f"{key}: max difference {diff:.2e} (tolerance {tol:.1e})"


@pytest.mark.parametrize(("case", "plant", "controller"), CASES)
def test_fast_loop_matches_reference_loop(case: str, plant: str, controller: dict) -> None:
    fast = simulate(_sc(case, plant, 0.2, **controller))
    slow = simulate(_sc(case, plant, 0.2, **controller), reference=True)
    assert fast.status == slow.status == "ok", (fast.error, slow.error)
    assert fast.log.count == slow.log.count == 201
    _compare(fast.log.trimmed(), slow.log.trimmed())


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_fast_loop_matches_reference_on_every_shipped_scenario(name: str) -> None:
    """The whole run of each shipped scenario (4 s, 4001 samples), on the bilateral plant (a
    unilateral scenario's stop is compared in tests/test_sim_outcome.py); a run may finish
    ``degraded`` (beyond the tolerances) on both paths."""
    sc = load_scenario(name).replace(contact={"unilateral": False})
    if sc.controller.kind == "contact":  # one path of its own: 1 s compares the plant's twins
        sc = sc.replace(sim={"duration": 1.0})
    fast, slow = simulate(sc), simulate(sc, reference=True)
    assert fast.status == slow.status and fast.status in ("ok", "degraded"), (fast.error,
                                                                              slow.error)
    assert fast.log.count == slow.log.count == int(round(sc.sim.duration / sc.sim.dt_control)) + 1
    _compare(fast.log.trimmed(), slow.log.trimmed(), ARM_FACTOR.get(name, 1.0))


def test_accel_matches_accel_reference_off_the_plant_state() -> None:
    setup = build(_sc("disturbed", "dem", 0.1))
    plant = setup.plant
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = plant.q + rng.uniform(-0.2, 0.2, plant.q.shape)
        v = rng.uniform(-1.0, 1.0, plant.v.shape)
        tau = rng.uniform(-0.5, 0.5, plant.n)
        t = float(rng.uniform(0.0, 3.0))
        a_fast = plant.accel(t, q, v, tau)
        lam_fast = plant.lam.copy()
        a_ref = plant.accel_reference(t, q, v, tau)
        np.testing.assert_allclose(a_fast, a_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lam_fast, plant.lam, rtol=1e-12, atol=1e-14)


def test_sampling_instant_reuse_only_at_the_plant_state() -> None:
    """accel() reuses the kinematics of the last call only for the plant's own (read-only)
    state; a different state, or the same state after reset, is evaluated afresh."""
    plant = build(_sc("nominal", "dem", 0.1)).plant
    tau0, tau1 = np.zeros(plant.n), np.array([0.05, -0.02])
    plant.accel(plant.t, plant.q, plant.v, tau0)
    a_reused = plant.accel(plant.t, plant.q, plant.v, tau1)
    np.testing.assert_allclose(a_reused, plant.accel_reference(plant.t, plant.q, plant.v, tau1),
                               rtol=1e-13, atol=1e-15)
    with pytest.raises(ValueError):
        plant.q[0] = 1.0  # the state is read-only: it cannot change behind the cache
    q_new = plant.q + 0.1
    plant.reset(q_new, plant.v)
    np.testing.assert_allclose(plant.accel(plant.t, plant.q, plant.v, tau1),
                               plant.accel_reference(plant.t, plant.q, plant.v, tau1),
                               rtol=1e-13, atol=1e-15)


def test_trusted_measurement_equals_validated() -> None:
    args = (0.1, np.array([0.1, 0.2, 0.3]), np.array([0.0, 1.0]), np.array([0.5, 0.2, 0.1]),
            np.array([0.0, 0.1, -0.1]), np.array([0.3]))
    a, b = Measurement(*args), Measurement.trusted(*args)
    assert a == b or all(np.array_equal(getattr(a, f), getattr(b, f))
                         for f in ("q", "qdot_m", "p", "pdot", "lam"))
    with pytest.raises(PinDemError):
        Measurement(0.1, [np.nan, 0.0], [0.0], [0.0], [0.0], [0.0])


def test_small_linalg_matches_numpy() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 6):
        A = rng.normal(size=(n, n)) + n * np.eye(n)
        b = rng.normal(size=n)
        np.testing.assert_allclose(linalg.solve(A, b), np.linalg.solve(A, b), rtol=1e-13)
        inv, det = linalg.inv_det(A)
        np.testing.assert_allclose(inv, np.linalg.inv(A), rtol=1e-13, atol=1e-15)
        assert det == pytest.approx(np.linalg.det(A), rel=1e-13)
        inv2, det2, ratio2 = linalg.inv_hadamard(A)
        np.testing.assert_allclose(inv2, np.linalg.inv(A), rtol=1e-12, atol=1e-14)
        assert det2 == pytest.approx(np.linalg.det(A), rel=1e-13)
        assert ratio2 == pytest.approx(hadamard_ratio(A)[1], rel=1e-13)
        d_fast, r_fast = linalg.hadamard_ratio_fast(A)
        d_ref, r_ref = hadamard_ratio(A)
        assert d_fast == pytest.approx(d_ref, rel=1e-13)
        assert r_fast == pytest.approx(r_ref, rel=1e-13)
    singular = np.array([[1.0, 2.0], [2.0, 4.0]])
    assert linalg.hadamard_ratio_fast(singular)[1] == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(np.linalg.LinAlgError):
        linalg.solve(np.zeros((2, 2)), np.ones(2))
    with pytest.raises(np.linalg.LinAlgError):
        linalg.solve(np.zeros((3, 3)), np.ones(3))
    inv_s, det_s, ratio_s = linalg.inv_hadamard(np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0],
                                                           [0.0, 1.0, 1.0]]))
    assert det_s == 0.0 and ratio_s == 0.0 and np.isnan(inv_s).all()
    M = rng.normal(size=(4, 4))
    tril = np.tril_indices(4, -1)
    S = linalg.symmetrize_upper(np.triu(M), tril)
    np.testing.assert_array_equal(S, np.triu(M) + np.triu(M, 1).T)
