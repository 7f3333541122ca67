"""H-infinity closed-form design (Chen, Lee and Feng 1994) and criterion (21)."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.control.gains import (
    chen_residual,
    design_gains,
    paper_weight,
    riccati_residual,
    weights_from_gains,
)
from pin_dem.control.performance import estimate_theta_star, performance_criterion
from pin_dem.errors import GainDesignError

RNG = np.random.default_rng(1994)


@pytest.mark.parametrize("gamma,beta,T", [(np.inf, 0.09, 0.3), (1.0, 0.04, 0.204124),
                                          (0.2, 0.01, 0.1155), (0.05, 0.002, 0.1)])
def test_chen_lee_feng_cases(gamma: float, beta: float, T: float) -> None:
    g = design_gains(gamma, np.eye(2), beta * np.eye(1))      # Q = I (so K = I), R = beta I
    assert g.T11[0, 0] == pytest.approx(T, abs=5e-5)
    assert g.T12[0, 0] == pytest.approx(T, abs=5e-5)
    closed = np.sqrt(1.0 / (1.0 / beta - (0.0 if np.isinf(gamma) else 1.0 / gamma**2)))
    assert g.T11[0, 0] == pytest.approx(closed, rel=1e-14, abs=0)   # T11 = (S^{-1})^{1/2}
    assert g.T12[0, 0] == pytest.approx(closed, rel=1e-14, abs=0)
    np.testing.assert_allclose(g.K, [[1.0]], atol=1e-15)
    assert g.p == pytest.approx(1.0, rel=1e-14)
    assert g.k0 == pytest.approx(g.T11[0, 0] / beta, rel=1e-14)
    assert np.abs(chen_residual(g)).max() < 1e-12
    assert np.abs(riccati_residual(g)).max() < 1e-12


@pytest.mark.parametrize("r", [1, 2, 3])
def test_riccati_residual_random_weights(r: int) -> None:
    for _ in range(10):
        # Q with K = Q1 Q2 - Q12 symmetric PD: scalar-isotropic blocks keep the law scalar
        q1, q2 = RNG.uniform(0.5, 3.0, size=2)
        kk = RNG.uniform(0.1, 1.9) * q1 * q2
        I = np.eye(r)
        Q = np.block([[q1**2 * I, (q1 * q2 - kk) * I], [(q1 * q2 - kk) * I, q2**2 * I]])
        gamma = RNG.uniform(0.5, 5.0)
        R = RNG.uniform(0.05, 0.95) * gamma**2 * I
        g = design_gains(gamma, Q, R)
        assert np.abs(riccati_residual(g)).max() < 1e-12 * max(1, np.abs(Q).max())
        assert g.p == pytest.approx(q2 / q1, rel=1e-12)


def test_matrix_weights_chen_residual() -> None:
    r = 2
    A = RNG.normal(size=(r, r))
    Q1 = A @ A.T + np.eye(r)
    Q2 = 0.7 * Q1 + 0.2 * np.eye(r)              # Q1 Q2 symmetric (commuting)
    Q = np.block([[Q1 @ Q1, np.zeros((r, r))], [np.zeros((r, r)), Q2 @ Q2]])
    R = np.diag([0.1, 0.2])
    g = design_gains(2.0, Q, R)
    assert np.abs(chen_residual(g)).max() < 1e-11


def test_dissipation_inequality_on_error_dynamics() -> None:
    """Independent check of the paper-coordinate mapping: along eq. (10) with u = k0 s2 and
    any M_bar > 0, C_bar with Mdot_bar = C_bar + C_bar^T (skew property), the storage
    V = 1/2 s^T diag(K, T11 M_bar) s satisfies Vdot + 1/2|s|_Qs^2 + 1/2|u|_R^2 - gamma^2/2|w|^2
    <= 0 for every w, with equality at the worst case w* = -T11 s2 / gamma^2."""
    gamma, beta = 2.0, 0.5
    Q, R = weights_from_gains(gamma, p=1.5, k0=55.0, r=2, beta=beta)
    g = design_gains(gamma, Q, R)
    Qs, t, k0, p, K = g.Q_paper(), g.T11[0, 0], g.k0, g.p, g.K
    for _ in range(50):
        A = RNG.normal(size=(2, 2))
        Mb = A @ A.T + 0.5 * np.eye(2)
        Cb = RNG.normal(size=(2, 2))
        Mbd = Cb + Cb.T
        s1, s2 = RNG.normal(size=2), RNG.normal(size=2)
        u = k0 * s2

        def H(w: np.ndarray) -> float:
            s1d = -p * s1 + s2
            s2d = np.linalg.solve(Mb, -Cb @ s2 - (u + w))                   # eq. (10)
            Vd = s1 @ K @ s1d + t * s2 @ Mb @ s2d + 0.5 * t * s2 @ Mbd @ s2
            s = np.concatenate([s1, s2])
            return Vd + 0.5 * s @ Qs @ s + 0.5 * beta * u @ u - 0.5 * gamma**2 * w @ w

        w_star = -t * s2 / gamma**2
        scale = 1 + np.abs(s1).max() ** 2 + np.abs(s2).max() ** 2
        assert abs(H(w_star)) < 1e-9 * scale * k0 * t
        for _ in range(5):
            assert H(w_star + RNG.normal(size=2)) < H(w_star) + 1e-12 * scale * k0 * t


def test_reverse_design_roundtrip_paper_gains() -> None:
    for beta in (0.1, 2.0, 3.9):
        Q, R = weights_from_gains(2.0, 1.5, 55.0, beta=beta)
        g = design_gains(2.0, Q, R)
        assert g.p == pytest.approx(1.5, rel=1e-13)
        assert g.k0 == pytest.approx(55.0, rel=1e-13)
        assert np.linalg.eigvalsh(Q).min() > 0 and R[0, 0] < 4.0


def test_invalid_designs_raise() -> None:
    with pytest.raises(GainDesignError, match="gamma"):
        design_gains(0.2, np.eye(2), 0.04 * np.eye(1))           # R = gamma^2 I
    with pytest.raises(GainDesignError, match="gamma"):
        design_gains(0.1, np.eye(2), 0.05 * np.eye(1))           # R > gamma^2 I
    with pytest.raises(GainDesignError, match="positive definite"):
        design_gains(1.0, -np.eye(2), 0.1 * np.eye(1))
    # Q11, Q22 whose square roots do not commute: K = Q1 Q2 - Q12 is not symmetric
    Q = np.zeros((4, 4))
    Q[:2, :2] = np.diag([1.0, 4.0])
    Q[2:, 2:] = [[2.0, 1.0], [1.0, 2.0]]
    with pytest.raises(GainDesignError, match="K"):
        design_gains(1.0, Q, 0.1 * np.eye(2))
    with pytest.raises(GainDesignError):
        weights_from_gains(2.0, 1.5, 55.0, beta=4.0)
    with pytest.raises(GainDesignError):
        weights_from_gains(2.0, -1.0, 55.0)


def test_paper_weight_is_congruence() -> None:
    Q = np.array([[2.0, 0.3], [0.3, 1.0]])
    Qs = paper_weight(Q, 1.5)
    e, ed = 0.3, -0.7
    x = np.array([ed, e])
    s = np.array([e, ed + 1.5 * e])
    assert s @ Qs @ s == pytest.approx(x @ Q @ x, rel=1e-14)


def test_performance_criterion_closed_form_run() -> None:
    """First-order scalar run with known integrals: s(t) = e^{-t}, u = 2 e^{-t}, w = sin t."""
    t = np.linspace(0, 2, 20001)
    s = np.column_stack([np.exp(-t), np.exp(-t)])
    u = 2 * np.exp(-t)[:, None]
    w = np.sin(t)[:, None]
    rep = performance_criterion(t, s, u, Q=np.eye(2), R=0.5, gamma=2.0, P0=3 * np.eye(2),
                                Z0=0.1, Theta0=np.array([1.0, 2.0]),
                                theta_star=np.array([0.0, 1.0]), omega=w)
    I2 = (1 - np.exp(-4)) / 2                       # int e^{-2t}
    assert rep.state_term == pytest.approx(2 * I2, rel=1e-7)
    assert rep.input_term == pytest.approx(0.5 * 4 * I2, rel=1e-7)
    assert rep.initial_state_term == pytest.approx(6.0)
    assert rep.initial_weight_term == pytest.approx(0.2)
    assert rep.disturbance_term == pytest.approx(4 * (1 - np.sin(4) / 4), rel=1e-7)
    assert rep.lhs == pytest.approx(4 * I2, rel=1e-7)               # 1.963
    assert rep.rhs == pytest.approx(6.2 + 4 * (1 - np.sin(4) / 4), rel=1e-7)  # 10.96
    assert rep.satisfied and rep.ratio == pytest.approx(4 * I2 / rep.rhs, rel=1e-7)
    # a small gamma and no initial terms: the same run violates (21)
    bad = performance_criterion(t, s, u, Q=np.eye(2), R=0.5, gamma=0.1, P0=0 * np.eye(2),
                                Z0=0.1, Theta0=np.array([0.0, 1.0]),
                                theta_star=np.array([0.0, 1.0]), omega=w)
    assert bad.rhs == pytest.approx(0.01 * (1 - np.sin(4) / 4), rel=1e-7)
    assert not bad.satisfied and bad.ratio > 100


def test_theta_star_least_squares_recovers_weights() -> None:
    N, n, P = 200, 2, 6
    Xi = RNG.normal(size=(N, n, P))
    th = RNG.normal(size=P)
    H = np.einsum("tip,p->ti", Xi, th)
    np.testing.assert_allclose(estimate_theta_star(Xi, H), th, atol=1e-12)
    proj = estimate_theta_star(Xi, H, M_theta=0.5)
    assert np.linalg.norm(proj) == pytest.approx(0.5)
    rep = performance_criterion(np.arange(N) * 1e-3, np.zeros((N, 2)), np.zeros((N, 1)),
                                np.eye(2), 1.0, 1.0, np.eye(2), 1.0, th, th, Xi=Xi, H_bar=H)
    assert rep.disturbance_term < 1e-20


def test_k0_is_R_inverse_T11_for_non_scalar_R() -> None:
    """k0 = R^{-1} T11 (r x r) with a full (non-diagonal) R; T11 = R1^T Q1, R1 = (S^{-1})^{1/2},
    S = R^{-1} - I / gamma^2; the scalar accessor refuses it."""
    gamma, r = 2.0, 2
    R = np.array([[0.5, 0.2], [0.2, 1.0]])
    Q = np.block([[3.0 * np.eye(r), 0.5 * np.eye(r)], [0.5 * np.eye(r), 2.0 * np.eye(r)]])
    g = design_gains(gamma, Q, R)
    S = np.linalg.inv(R) - np.eye(r) / gamma**2
    w, V = np.linalg.eigh(np.linalg.inv(S))
    R1 = (V * np.sqrt(w)) @ V.T
    w1, V1 = np.linalg.eigh(Q[:r, :r])
    T11 = R1.T @ ((V1 * np.sqrt(w1)) @ V1.T)
    np.testing.assert_allclose(g.T11, T11, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(g.k0_mat, np.linalg.inv(R) @ T11, rtol=1e-13, atol=1e-15)
    assert np.abs(g.k0_mat - np.diag(np.diag(g.k0_mat))).max() > 1e-2   # really non-scalar
    with pytest.raises(GainDesignError):
        _ = g.k0
    assert np.abs(chen_residual(g)).max() < 1e-12
