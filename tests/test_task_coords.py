"""Task coordinates for any number of joints (pin_dem.task_coords): the base-rooted layout's
J and Jdot against finite differences on the manifold, task_from_pose against the model's own
p and pdot, the n = 3 layout unchanged (outputs of the code before the layout, stored), and
every error's suggested fix executed."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from pin_dem import DEMModel, euler
from pin_dem.euler import zyx_to_rotation
from pin_dem.examples import urdf_path
from pin_dem.task_coords import TaskCoordinates, TaskCoordinatesError
from tests.pin_dem_chains import random_chain

H = 1e-6
DATA = Path(__file__).parent / "data" / "task_n3_reference.npz"


def _models() -> dict[str, DEMModel]:
    ur5 = DEMModel.from_urdf(urdf_path("ur5_dem"))
    R = zyx_to_rotation(np.array([0.3, -0.2, 2.9]))
    seven = DEMModel(random_chain(3, 7, False), task=TaskCoordinates(extra=("joint4",)),
                     orientation_ref=R)
    five = DEMModel(random_chain(4, 5, False),
                    task=TaskCoordinates(controlled=("x", "y", "z", "yaw", "roll")))
    return {"ur5": ur5, "seven": seven, "five": five}


MODELS = _models()


def _rel_angles(d: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * d))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_jacobian_and_rate_fd(name: str) -> None:
    """J = dp/dq and Jdot = dJ/dt along v by central differences; the spherical root's q are
    its ZYX angles and v their rates, so q + h v is the manifold step (pin.integrate)."""
    dem = MODELS[name]
    assert dem.task_dim == dem.nv and dem.n_u == 3 and dem.base_rooted
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, dem.nq)
        v = rng.uniform(-1.0, 1.0, dem.nv)
        J = dem.task_jacobian(q)
        np.testing.assert_array_equal(J[:3], np.eye(3, dem.nv))  # rows [I 0]
        Jfd = np.stack([_rel_angles(dem.task_vector(q + H * e) - dem.task_vector(q - H * e))
                        / (2 * H) for e in np.eye(dem.nv)], axis=-1)
        assert np.abs(J - Jfd).max() < 1e-7 * max(1.0, np.abs(J).max())
        Jd = dem.task_jacobian_dot(q, v)
        Jdfd = (dem.task_jacobian(q + H * v) - dem.task_jacobian(q - H * v)) / (2 * H)
        assert np.abs(Jd - Jdfd).max() < 1e-7 * max(1.0, np.abs(Jd).max())
        td = dem.task_dynamics(q, v)
        np.testing.assert_allclose(td.Jdot, Jd, atol=1e-12)
        np.testing.assert_allclose(td.J_inv @ td.J, np.eye(dem.nv), atol=1e-9)
        np.testing.assert_allclose(td.M_ef, td.M_ef.T, atol=1e-12)
        assert np.linalg.eigvalsh(td.M_ef).min() > 0


@pytest.mark.parametrize("name", sorted(MODELS))
def test_task_from_pose(name: str) -> None:
    """(p, pdot) rebuilt from the camera's pose, its rate and the encoders equal the model's
    own p and J v (the base rate solved from the angular rows)."""
    dem = MODELS[name]
    rng = np.random.default_rng(2)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, dem.nq)
        v = rng.uniform(-1.0, 1.0, dem.nv)
        pose = dem.ee_pose_from_placement(dem.ee_placement(q))
        pin.computeJointJacobians(dem._vmodel, dem._vdata, dem._q(q))
        J6 = pin.getFrameJacobian(dem._vmodel, dem._vdata, dem._vee,
                                  pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        w_v = J6 @ v
        rate = np.concatenate((euler.rate_matrix_inverse(pose[:3]) @ w_v[3:], w_v[:3]))
        p, pdot = dem.task_from_pose(q, pose, rate, v[3:])
        np.testing.assert_allclose(p, dem.task_vector(q), atol=1e-12)
        np.testing.assert_allclose(pdot, dem.task_jacobian(q) @ v, atol=1e-10)


@pytest.mark.parametrize("name", ["uarm_dem", "spatial3_dem"])
def test_n3_layout_unchanged(name: str) -> None:
    """The paper's p, J, Jdot, J^{-1}, M_ef and C_ef as the code before the base-rooted layout
    computed them (stored in tests/data), to 1e-12."""
    ref = np.load(DATA)
    dem = DEMModel.from_urdf(urdf_path(name))
    assert not dem.base_rooted
    for k in range(3):
        td = dem.task_dynamics(ref[f"{name}/{k}/q"], ref[f"{name}/{k}/v"])
        for key in ("p", "J", "Jdot", "M_ef", "C_ef", "J_inv"):
            np.testing.assert_allclose(np.asarray(getattr(td, key)), ref[f"{name}/{k}/{key}"],
                                       rtol=0, atol=1e-12, err_msg=f"{name} {key}")


def _suggested(exc: TaskCoordinatesError) -> TaskCoordinates:
    """The fix an error message suggests (``key = [...]``), as task coordinates."""
    m = re.search(r"e\.g\. (controlled|extra) = (\[.*?\])", str(exc))
    assert m, f"no suggestion in {exc}"
    values = tuple(re.findall(r"'([^']+)'", m.group(2)))
    return TaskCoordinates(**{m.group(1): values})


@pytest.mark.parametrize("n", [4, 5, 7, 8])
def test_error_names_key_and_suggestion_works(n: int) -> None:
    """Without a choice a 4-, 5-, 7- or 8-joint DEM still loads; its task-space dynamics name
    the missing key, and the suggested choice gives a square, regular layout."""
    chain = random_chain(10 + n, n, False)
    dem = DEMModel(chain)
    q = np.random.default_rng(0).uniform(-1.0, 1.0, dem.nq)
    with pytest.raises(TaskCoordinatesError) as info:
        dem.task_mass(q)
    assert info.value.key == ("task.extra" if n >= 7 else "task.controlled")
    fixed = DEMModel(chain, task=_suggested(info.value))
    assert fixed.task_dim == fixed.nv
    assert fixed.task_mass(q).M_ef.shape == (fixed.nv, fixed.nv)


def test_explicit_wrong_choice_fails_at_construction() -> None:
    chain = random_chain(5, 7, False)
    with pytest.raises(TaskCoordinatesError, match="no active joint 'elbow'") as info:
        DEMModel(chain, task=TaskCoordinates(extra=("elbow",)))
    assert info.value.key == "task.extra"
    with pytest.raises(TaskCoordinatesError, match="x y z") as info:
        DEMModel(chain, task=TaskCoordinates(controlled=("x", "y", "yaw", "pitch", "roll")))
    assert info.value.key == "task.controlled"
    with pytest.raises(TaskCoordinatesError, match="unknown coordinate"):
        TaskCoordinates(controlled=("x", "w"))
