"""DEMModel: joint-space and task-space dynamics (eq. 1, 3, 7) against independent references
(finite differences, RNEA, the structure of Lagrangian dynamics), on the paper's planar DEM,
the spatial three-joint DEM and (joint space only) the UR5 DEM.

Finite differences are central with step H = 1e-6: truncation ~ H^2 |f'''| ~ 1e-12 and
round-off ~ eps |f| / H ~ 1e-10 |f|, so FD agreement is asserted at 1e-7 x the scale of the
quantity; every failure mode we guard against (e.g. a missing dS/dt term) is O(1) x scale.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pin_dem import DEMModel
from pin_dem.errors import DimensionError, SingularConfigurationError
from pin_dem.examples import urdf_path

H = 1e-6
FD_RTOL = 1e-7

SQUARE = ["uarm_dem", "spatial3_dem"]
ALL = SQUARE + ["ur5_dem"]


@pytest.fixture(scope="module", params=ALL)
def dem(request: pytest.FixtureRequest) -> DEMModel:
    return DEMModel.from_urdf(urdf_path(request.param))


@pytest.fixture(scope="module", params=SQUARE)
def square_dem(request: pytest.FixtureRequest) -> DEMModel:
    return DEMModel.from_urdf(urdf_path(request.param))


def _states(model: DEMModel, count: int = 4, seed: int = 0):
    """Random (q, v, tau), pitch of a spatial root kept off the gimbal lock (|pitch| < 1.2)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-1.2, 1.2, model.nq)
        v = rng.uniform(-1.0, 1.0, model.nv)
        tau = rng.uniform(-1.0, 1.0, model.n_active)
        yield q, v, tau


def _fd(f, x: np.ndarray, direction: np.ndarray) -> np.ndarray:
    return (f(x + H * direction) - f(x - H * direction)) / (2 * H)


def _fd_jac(f, x: np.ndarray) -> np.ndarray:
    return np.stack([_fd(f, x, e) for e in np.eye(x.size)], axis=-1)


def _assert_fd(actual: np.ndarray, reference: np.ndarray, what: str,
               scale: float | None = None) -> None:
    """|actual - reference| <= FD_RTOL x scale (default: the reference's magnitude, >= 1)."""
    if scale is None:
        scale = max(1.0, float(np.abs(reference).max()))
    err = float(np.abs(actual - reference).max())
    assert err <= FD_RTOL * scale, f"{what}: error {err:.3e} > {FD_RTOL:.0e} x {scale:.3g}"


def _wrap(angles: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * angles))


# ------------------------------------------------------------------------- joint space
def test_dimensions(dem: DEMModel) -> None:
    assert dem.nq == dem.nv == dem.n_active + (1 if dem.planar else 3)
    np.testing.assert_array_equal(dem.B_tau[dem.n_base:], np.eye(dem.n_active))
    np.testing.assert_array_equal(dem.B_tau[: dem.n_base], 0.0)


def test_mass_matrix_spd_and_rnea(dem: DEMModel) -> None:
    for q, v, _ in _states(dem):
        M = dem.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 1e-8 * np.abs(M).max()
        # independent: columns of M are RNEA at v = 0 with unit accelerations
        M_rnea = np.column_stack([dem.inverse_dynamics(q, np.zeros(dem.nv), e)
                                  for e in np.eye(dem.nv)])
        np.testing.assert_allclose(M, M_rnea, rtol=0, atol=1e-12 * np.abs(M).max())
        assert dem.kinetic_energy(q, v) == pytest.approx(0.5 * v @ M @ v, rel=1e-12)


def test_planar_mass_matrix_independent_of_base_angle() -> None:
    """M(q_m): the planar DEM's inertia does not depend on the passive angle (section 2.1)."""
    dem = DEMModel.from_urdf(urdf_path("uarm_dem"))
    q = np.array([0.0, 0.4, -0.8])
    M0 = dem.mass_matrix(q)
    for qb in (0.7, -2.0, 3.0):
        np.testing.assert_allclose(dem.mass_matrix(np.r_[qb, q[1:]]), M0, atol=1e-15)


def test_coriolis_times_v_is_rnea_bias(dem: DEMModel) -> None:
    """C(q, v) v = rnea(q, v, 0): the Coriolis matrix reproduces the velocity terms (this is
    what caught Pinocchio's SphericalZYX Coriolis matrix, off by O(1))."""
    for q, v, _ in _states(dem):
        C = dem.coriolis_matrix(q, v)
        bias = dem.inverse_dynamics(q, v, np.zeros(dem.nv))
        np.testing.assert_allclose(C @ v, bias, rtol=0, atol=1e-12 * max(1.0, np.abs(bias).max()))


def test_mdot_minus_2c_skew(dem: DEMModel) -> None:
    for q, v, _ in _states(dem):
        Mdot = _fd(dem.mass_matrix, q, v)  # the DEM's q is a vector space: qdot = v
        N = Mdot - 2.0 * dem.coriolis_matrix(q, v)
        _assert_fd(N + N.T, np.zeros_like(N), "Mdot - 2C + (Mdot - 2C)^T",
                   scale=max(1.0, np.abs(Mdot).max()))
        assert np.abs(Mdot).max() > 1e-3  # the check is not vacuous


def test_forward_inverse_consistency(dem: DEMModel) -> None:
    for q, v, tau in _states(dem):
        a = dem.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(dem.inverse_dynamics(q, v, a), dem.B_tau @ tau,
                                   rtol=0, atol=1e-11)
        # M a + C v = B tau (eq. 1 with f = 0, tau_d = 0)
        lhs = dem.mass_matrix(q) @ a + dem.coriolis_matrix(q, v) @ v
        np.testing.assert_allclose(lhs, dem.B_tau @ tau, rtol=0, atol=1e-11)
        # full generalized force accepted too
        np.testing.assert_array_equal(dem.forward_dynamics(q, v, dem.B_tau @ tau), a)


def test_forward_dynamics_derivatives_fd(dem: DEMModel) -> None:
    for q, v, tau in _states(dem, count=2):
        dq, dv, dtau = dem.forward_dynamics_derivatives(q, v, tau)
        tau_full = dem.B_tau @ tau
        # tangent-space FD: q (+) h e = pin.integrate(model, q, h e)
        def along_q(eps: np.ndarray, q=q, v=v, tau_full=tau_full) -> np.ndarray:
            return dem.forward_dynamics(pin.integrate(dem.model, q, eps), v, tau_full)

        def along_v(x: np.ndarray, q=q, tau_full=tau_full) -> np.ndarray:
            return dem.forward_dynamics(q, x, tau_full)

        def along_tau(x: np.ndarray, q=q, v=v) -> np.ndarray:
            return dem.forward_dynamics(q, v, x)
        _assert_fd(dq, _fd_jac(along_q, np.zeros(dem.nv)), "d qddot / dq")
        _assert_fd(dv, _fd_jac(along_v, v), "d qddot / dv")
        _assert_fd(dtau, _fd_jac(along_tau, tau_full), "d qddot / dtau")
        np.testing.assert_allclose(dtau, np.linalg.inv(dem.mass_matrix(q)), rtol=1e-10,
                                   atol=1e-12)


# -------------------------------------------------------------------------- task space
def test_task_jacobian_fd(dem: DEMModel) -> None:
    for q, _, _ in _states(dem):
        J = dem.task_jacobian(q)
        assert J.shape == (dem.task_dim, dem.nv)
        n_ang = 1 if dem.planar else 3

        def p_rel(x: np.ndarray, q0: np.ndarray = q, n_ang: int = n_ang) -> np.ndarray:
            d = dem.task_vector(x) - dem.task_vector(q0)
            d[:n_ang] = _wrap(d[:n_ang])  # FD of angles across the +-pi cut
            return d
        _assert_fd(J, _fd_jac(p_rel, q), "J = dp/dq")


def test_task_vector_is_ee_placement(dem: DEMModel) -> None:
    for q, _, _ in _states(dem):
        p = dem.task_vector(q)
        oMf = dem.ee_placement(q)
        if dem.planar:
            R = oMf.rotation
            assert _wrap(p[0] - np.arctan2(R[1, 0], R[0, 0])) == pytest.approx(0, abs=1e-14)
            np.testing.assert_allclose(p[1:], oMf.translation[:2], atol=1e-15)
        elif dem.base_rooted:  # [q_b; position; ZYX angles of R_ref^T R] (R_ref = I here)
            from pin_dem.euler import zyx_to_rotation
            np.testing.assert_array_equal(p[:3], q[:3])
            np.testing.assert_allclose(p[3:6], oMf.translation, atol=1e-15)
            np.testing.assert_allclose(zyx_to_rotation(p[6:9]), oMf.rotation, atol=1e-14)
        else:
            from pin_dem.euler import zyx_to_rotation
            np.testing.assert_allclose(zyx_to_rotation(p[:3]), oMf.rotation, atol=1e-14)
            np.testing.assert_allclose(p[3:], oMf.translation, atol=1e-15)


def test_task_jacobian_dot_fd(dem: DEMModel) -> None:
    for q, v, _ in _states(dem):
        _assert_fd(dem.task_jacobian_dot(q, v), _fd(dem.task_jacobian, q, v), "Jdot")


def test_task_mass_spd(square_dem: DEMModel) -> None:
    dem = square_dem
    for q, _, _ in _states(dem):
        tm = dem.task_mass(q)
        assert tm.M_ef.shape == (dem.task_dim, dem.task_dim)
        assert np.linalg.eigvalsh(tm.M_ef).min() > 0
        # independent: M_ef = (J M^{-1} J^T)^{-1} (the operational-space inertia)
        ref = np.linalg.inv(tm.J @ np.linalg.solve(tm.M, tm.J.T))
        np.testing.assert_allclose(tm.M_ef, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        np.testing.assert_allclose(tm.J_inv @ tm.J, np.eye(dem.nv), atol=1e-10)
        np.testing.assert_array_equal(tm.J_inv_T, tm.J_inv.T)
        with pytest.raises(ValueError):  # read-only state
            tm.M_ef[0, 0] = 1.0


def test_task_mdot_minus_2c_skew(square_dem: DEMModel) -> None:
    """N_ef = Mdot_ef - 2 C_ef skew (section 2.1), Mdot_ef by central FD along v."""
    dem = square_dem
    for q, v, _ in _states(dem):
        td = dem.task_dynamics(q, v)
        Mdot_ef = _fd(lambda x: np.array(dem.task_mass(x).M_ef), q, v)
        N = Mdot_ef - 2.0 * td.C_ef
        # FD round-off scales with |M_ef| / H, and M_ef grows as J^{-1}: scale by |Mdot_ef|
        _assert_fd(N + N.T, np.zeros_like(N), "Mdot_ef - 2 C_ef skew",
                   scale=max(1.0, np.abs(Mdot_ef).max()))
        # and C_ef is the formula of eq. (3) from the joint-space terms of the same call
        ref = td.J_inv_T @ (td.C - td.M @ td.J_inv @ td.Jdot) @ td.J_inv
        np.testing.assert_allclose(td.C_ef, ref, rtol=1e-12, atol=1e-12)


def test_task_dynamics_matches_separate_queries(square_dem: DEMModel) -> None:
    dem = square_dem
    for q, v, _ in _states(dem, count=2):
        td = dem.task_dynamics(q, v)
        np.testing.assert_allclose(td.M, dem.mass_matrix(q), atol=1e-15)
        np.testing.assert_allclose(td.C, dem.coriolis_matrix(q, v), atol=1e-14)
        np.testing.assert_allclose(td.J, dem.task_jacobian(q), atol=1e-15)
        np.testing.assert_allclose(td.Jdot, dem.task_jacobian_dot(q, v), atol=1e-14)
        np.testing.assert_allclose(td.p, dem.task_vector(q), atol=1e-15)
        np.testing.assert_allclose(td.pdot, td.J @ v, atol=1e-15)
        np.testing.assert_allclose(dem.joint_velocity_from_task(q, td.pdot), v, atol=1e-10)


def test_task_space_equation_and_partition(square_dem: DEMModel) -> None:
    """Eq. (3) with pddot = Jdot v + J qddot from forward dynamics, and its a-rows as eq. (7):
    M_efaa pddot_a + C_efaa pdot_a + M_efau pddot_u + C_efau pdot_u = J_bar_aa tau."""
    dem = square_dem
    nu = dem.n_u
    assert nu == dem.task_dim - dem.n_active
    for q, v, tau in _states(dem):
        td = dem.task_dynamics(q, v)
        qdd = dem.forward_dynamics(q, v, tau)
        pdd = td.Jdot @ v + td.J @ qdd
        rhs = td.J_inv_T @ dem.B_tau @ tau
        scale = max(1.0, np.abs(rhs).max())
        np.testing.assert_allclose(td.M_ef @ pdd + td.C_ef @ td.pdot, rhs, atol=1e-10 * scale)
        # the blocks tile the matrices
        np.testing.assert_array_equal(np.block([[td.M_efuu, td.M_efua], [td.M_efau, td.M_efaa]]),
                                      td.M_ef)
        np.testing.assert_array_equal(np.block([[td.C_efuu, td.C_efua], [td.C_efau, td.C_efaa]]),
                                      td.C_ef)
        np.testing.assert_array_equal(np.block([[td.J_bar_uu, td.J_bar_ua],
                                                [td.J_bar_au, td.J_bar_aa]]), td.J_inv_T)
        assert td.J_bar_aa.shape == (dem.n_active, dem.n_active)
        pu, pa = pdd[:nu], pdd[nu:]
        a_rows = td.M_efaa @ pa + td.C_efaa @ td.pdot_a + td.M_efau @ pu + td.C_efau @ td.pdot_u
        np.testing.assert_allclose(a_rows, td.J_bar_aa @ tau, atol=1e-10 * scale)
        u_rows = td.M_efuu @ pu + td.C_efuu @ td.pdot_u + td.M_efua @ pa + td.C_efua @ td.pdot_a
        np.testing.assert_allclose(u_rows, td.J_bar_ua @ tau, atol=1e-10 * scale)
        np.testing.assert_array_equal(td.p_a, td.p[nu:])
        np.testing.assert_array_equal(td.p_u, td.p[:nu])
        # M_efaa inherits symmetry and positive definiteness (section 2.1)
        assert np.linalg.eigvalsh(td.M_efaa).min() > 0


# ----------------------------------------------------------------------------- errors
def test_singular_configuration_planar() -> None:
    """Links 1 and 2 aligned (q_2 = 0 or pi): joints J1, J2, J3 collinear, det J = 0."""
    dem = DEMModel.from_urdf(urdf_path("uarm_dem"))
    for q in (np.array([0.3, 0.0, 0.7]), np.array([-1.0, np.pi, 0.4])):
        assert abs(np.linalg.det(dem.task_jacobian(q))) < 1e-15
        with pytest.raises(SingularConfigurationError) as info:
            dem.task_mass(q)
        np.testing.assert_array_equal(info.value.q, q)
        assert info.value.ratio < dem.singular_tol
        with pytest.raises(SingularConfigurationError):
            dem.task_dynamics(q, np.ones(3))
        with pytest.raises(SingularConfigurationError):
            dem.joint_velocity_from_task(q, np.ones(3))
    dem.task_mass(np.array([0.3, 0.05, 0.7]))  # close to it but regular: no error


def test_singular_configuration_spatial() -> None:
    """Spatial DEM: J is singular where the moments about the CoM of the active joint axes
    are dependent; find such a q as a sign change of det J along the shoulder pitch."""
    from scipy.optimize import brentq

    dem = DEMModel.from_urdf(urdf_path("spatial3_dem"))
    q = np.array([0.2, 0.3, -0.1, 0.5, 0.4, 0.6])

    def det(x: float) -> float:
        return float(np.linalg.det(dem.task_jacobian(np.r_[q[:4], x, q[5]])))
    grid = np.linspace(-np.pi, np.pi, 73)
    dets = np.array([det(x) for x in grid])
    k = int(np.flatnonzero(np.sign(dets[:-1]) != np.sign(dets[1:]))[0])
    root = brentq(det, grid[k], grid[k + 1], xtol=1e-14)
    q_sing = np.r_[q[:4], root, q[5]]
    with pytest.raises(SingularConfigurationError) as info:
        dem.task_mass(q_sing)
    np.testing.assert_array_equal(info.value.q, q_sing)
    assert abs(info.value.det) < 1e-12
    dem.task_mass(np.r_[q[:4], root + 0.05, q[5]])  # 0.05 rad away: regular


def test_ur5_task_jacobian_square() -> None:
    """Six joints: p = [q_b; pose] (pin_dem.task_coords), J is 9 x 9 (tests/test_task_coords.py
    covers the layouts)."""
    dem = DEMModel.from_urdf(urdf_path("ur5_dem"))
    q = dem.neutral() + 0.3
    assert dem.task_jacobian(q).shape == (9, 9)
    assert dem.task_dynamics(q, np.zeros(9)).M_ef.shape == (9, 9)


def test_dimension_errors(dem: DEMModel) -> None:
    q, v = dem.neutral(), np.zeros(dem.nv)
    with pytest.raises(DimensionError) as info:
        dem.mass_matrix(np.zeros(dem.nq + 1))
    assert info.value.expected == (dem.nq,) and info.value.got == (dem.nq + 1,)
    with pytest.raises(DimensionError):
        dem.task_vector(np.zeros((dem.nq, 1)))
    with pytest.raises(DimensionError):
        dem.coriolis_matrix(q, np.zeros(dem.nv - 1))
    with pytest.raises(DimensionError):
        dem.forward_dynamics(q, v, np.zeros(dem.nv + 1))  # neither n_active nor nv
    with pytest.raises(DimensionError):
        dem.inverse_dynamics(q, v, np.zeros(2 * dem.nv))
