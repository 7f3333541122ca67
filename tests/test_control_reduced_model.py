"""Reduced-order model (eq. 8), error dynamics (eqs. 9-10) and the passive elimination, on
the real DEMs, against finite differences and the KKT plant's dynamics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from control_plant import KKTPlant

from pin_dem import DEMModel
from pin_dem.control import (
    CircleConstraint,
    E_u,
    F_a,
    LineConstraint,
    PlaneConstraint,
    eliminate_passive,
    reduced_order_model,
    tracking_errors,
)

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(8)


@pytest.fixture(scope="module")
def uarm() -> DEMModel:
    return DEMModel.from_urdf(ROOT / "urdf" / "uarm_dem.urdf")


@pytest.fixture(scope="module")
def spatial() -> DEMModel:
    return DEMModel.from_urdf(ROOT / "urdf" / "spatial3_dem.urdf")


def _constraint(kind: str, p_a: np.ndarray):
    if kind == "line":
        return LineConstraint.paper(p_a)
    if kind == "circle":
        return CircleConstraint.through(p_a, p_a + np.array([-0.15, -0.2]))
    return PlaneConstraint(point=p_a, normal=np.array([0.3, -0.2, 1.0]))


def _consistent_state(model: DEMModel, kind: str, q: np.ndarray):
    """A constraint through p_a(q) and a joint velocity that keeps the EE on it."""
    nu = model.n_u
    td0 = model.task_mass(q)
    c = _constraint(kind, td0.p[nu:])
    A = c.J_c(td0.p[nu:]) @ td0.J[nu:]
    N = np.linalg.svd(A)[2][c.m:].T                    # null space of J_c J_a
    v = N @ RNG.normal(size=N.shape[1])
    return c, v


CASES = [("uarm", "line"), ("uarm", "circle"), ("spatial", "plane")]


def _q(model: DEMModel) -> np.ndarray:
    if model.planar:
        return np.array([RNG.uniform(-1, 1), RNG.uniform(0.6, 2.0), RNG.uniform(0.6, 2.0)])
    return np.concatenate([RNG.uniform(-0.5, 0.5, 3), [RNG.uniform(-1, 1)],
                           RNG.uniform(0.4, 1.2, 2)])


@pytest.mark.parametrize("robot,kind", CASES)
def test_M_bar_spd_and_N_bar_skew(robot: str, kind: str, request: pytest.FixtureRequest) -> None:
    model = request.getfixturevalue(robot)
    nu = model.n_u
    for _ in range(3):
        q = _q(model)
        c, v = _consistent_state(model, kind, q)
        td = model.task_dynamics(q, v)
        x1 = td.p[nu:][list(c.x1_index)]
        x1dot = td.pdot[nu:][list(c.x1_index)]
        rom = reduced_order_model(td, c, x1, x1dot)
        assert np.linalg.eigvalsh(rom.M_bar).min() > 1e-3 * np.linalg.eigvalsh(rom.M_bar).max()
        raw = rom.L.T @ td.M_efaa @ rom.L                    # before the symmetrisation
        assert np.abs(raw - raw.T).max() <= 1e-14 * np.abs(raw).max()
        np.testing.assert_allclose(rom.M_bar, raw, rtol=1e-14, atol=0)

        def M_bar(h: float) -> np.ndarray:
            qh = q + h * v
            ph = model.task_vector(qh)[nu:]
            L = c.L(ph[list(c.x1_index)])
            return L.T @ model.task_mass(qh).M_efaa @ L

        h = 1e-6
        Mdot = (M_bar(h) - M_bar(-h)) / (2 * h)
        N = Mdot - 2 * rom.C_bar
        scale = np.abs(rom.C_bar).max() + np.abs(Mdot).max()
        assert np.abs(N + N.T).max() < 1e-6 * scale             # skew, eq. (8) remark
        assert np.abs(Mdot).max() > 1e-3                        # the identity is not 0 = 0
        # (r = 1: skew means Mdot_bar = 2 C_bar exactly; r = 2 also checks the off-diagonal)


@pytest.mark.parametrize("kind", ["line", "circle"])
def test_error_dynamics_eq10_against_plant(uarm: DEMModel, kind: str) -> None:
    """M_bar s2dot = -C_bar s2 - L^T (F_a + E_u - J_bar_aa tau) along the plant's motion."""
    nu, p = uarm.n_u, 1.5
    for _ in range(3):
        q = _q(uarm)
        c, v = _consistent_state(uarm, kind, q)
        plant = KKTPlant(uarm, c, q, v, alpha=0.0)
        tau = RNG.normal(size=2)
        a, lam, td = plant.accel(0.0, q, v, tau)
        pdd = td.J @ a + td.Jdot @ v
        i1 = list(c.x1_index)
        x1, x1dot, x1ddot = td.p[nu:][i1], td.pdot[nu:][i1], pdd[nu:][i1]
        x1d, x1d_dot, x1d_ddot = x1 - 0.01, x1dot + 0.02, np.array([0.3])
        s1, s2 = tracking_errors(x1, x1dot, x1d, x1d_dot, p)
        s1dot = x1dot - x1d_dot
        s2dot = x1ddot - x1d_ddot + p * s1dot
        rom = reduced_order_model(td, c, x1, x1dot)
        Fa = F_a(rom, td.M_efaa, x1d_dot, x1d_ddot, s1, s1dot, p)
        Eu = E_u(td, td.pdot[:nu], pdd[:nu])
        lhs = rom.M_bar @ s2dot
        rhs = -rom.C_bar @ s2 - rom.L.T @ (Fa + Eu - td.J_bar_aa @ tau)
        assert np.abs(lhs - rhs).max() < 1e-9 * (1 + np.abs(lhs).max())
        # eq. (8) itself, with the constraint force dropping out (L^T J_c^T = 0)
        lhs8 = rom.M_bar @ x1ddot + rom.C_bar @ x1dot + rom.L.T @ Eu
        assert np.abs(lhs8 - rom.L.T @ td.J_bar_aa @ tau).max() < 1e-9 * (1 + abs(lam).max())


def test_passive_elimination_against_plant(uarm: DEMModel) -> None:
    for _ in range(3):
        q = _q(uarm)
        c, v = _consistent_state(uarm, "line", q)
        plant = KKTPlant(uarm, c, q, v)
        tau = RNG.normal(size=2)
        a, lam, td = plant.accel(0.0, q, v, tau)
        pdd = td.J @ a + td.Jdot @ v
        el = eliminate_passive(td)
        lhs = el.M_tilde @ pdd[1:] + el.C_a @ td.pdot[1:] + el.C_u @ td.pdot[:1]
        rhs = el.J_tilde @ tau + c.J_c(td.p[1:]).T @ lam
        assert np.abs(lhs - rhs).max() < 1e-10 * (1 + np.abs(rhs).max())
        assert np.linalg.eigvalsh(el.M_tilde).min() > 0
        # the Schur mass is the inverse of the a-block of M_ef^{-1}
        Minv = np.linalg.inv(td.M_ef)
        np.testing.assert_allclose(el.M_tilde, np.linalg.inv(Minv[1:, 1:]), rtol=1e-9)
        assert eliminate_passive(uarm.task_mass(q)).C_a is None


def test_schur_form_is_not_skew(uarm: DEMModel) -> None:
    """The paper's proof needs Mdot_bar = 2 C_bar (r = 1). It holds for the literal reduced
    model (L^T M_efaa L) to FD accuracy but fails by O(1) for the Schur-reduced pair
    (L^T M~ L, L^T C~_a L) that the coupled variant uses: the coupled law has no proof."""
    q = np.array([0.0, 1.6, 1.2])                      # the paper's configuration A
    td0 = uarm.task_mass(q)
    c = LineConstraint.paper(td0.p[1:])                 # Ldot = 0
    A = c.J_c(td0.p[1:]) @ td0.J[1:]
    N = np.linalg.svd(A)[2][c.m:].T
    L = c.L([0.0])

    def lit(qq: np.ndarray) -> np.ndarray:
        return L.T @ uarm.task_mass(qq).M_efaa @ L

    def schur(qq: np.ndarray) -> np.ndarray:
        return L.T @ eliminate_passive(uarm.task_mass(qq)).M_tilde @ L

    h = 1e-6
    for k in range(N.shape[1]):
        v = N[:, k]
        td = uarm.task_dynamics(q, v)
        el = eliminate_passive(td)
        assert el.C_a is not None and el.C_u is not None
        Md = ((lit(q + h * v) - lit(q - h * v)) / (2 * h))[0, 0]
        Mt = ((schur(q + h * v) - schur(q - h * v)) / (2 * h))[0, 0]
        Cb, Ct = (L.T @ td.C_efaa @ L)[0, 0], (L.T @ el.C_a @ L)[0, 0]
        assert abs(Md) > 0.1 and abs(Md - 2 * Cb) < 1e-8 * abs(Md)        # literal: skew
        assert abs(Mt - 2 * Ct) > 0.3 * max(abs(Mt), abs(2 * Ct))         # Schur: not skew
        assert np.abs(el.C_u @ td.pdot[:1]).max() > 1e-3                 # extra C~_u pdot_u
