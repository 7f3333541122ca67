"""Constraint models (eqs. 4-6) against closed forms and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.control.constraints import (
    CircleConstraint,
    Constraint,
    GenericConstraint,
    LineConstraint,
    PlaneConstraint,
)
from pin_dem.errors import ConstraintError, DimensionError, PartitionError, PinDemError

RNG = np.random.default_rng(20240603)


def _ellipse() -> GenericConstraint:
    # x^2/a^2 + y^2/b^2 - 1 = 0, upper half; no Jacobian given -> FD everywhere
    return GenericConstraint(lambda p: np.array([p[0] ** 2 / 0.8 + p[1] ** 2 / 0.3 - 1.0]),
                             n=2, m=1, x1_index=(0,), x2_guess=np.array([0.4]))


def _sphere_with_jac() -> GenericConstraint:
    c = np.array([0.1, -0.2, 0.3])
    return GenericConstraint(lambda p: np.array([0.5 * ((p - c) @ (p - c) - 0.49)]), n=3, m=1,
                             x1_index=(0, 1), jacobian=lambda p: (p - c).reshape(1, 3),
                             x2_guess=np.array([1.0]))


def _two_planes() -> GenericConstraint:
    # m = 2 in R^3: intersection of a plane and a cylinder, x1 = z
    return GenericConstraint(lambda p: np.array([p[0] + 0.3 * p[1] - 0.2 * p[2] - 0.1,
                                                 p[0] ** 2 + p[1] ** 2 - 0.5]),
                             n=3, m=2, x1_index=(2,), x2_guess=np.array([0.3, 0.6]))


CASES = {
    "paper_line": (LineConstraint.paper([0.7, 0.4]), [0.65]),
    "line_dir_x1y": (LineConstraint.from_direction([0.2, 0.5], [0.3, 1.0], x1_index=(1,)),
                     [0.45]),
    "circle": (CircleConstraint.through([0.6, 0.5], [0.2, 0.1]), [0.55]),
    "circle_lower_x1y": (CircleConstraint(center=np.array([0.0, 0.0]), radius=0.7, branch=-1,
                                          x1_index=(1,)), [0.2]),
    "plane": (PlaneConstraint(point=np.array([0.1, 0.2, 0.3]),
                              normal=np.array([0.2, -0.3, 1.0])), [0.15, 0.25]),
    "generic_ellipse": (_ellipse(), [0.3]),
    "generic_sphere_jac": (_sphere_with_jac(), [0.2, 0.1]),
    "generic_m2": (_two_planes(), [0.05]),
}

# Tolerances per quantity, (exact kinds, FD-based generic kind), about 10x the worst error
# measured (exact: Gamma 6.5e-11, Ldot 3.8e-9, drift 4.4e-10 for unit x1dot; generic:
# Gamma 2e-11, Ldot 8.2e-7, drift 2.8e-6 from its FD Hessian).
TOL_GAMMA = (1e-9, 1e-9)
TOL_LDOT = (1e-8, 1e-5)
TOL_JCL = 1e-14             # J_c L = 0: worst 4e-17
TOL_SECOND_ORDER = 1e-12    # J_c pddot + drift = 0: worst 9e-16


def _tol(c: Constraint, tols: tuple[float, float]) -> float:
    return tols[1] if isinstance(c, GenericConstraint) else tols[0]


@pytest.mark.parametrize("name", CASES)
def test_on_constraint_and_JcL_zero(name: str) -> None:
    c, x1 = CASES[name]
    p = c.lift(x1)
    assert c.violation(p) < 1e-12                               # phi(x1, sigma(x1)) = 0
    L = c.L(x1)
    assert L.shape == (c.n, c.r)
    assert np.abs(c.J_c(p) @ L).max() < TOL_JCL                 # eq. (6): J_c L = 0
    np.testing.assert_allclose(L.T @ c.T, np.eye(c.r), atol=0)  # L^T T = I


@pytest.mark.parametrize("name", CASES)
def test_Gamma_against_finite_difference_of_sigma(name: str) -> None:
    c, x1 = CASES[name]
    x1 = np.asarray(x1, float)
    h = 1e-6
    G_fd = np.column_stack([(c.sigma(x1 + h * e) - c.sigma(x1 - h * e)) / (2 * h)
                            for e in np.eye(c.r)])
    np.testing.assert_allclose(c.Gamma(x1), G_fd, rtol=0, atol=_tol(c, TOL_GAMMA))


@pytest.mark.parametrize("name", CASES)
def test_Ldot_and_drift_against_finite_difference(name: str) -> None:
    c, x1 = CASES[name]
    x1 = np.asarray(x1, float)
    x1dot = RNG.normal(size=c.r)
    x1dot /= np.linalg.norm(x1dot)          # unit rate: the FD error scales with |x1dot|^3
    h = 1e-5
    tol = _tol(c, TOL_LDOT)
    Ld_fd = (c.L(x1 + h * x1dot) - c.L(x1 - h * x1dot)) / (2 * h)
    np.testing.assert_allclose(c.Ldot(x1, x1dot), Ld_fd, rtol=0, atol=tol)
    # drift = d/dt(J_c) pdot_a along the constrained path pdot_a = L x1dot
    p, pd = c.lift(x1), c.L(x1) @ x1dot
    Jcd_fd = (c.J_c(c.lift(x1 + h * x1dot)) - c.J_c(c.lift(x1 - h * x1dot))) / (2 * h)
    np.testing.assert_allclose(c.drift(p, pd), Jcd_fd @ pd, rtol=0, atol=tol)
    # second-order consistency: d^2/dt^2 phi(lift(x1 + t x1dot)) = 0 = J_c pddot + drift
    pdd = c.Ldot(x1, x1dot) @ x1dot
    assert np.abs(c.J_c(p) @ pdd + c.drift(p, pd)).max() < TOL_SECOND_ORDER


def test_paper_line_is_exactly_the_paper() -> None:
    p0 = np.array([0.7, 0.4])
    c = LineConstraint.paper(p0)
    np.testing.assert_array_equal(c.J_c(p0), [[-1.0, -1.0]])
    np.testing.assert_array_equal(c.L([0.1]), [[1.0], [-1.0]])
    # phi = -y - x + x(0) + y(0)
    assert c.phi([0.9, 0.1])[0] == pytest.approx(-0.1 - 0.9 + 1.1, abs=1e-15)
    assert c.sigma([0.9])[0] == pytest.approx(-0.9 + 1.1, abs=1e-15)
    np.testing.assert_array_equal(c.T, [[1.0], [0.0]])


def test_circle_closed_form_gamma() -> None:
    c = CircleConstraint(center=np.array([0.2, 0.1]), radius=0.5)
    x = 0.45
    y = c.sigma([x])[0]
    assert c.Gamma([x])[0, 0] == pytest.approx(-(x - 0.2) / (y - 0.1), rel=1e-14)


def test_partition_not_solvable_raises_named_error() -> None:
    # circle at its rightmost point: d phi / d y = 0
    c = CircleConstraint(center=np.array([0.0, 0.0]), radius=1.0)
    with pytest.raises(PartitionError, match="singular"):
        c.Gamma([1.0], p_a=[1.0, 0.0])
    with pytest.raises(PartitionError):
        c.sigma([1.5])
    # line parallel to x2 = y axis cannot be solved for y
    with pytest.raises(PartitionError, match="x2"):
        LineConstraint(point=np.zeros(2), normal=np.array([1.0, 0.0]), x1_index=(0,))
    # generic: phi independent of x2
    g = GenericConstraint(lambda p: np.array([p[0] ** 2 - 0.25]), n=2, m=1, x1_index=(0,))
    with pytest.raises(PartitionError):
        g.Gamma([0.5], p_a=[0.5, 0.3])
    assert issubclass(PartitionError, PinDemError)


def test_rank_deficient_and_bad_input() -> None:
    g = GenericConstraint(lambda p: np.array([p[0] + p[1], 2 * p[0] + 2 * p[1], p[2]]), n=4,
                          m=3, x1_index=(3,))
    with pytest.raises(ConstraintError, match="rank deficient"):
        g.J_c(np.zeros(4))
    c = LineConstraint.paper([0.7, 0.4])
    with pytest.raises(DimensionError):
        c.phi([1.0, 2.0, 3.0])
    with pytest.raises(ConstraintError):
        c.phi([np.nan, 0.0])
    with pytest.raises(ConstraintError):
        CircleConstraint(center=np.zeros(2), radius=-1.0)
    with pytest.raises(ConstraintError):
        LineConstraint(point=np.zeros(2), normal=np.array([1.0, 1.0]), x1_index=(0, 1))
    with pytest.raises(DimensionError):
        GenericConstraint(lambda p: np.zeros(2), n=2, m=1, x1_index=(0,)).phi([0.0, 0.0])


def test_generic_matches_closed_form_circle() -> None:
    circ = CircleConstraint(center=np.array([0.2, 0.1]), radius=0.5)
    gen = GenericConstraint(lambda p: circ.phi(p), n=2, m=1, x1_index=(0,),
                            x2_guess=np.array([0.5]))
    x1, x1d = np.array([0.35]), np.array([0.7])
    np.testing.assert_allclose(gen.sigma(x1), circ.sigma(x1), atol=1e-12)
    np.testing.assert_allclose(gen.L(x1), circ.L(x1), atol=1e-9)
    np.testing.assert_allclose(gen.Ldot(x1, x1d), circ.Ldot(x1, x1d), atol=1e-6)


def test_newton_failure_is_a_constraint_error() -> None:
    """sigma by Newton raises ConstraintError (never a numpy error or a wrong x2) when phi
    has no root on the x1 line, or when an iterate leaves phi's domain (phi = NaN there)."""
    no_root = GenericConstraint(lambda p: [p[1] ** 2 + 1.0 + 0.0 * p[0]], n=2, m=1,
                                x1_index=(0,), x2_guess=np.array([0.3]))
    with pytest.raises(ConstraintError):
        no_root.sigma([0.1])
    domain = GenericConstraint(
        lambda p: [np.sqrt(p[1]) - 2.0 if p[1] >= 0 else np.nan], n=2, m=1, x1_index=(0,),
        x2_guess=np.array([100.0]))                      # Newton's first step goes to x2 < 0
    with pytest.raises(ConstraintError, match="not finite"):
        domain.sigma([0.1])
    np.testing.assert_allclose(domain.sigma([0.1], [3.0]), [4.0], rtol=1e-12)


# ------------------------------------------------------------- surface inside a larger p_a
def test_position_constraint_blocks() -> None:
    """PositionConstraint: phi, J_c = [J_c,pos 0], L = blockdiag(L_pos, I), J_c L = 0, the
    lift keeps the held rows, Ldot (a curved inner surface) against finite differences."""
    from pin_dem.control import LawGains, PositionConstraint

    inner = CircleConstraint.through(np.array([0.5, 0.1]), np.array([0.2, -0.1]))
    c = PositionConstraint(inner, 5)
    assert (c.n, c.m, c.r) == (5, 1, 4)
    assert c.x1_index == tuple(inner.x1_index) + (2, 3, 4)
    x1 = np.array([0.45, 0.3, -0.2, 0.1])
    p = c.lift(x1)
    np.testing.assert_allclose(p[:2], inner.lift(x1[:1]), atol=1e-15)
    np.testing.assert_array_equal(p[2:], x1[1:])
    assert abs(c.phi(p)[0]) < 1e-12
    Jc, L = c.J_c(p), c.L(x1, p)
    np.testing.assert_array_equal(Jc[:, 2:], 0.0)
    np.testing.assert_allclose(Jc @ L, 0.0, atol=1e-12)
    np.testing.assert_array_equal(L[2:, 1:], np.eye(3))
    xd = np.array([0.3, 1.0, -2.0, 0.5])
    h = 1e-6
    Lfd = (c.L(x1 + h * xd) - c.L(x1 - h * xd)) / (2 * h)
    np.testing.assert_allclose(c.Ldot(x1, xd, p), Lfd, atol=1e-7)
    np.testing.assert_allclose(c._lift(x1), p, atol=1e-15)
    k = LawGains(k0=55.0, k0_held=(1.0, 2.0, 3.0)).k0_rows(c)
    np.testing.assert_array_equal(k, [55.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(LawGains(k0_held=0.5).k0_rows(c), [55.0, 0.5, 0.5, 0.5])
    np.testing.assert_array_equal(LawGains().k0_rows(c), [55.0] * 4)
