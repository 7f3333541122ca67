"""Locked joints (``--lock JOINT[=VALUE]``, ``lock=``): the locked URDF against Pinocchio's own
``buildReducedModel`` of the full model, panda and z1 mounted through the suggestions their
errors print (each suggestion is executed), and the one-line refusals (unknown joint, value
outside the limits, mimic joints, a branch still moving below a lock, SM/DEM role marks)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from lxml import etree
from test_equivalence import TOL as EQUIVALENCE_TOL
from test_equivalence import _start, run_pair
from test_sm import torque_history

from pin_dem import DEMModel, SMModel, chain_from_urdf, sm_to_dem
from pin_dem.errors import BranchingTreeError, LockError, MimicJointError
from pin_dem.examples import example_robot_path
from pin_dem.lock import lock_joints, parse_lock_option, resolve_lock
from pin_dem.sim.cli.main import main
from pin_dem.urdf_io import read_xml

PANDA = example_robot_path("panda_description/urdf/panda.urdf")
Z1 = example_robot_path("z1_description/urdf/z1.urdf")
UR5 = example_robot_path("ur_description/urdf/ur5_robot.urdf")
MOUNT = ["--base-mass", "150", "--base-inertia", "20", "25", "30", "--at", "0.5", "0", "0.4"]
TOL = 1e-12


def _one_line_error(capsys: pytest.CaptureFixture[str], code: int, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("pin-dem: error:"), err
    for needle in needles:
        assert needle in err, err
    return err


def _ok(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 0, err


def _random_q(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    lower = np.maximum(model.lowerPositionLimit, -np.pi)
    upper = np.minimum(model.upperPositionLimit, np.pi)
    q = pin.randomConfiguration(model, lower, upper)
    return np.asarray(q)


CASES = [
    ("panda", PANDA, {"panda_finger_joint1": 0.02}, "panda_hand_tcp"),
    ("z1", Z1, {"jointGripper": -0.7}, "gripperMover"),
    ("ur5", UR5, {"elbow_joint": 0.7, "wrist_3_joint": -0.4}, "tool0"),
]


@pytest.mark.parametrize(("label", "path", "lock", "ee"), CASES, ids=[c[0] for c in CASES])
def test_locked_urdf_equals_reduced_model(label: str, path: Path, lock: dict[str, float],
                                          ee: str) -> None:
    """The locked URDF (fixed base, and the chain pin-dem reads, free-flyer root) against
    ``pin.buildReducedModel`` of the full model at the locked configuration: same joints,
    mass matrix and end-effector placement at random configurations, to 1e-12."""
    values = resolve_lock(read_xml(path), lock)  # panda: finger 2 follows finger 1
    assert set(values) >= set(lock)
    for root in (None, pin.JointModelFreeFlyer()):
        full = pin.buildModelFromUrdf(str(path)) if root is None else \
            pin.buildModelFromUrdf(str(path), root)
        q_ref = pin.neutral(full)
        for name, value in values.items():
            q_ref[full.joints[full.getJointId(name)].idx_q] = value
        reduced = pin.buildReducedModel(full, [full.getJointId(n) for n in values], q_ref)
        text = etree.tostring(lock_joints(read_xml(path), lock), encoding="unicode")
        if root is None:
            locked = pin.buildModelFromXML(text)
        else:  # the chain pin-dem reads (fixed links merged), written back and loaded
            chain = chain_from_urdf(path, ee=ee, lock=lock)
            locked = SMModel(chain).model
            ee = chain.ee_name
        assert list(locked.names) == list(reduced.names)
        data_l, data_r = locked.createData(), reduced.createData()
        f_l, f_r = locked.getFrameId(ee), reduced.getFrameId(ee)
        rng = np.random.default_rng(17)
        for _ in range(5):
            q = _random_q(reduced, rng)
            M_l = pin.crba(locked, data_l, q)
            M_r = pin.crba(reduced, data_r, q)
            np.testing.assert_allclose(np.triu(M_l), np.triu(M_r), rtol=0, atol=TOL)
            pin.framesForwardKinematics(locked, data_l, q)
            pin.framesForwardKinematics(reduced, data_r, q)
            np.testing.assert_allclose(data_l.oMf[f_l].homogeneous,
                                       data_r.oMf[f_r].homogeneous, rtol=0, atol=TOL)
        assert pin.computeTotalMass(locked) == pytest.approx(pin.computeTotalMass(full),
                                                             rel=1e-14)


@pytest.mark.parametrize(("path", "lock"), [
    (PANDA, ["--lock", "panda_finger_joint1"]),
    (Z1, ["--lock", "jointGripper"]),
], ids=["panda", "z1"])
def test_locked_arm_sm_and_dem_equivalent(path: Path, lock: list[str], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """Each arm mounted with its hand locked and mapped by ``pin-dem dem``: the project's
    SM-vs-DEM check (tests/test_equivalence.py, RK4 at 1 ms, from a moving start)."""
    sm_path, dem_path = tmp_path / "sm.urdf", tmp_path / "dem.urdf"
    _ok(capsys, ["mount", str(path), *MOUNT, *lock, "-o", str(sm_path)])
    _ok(capsys, ["dem", str(sm_path), "-o", str(dem_path)])
    sm, dem = SMModel.from_urdf(sm_path), DEMModel.from_urdf(dem_path)
    assert DEMModel(sm_to_dem(chain_from_urdf(sm_path))).n_active == dem.n_active
    q, v = _start(dem, seed=3)
    amplitude = 0.3 * np.diag(dem.mass_matrix(q))[dem.n_base:]
    err = run_pair(sm, dem, q, v, torque_history(dem.n_active, amplitude, 4), 1.0)
    reach = sum(np.linalg.norm(j.translation) for j in dem.chain.joints) + 0.2
    assert err["max_rate"] < 10.0 and err["ee_moved"] > 0.01, err
    assert err["ee"] <= EQUIVALENCE_TOL * reach, err
    assert err["attitude"] <= EQUIVALENCE_TOL and err["joints"] <= EQUIVALENCE_TOL, err


def _suggested(err: str, option: str) -> list[str]:
    """The options ``option ...`` an error message suggests, as argv words."""
    found = re.findall(rf"((?:{option} [^\s;(),]+ ?)+)", err)
    assert found, err
    return shlex.split(found[0])


def test_panda_error_suggests_the_lock_that_mounts_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "panda_sm.urdf")
    err = _one_line_error(capsys, main(["mount", str(PANDA), *MOUNT, "-o", out]),
                          "panda_finger_joint1", "prismatic", "--lock")
    lock = _suggested(err, "--lock")
    assert lock == ["--lock", "panda_finger_joint1"]
    _ok(capsys, ["mount", str(PANDA), *MOUNT, *lock, "-o", out])
    _ok(capsys, ["dem", out, "-o", str(tmp_path / "panda_dem.urdf")])
    chain = chain_from_urdf(out)
    assert chain.n == 7 and chain.ee_name == "panda_hand_tcp"
    # the raw arm through pin-dem dem: the same suggestion, also executed
    err = _one_line_error(capsys, main(["dem", str(PANDA)]), "--lock panda_finger_joint1")
    _ok(capsys, ["dem", str(PANDA), *_suggested(err, "--lock"), "-o",
                 str(tmp_path / "d.urdf")])


def test_panda_both_fingers_and_mimic_consistency(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Both fingers locked explicitly: accepted at the mimicked value, refused otherwise;
    locking only the mimic joint names its master, and that suggestion works."""
    both = chain_from_urdf(PANDA, lock={"panda_finger_joint1": 0.01,
                                        "panda_finger_joint2": 0.01})
    one = chain_from_urdf(PANDA, lock={"panda_finger_joint1": 0.01})
    np.testing.assert_array_equal(both.bodies[-1].inertia, one.bodies[-1].inertia)
    with pytest.raises(LockError, match="must be 0.01"):
        chain_from_urdf(PANDA, lock={"panda_finger_joint1": 0.01, "panda_finger_joint2": 0.0})
    code = main(["mount", str(PANDA), *MOUNT, "--lock", "panda_finger_joint2"])
    err = _one_line_error(capsys, code, "panda_finger_joint2", "mimics", "still moves")
    _ok(capsys, ["mount", str(PANDA), *MOUNT, *_suggested(err, "--lock"), "-o",
                 str(tmp_path / "p.urdf")])


def test_z1_error_suggestions_both_work(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """Defect: z1's error suggested ``--ee gripperMover``, which failed with the same message.
    Now it also offers to lock the jaw; each suggestion mounts and maps."""
    err = _one_line_error(capsys, main(["mount", str(Z1), *MOUNT]), "gripperMover",
                          "jointGripper")
    for option, n, ee in (("--ee", 7, "gripperMover_ee"), ("--lock", 6, "gripperMover")):
        out = str(tmp_path / f"z1{option}.urdf")
        _ok(capsys, ["mount", str(Z1), *MOUNT, *_suggested(err, option), "-o", out])
        _ok(capsys, ["dem", out, "-o", str(tmp_path / f"z1{option}_dem.urdf")])
        chain = chain_from_urdf(out)
        assert (chain.n, chain.ee_name) == (n, ee)


def test_unknown_joint_and_limits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = _one_line_error(capsys, main(["mount", str(Z1), *MOUNT, "--lock", "jointGriper"]),
                          "jointGriper", "no such joint", "did you mean 'jointGripper'")
    fixed = re.search(r"did you mean '(\S+)'", err)
    assert fixed is not None
    _ok(capsys, ["mount", str(Z1), *MOUNT, "--lock", fixed[1], "-o",
                 str(tmp_path / "z.urdf")])
    _one_line_error(capsys, main(["mount", str(Z1), *MOUNT, "--lock", "jointGripper=0.5"]),
                    "'jointGripper'", "0.5 rad", "outside the joint's limits [-1.5707, 0.0]")
    _one_line_error(capsys, main(["dem", str(PANDA), "--lock", "panda_finger_joint1=-0.01"]),
                    "'panda_finger_joint1'", "m is outside", "[0.0, 0.04] m")
    _one_line_error(capsys, main(["dem", str(PANDA), "--lock", "panda_joint8"]),
                    "'panda_joint8'", "fixed joint already")
    _one_line_error(capsys, main(["dem", str(Z1), "--lock", "joint1=0.1", "--lock",
                                  "joint1=0.2"]), "'joint1'", "locked twice")
    with pytest.raises(SystemExit) as exit_info:
        main(["dem", str(Z1), "--lock", "joint1=abc"])
    assert exit_info.value.code == 2
    assert "--lock" in capsys.readouterr().err
    assert parse_lock_option("j") == ("j", 0.0) and parse_lock_option("j=-0.5") == ("j", -0.5)


def _link(name: str, mass: float = 1.0) -> str:
    return (f'<link name="{name}"><inertial><mass value="{mass}"/><inertia ixx="0.01" ixy="0" '
            'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>')


def _joint(name: str, parent: str, child: str, extra: str = "", kind: str = "revolute") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link='
            f'"{child}"/><origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit '
            f'lower="-3" upper="3" effort="1" velocity="1"/>{extra}</joint>')


def test_mimic_joints_are_refused_by_name() -> None:
    """Defect: a mimic joint was read as an independent joint. Locking its master locks it
    at multiplier * value + offset."""
    text = ('<robot name="m">' + _link("base", 10) + _link("a") + _link("b") + _link("c")
            + _joint("j1", "base", "a")
            + _joint("j2", "a", "b", '<mimic joint="j1" multiplier="-2" offset="0.1"/>')
            + _joint("j3", "b", "c") + '<link name="tip"/>'
            + _joint("tip_fixed", "c", "tip", kind="fixed") + "</robot>")
    with pytest.raises(MimicJointError, match="joint 'j2': mimics joint 'j1'") as info:
        chain_from_urdf(text)
    assert (info.value.joint, info.value.master) == ("j2", "j1")
    assert resolve_lock(read_xml(text), {"j1": 0.3}) == pytest.approx({"j1": 0.3, "j2": -0.5})
    chain = chain_from_urdf(text, lock={"j1": 0.3})
    assert [j.name for j in chain.joints] == ["j3"]
    with pytest.raises(LockError, match="'j2'.*-3.1.*mimics a locked joint.*outside"):
        chain_from_urdf(text, lock={"j1": 1.6})


def test_branch_still_moving_below_a_lock(capsys: pytest.CaptureFixture[str],
                                          tmp_path: Path) -> None:
    """Locking the first joint of a side branch leaves the branch moving below it: the error
    names both joints, and its suggestion (executed) makes the chain serial."""
    text = ('<robot name="tree">' + _link("base", 10) + _link("l1") + _link("a1") + _link("a2")
            + _link("b1") + _joint("j1", "base", "l1") + _joint("jA", "l1", "a1")
            + _joint("jA2", "a1", "a2") + _joint("jB", "l1", "b1") + '<link name="tipA"/>'
            + '<link name="tipB"/>' + _joint("tA", "a2", "tipA", kind="fixed")
            + _joint("tB", "b1", "tipB", kind="fixed") + "</robot>")
    path = tmp_path / "tree.urdf"
    path.write_text(text)
    with pytest.raises(BranchingTreeError) as info:
        chain_from_urdf(path, lock={"jA": 0.2})
    assert "'jA2' still moves below the locked joint 'jA'" in str(info.value)
    assert info.value.suggested_lock
    err = _one_line_error(capsys, main(["dem", str(path), "--lock", "jA=0.2"]), "jA2", "jA")
    extra = _suggested(err, "--lock")
    _ok(capsys, ["dem", str(path), "--lock", "jA=0.2", *extra, "-o",
                 str(tmp_path / "d.urdf")])


def test_roles_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``pin-dem sm`` on an SM-marked URDF and ``pin-dem dem`` on a DEM-marked one: one line
    each; the command the first suggests runs."""
    sm, dem = tmp_path / "z1_sm.urdf", tmp_path / "z1_dem.urdf"
    _ok(capsys, ["mount", str(Z1), *MOUNT, "--lock", "jointGripper", "-o", str(sm)])
    _ok(capsys, ["dem", str(sm), "-o", str(dem)])
    err = _one_line_error(capsys, main(["sm", str(sm), "-m", "100"]), "marked as a space-"
                          "manipulator (SM) URDF", "pin-dem sm reads a DEM URDF")
    command = re.search(r"\((pin-dem dem .*) writes", err)
    assert command is not None
    _ok(capsys, [*shlex.split(command[1])[1:], "-o", str(tmp_path / "again.urdf")])
    _one_line_error(capsys, main(["dem", str(dem)]), "marked as a DEM URDF",
                    "pin-dem dem reads an SM URDF")
