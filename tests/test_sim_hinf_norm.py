"""The discrete-time H-infinity norm by Hamiltonian bisection against a dense frequency grid."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.sim.studies.hinf_norm import drop_cancelled_marginal_modes, hinf_norm, minimal


def _grid_norm(A, B, C, points=20001):
    n = A.shape[0]
    th = np.concatenate([[0.0], np.logspace(-6, np.log10(np.pi), points)])
    return max(np.linalg.svd(C @ np.linalg.solve(np.exp(1j * t) * np.eye(n) - A, B),
                             compute_uv=False)[0] for t in th)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_norm_of_a_random_stable_system_matches_the_grid(seed):
    rng = np.random.default_rng(seed)
    n = 6
    A = rng.standard_normal((n, n))
    A *= 0.97 / np.abs(np.linalg.eigvals(A)).max()
    B, C = rng.standard_normal((n, 2)), rng.standard_normal((3, n))
    g = hinf_norm(A, B, C, rtol=1e-9)
    assert g == pytest.approx(_grid_norm(A, B, C), rel=1e-4)
    assert g >= _grid_norm(A, B, C) * (1 - 1e-8)  # the grid is a lower bound


def test_modes_the_input_cannot_reach_are_removed():
    """An integrator (eigenvalue 1) that the input does not reach leaves the norm finite and
    equal to that of the rest; one it reaches and the output sees makes it infinite."""
    rng = np.random.default_rng(4)
    A0 = np.diag([0.5, -0.3, 0.8])
    B0, C0 = rng.standard_normal((3, 1)), rng.standard_normal((1, 3))
    A = np.block([[A0, np.zeros((3, 1))], [np.zeros((1, 3)), np.eye(1)]])
    B = np.vstack([B0, [[0.0]]])
    C = np.hstack([C0, [[1.0]]])
    assert minimal(A, B, C)[0].shape == (3, 3)
    assert hinf_norm(A, B, C) == pytest.approx(hinf_norm(A0, B0, C0), rel=1e-6)
    assert hinf_norm(A, np.vstack([B0, [[1.0]]]), C) == np.inf
    # reached to rounding only (a rank decision can keep it): split off the Schur form
    Ad, Bd, Cd = drop_cancelled_marginal_modes(A, np.vstack([B0, [[1e-12]]]), C)
    assert Ad.shape == (3, 3)
    assert hinf_norm(Ad, Bd, Cd) == pytest.approx(hinf_norm(A0, B0, C0), rel=1e-6)
