"""Adaptive law (22): the Lyapunov cross-term cancels, projection keeps the bound and never
increases the weight error."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.control.adaptive_law import AdaptiveLaw, AdaptiveLawError
from pin_dem.errors import DimensionError

RNG = np.random.default_rng(11)
n, r, P = 2, 1, 14


def _draw() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    Xi = RNG.normal(size=(n, P))
    L = RNG.normal(size=(n, r))
    s2 = RNG.normal(size=r)
    Theta = RNG.normal(size=P)
    return Xi, L, s2, Theta


@pytest.mark.parametrize("Z", [1.0, 0.01, "matrix"])
def test_cross_term_cancels_when_projection_inactive(Z: object) -> None:
    if Z == "matrix":
        A = RNG.normal(size=(P, P))
        Z = A @ A.T + P * np.eye(P)
    law = AdaptiveLaw(n_params=P, Z=Z, M_theta=1e6)
    for _ in range(20):
        Xi, L, s2, Theta = _draw()
        Theta_star = RNG.normal(size=P)
        Tt = Theta - Theta_star
        d, proj = law.rate(Theta, Xi.T @ L @ s2)
        assert not proj
        Zm = Z * np.eye(P) if np.isscalar(Z) else Z
        cross = s2 @ L.T @ Xi @ Tt              # from s2^T M_bar s2dot
        adapt = Tt @ Zm @ d                     # from d/dt 1/2 Theta~^T Z Theta~
        assert abs(cross + adapt) <= 1e-12 * (1 + abs(cross))


@pytest.mark.parametrize("Z", [1.0, "matrix"])
def test_projection_tangent_and_lyapunov_nonincreasing(Z: object) -> None:
    if Z == "matrix":
        A = RNG.normal(size=(P, P))
        Z = A @ A.T + np.eye(P)
    M = 2.0
    law = AdaptiveLaw(n_params=P, Z=Z, M_theta=M)
    Zm = Z * np.eye(P) if np.isscalar(Z) else Z
    hits = 0
    for _ in range(200):
        Xi, L, s2, Theta = _draw()
        Theta *= M / np.linalg.norm(Theta)                   # on the sphere
        ts = RNG.normal(size=P)
        ts *= RNG.uniform(0, M) / np.linalg.norm(ts)         # Theta* inside the ball
        y = Xi.T @ L @ s2
        d, proj = law.rate(Theta, y)
        d0 = -np.linalg.solve(Zm, y)
        if Theta @ d0 > 0:
            hits += 1
            assert proj
            assert abs(Theta @ d) < 1e-11 * np.linalg.norm(d0) * M       # tangent
            # extra term in Vdot: Theta~^T Z (d - d0) <= 0
            assert (Theta - ts) @ Zm @ (d - d0) <= 1e-12
        else:
            assert not proj
            np.testing.assert_allclose(d, d0, rtol=1e-12, atol=1e-14)
    assert 50 < hits < 150                                   # both branches exercised


def test_paper_formula_for_scalar_Z() -> None:
    z = 0.01
    law = AdaptiveLaw(n_params=P, Z=z, M_theta=1.0)
    for _ in range(50):
        Xi, L, s2, Theta = _draw()
        Theta /= np.linalg.norm(Theta)
        y = Xi.T @ L @ s2
        c = s2 @ L.T @ Xi @ Theta
        d, proj = law.rate(Theta, y)
        paper = -y / z + (c / (Theta @ Theta)) * Theta / z if c < 0 else -y / z  # eq. (22)
        assert proj == (c < 0)
        np.testing.assert_allclose(d, paper, rtol=1e-12, atol=1e-12)


def test_discrete_steps_keep_bound_and_never_increase_weight_error() -> None:
    M = 1.5
    law = AdaptiveLaw(n_params=P, Z=0.001, M_theta=M)       # very fast: overshoots a lot
    Theta = law.initial()
    ts = RNG.normal(size=P)
    ts *= 0.9 * M / np.linalg.norm(ts)
    max_norm, projected = 0.0, 0
    for _ in range(2000):
        Xi, L, s2, _ = _draw()
        # one gradient step towards reducing |Xi Theta - Xi ts|: s2 aligned with the error
        y_dir = L.T @ Xi @ (Theta - ts)
        prev = Theta.copy()
        proj = law.step(Theta, Xi, L, 0.05 * y_dir, dt=1e-3)
        max_norm = max(max_norm, np.linalg.norm(Theta))
        if proj:
            projected += 1
            # compare with the unprojected Euler step: projection only moves closer to ts
            free = prev - 1e-3 / 0.001 * Xi.T @ L @ (0.05 * y_dir)
            assert np.linalg.norm(Theta - ts) <= np.linalg.norm(free - ts) + 1e-12
    assert max_norm <= M * (1 + 1e-15)
    assert projected > 10


def test_validation() -> None:
    with pytest.raises(AdaptiveLawError):
        AdaptiveLaw(n_params=3, Z=-1.0)
    with pytest.raises(AdaptiveLawError):
        AdaptiveLaw(n_params=3, Z=np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(AdaptiveLawError):
        AdaptiveLaw(n_params=3, M_theta=0.0)
    with pytest.raises(DimensionError):
        AdaptiveLaw(n_params=3, Z=np.eye(2))
    law = AdaptiveLaw(n_params=3, M_theta=1.0)
    np.testing.assert_allclose(np.linalg.norm(law.initial([3.0, 4.0, 0.0])), 1.0)


@pytest.mark.parametrize("Z", ["diag", "matrix"])
def test_z_metric_projection_nonexpansive(Z: object) -> None:
    """The re-projection is the projection onto the ball in the Z metric: the bound holds, the
    KKT condition Z (y - x) = mu x (mu >= 0) holds, and ||x - Theta*||_Z <= ||y - Theta*||_Z
    for every Theta* in the ball; the radial map breaks the last property (Z = diag(1, 100):
    increases of ~40 in ||.||_Z^2)."""
    if Z == "diag":
        Zm, k = np.diag([1.0, 100.0]), 2
    else:
        A = RNG.normal(size=(P, P))
        Zm, k = A @ A.T + np.diag(10.0 ** RNG.uniform(-2, 2, P)), P
    M = 1.5
    law = AdaptiveLaw(n_params=k, Z=Zm, M_theta=M)
    radial_worse = 0.0
    for _ in range(300):
        y = RNG.normal(size=k) * 10 ** RNG.uniform(-0.3, 2)
        x = y.copy()
        moved = law.project(x)
        assert moved == (np.linalg.norm(y) > M)
        assert np.linalg.norm(x) <= M * (1 + 1e-15)
        if not moved:
            np.testing.assert_array_equal(x, y)
            continue
        assert abs(np.linalg.norm(x) - M) <= 1e-13 * M                # active: on the sphere
        g = Zm @ (y - x)
        mu = g @ x / (x @ x)
        assert mu >= 0 and np.linalg.norm(g - mu * x) <= 1e-9 * np.linalg.norm(g)
        xr = y * M / np.linalg.norm(y)
        for _ in range(10):
            ts = RNG.normal(size=k)
            ts *= RNG.uniform(0, M) / np.linalg.norm(ts)
            before = (y - ts) @ Zm @ (y - ts)
            assert (x - ts) @ Zm @ (x - ts) <= before * (1 + 1e-12)
            radial_worse = max(radial_worse, (xr - ts) @ Zm @ (xr - ts) - before)
    if Z == "diag":
        assert radial_worse > 1.0      # the test would catch a radial re-projection


def test_scalar_Z_projection_is_radial() -> None:
    law = AdaptiveLaw(n_params=3, Z=0.01, M_theta=1.0)
    x = np.array([3.0, 4.0, 0.0])
    assert law.project(x)
    np.testing.assert_allclose(x, [0.6, 0.8, 0.0], rtol=1e-15, atol=1e-16)
    # a matrix Z = z I gives the same point
    lm = AdaptiveLaw(n_params=3, Z=0.01 * np.eye(3), M_theta=1.0)
    y = np.array([3.0, 4.0, 0.0])
    assert lm.project(y)
    np.testing.assert_allclose(y, [0.6, 0.8, 0.0], rtol=1e-14, atol=1e-15)
