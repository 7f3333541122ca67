"""Input validation of the control package: bad inputs raise named PinDemError subclasses
with clear messages, never raw numpy errors or silent fixes."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.control import GenericConstraint, LawGains, NeuralNetwork, QuinticReference
from pin_dem.control.adaptive_law import AdaptiveLaw, AdaptiveLawError
from pin_dem.control.gains import design_gains, weights_from_gains
from pin_dem.control.network import NetworkConfigError
from pin_dem.control.performance import estimate_theta_star, performance_criterion
from pin_dem.errors import ConstraintError, DimensionError, GainDesignError, PinDemError

T = np.linspace(0, 1, 11)
S, U, W = np.ones((11, 2)), np.ones((11, 1)), np.ones((11, 1))


def _crit(**kw: object):
    args: dict[str, object] = dict(t=T, s_tilde=S, u_tilde=U, Q=np.eye(2), R=1.0, gamma=1.0,
                                   P0=np.eye(2), Z0=1.0, Theta0=np.zeros(3),
                                   theta_star=np.zeros(3), omega=W)
    args.update(kw)
    return performance_criterion(**args)  # type: ignore[arg-type]


def test_performance_and_theta_star_validation() -> None:
    assert _crit().satisfied
    for g in (0.0, -1.0, np.nan):
        with pytest.raises(PinDemError, match="gamma"):
            _crit(gamma=g)
    with pytest.raises(PinDemError, match="s_tilde"):
        _crit(s_tilde=np.full((11, 2), np.nan))
    with pytest.raises(PinDemError, match="finite"):
        _crit(omega=np.full((11, 1), np.nan))
    with pytest.raises(DimensionError, match="Theta0"):
        _crit(Theta0=np.zeros(2))
    with pytest.raises(DimensionError, match="Z0"):
        _crit(Z0=np.eye(2))
    Xi, H = np.ones((4, 1, 2)), np.ones((4, 1))
    for M in (0.0, -1.0, np.nan):
        with pytest.raises(PinDemError, match="M_theta"):
            estimate_theta_star(Xi, H, M_theta=M)


def test_gain_validation() -> None:
    for r in (0, -1, 1.5):
        with pytest.raises(GainDesignError, match="r must be"):
            weights_from_gains(2.0, 1.5, 55.0, r=r)  # type: ignore[arg-type]
    Q = np.eye(4)
    Q[0, 1] = 1e-9                                       # asymmetric beyond 1e-12 relative
    with pytest.raises(GainDesignError, match="not symmetrised"):
        design_gains(2.0, Q, np.eye(2))
    Q[0, 1] = 1e-14                                      # rounding-level asymmetry accepted
    design_gains(2.0, Q, np.eye(2))
    for bad in ("1.5", None, True):
        with pytest.raises(PinDemError, match="real number"):
            LawGains(p=bad)  # type: ignore[arg-type]


def test_adaptive_law_network_reference_constraint_validation() -> None:
    with pytest.raises(AdaptiveLawError, match="integer"):
        AdaptiveLaw(n_params=2.5)  # type: ignore[arg-type]
    with pytest.raises(AdaptiveLawError, match="non-finite"):
        AdaptiveLaw(n_params=1).initial([np.nan])
    with pytest.raises(NetworkConfigError, match="one size per output"):
        NeuralNetwork.random(3, 15, [4, 5])
    with pytest.raises(NetworkConfigError, match="integers"):
        NeuralNetwork.random(2, 10, [4, 0])
    with pytest.raises(PinDemError, match="finite"):
        QuinticReference([np.nan], [0.1])
    with pytest.raises(PinDemError, match="finite"):
        QuinticReference([0.0], [0.1], tf=np.inf)
    with pytest.raises(DimensionError, match="lambda_d"):
        QuinticReference([0.0], [0.1], lambda_d=[1.0, 2.0, 3.0], m=2)
    with pytest.raises(PinDemError, match="integer"):
        QuinticReference([0.0], [0.1], m=0)
    nan_phi = GenericConstraint(lambda p: [np.nan], n=2, m=1, x1_index=(0,))
    with pytest.raises(ConstraintError, match="not finite"):
        nan_phi.J_c([0.1, 0.2])
    with pytest.raises(ConstraintError):
        nan_phi.Gamma([0.1], [0.1, 0.2])
