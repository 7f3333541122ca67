"""Bring your own robot (issue 8, section 6): URDFs nobody here wrote, through the command line
with its defaults, each DEM checked against its SM by Pinocchio alone.

Robots: a SPART-style chaser whose last link ``Link_EE`` has mass (written here), UR10 with
``--ee tool0``, kinova (continuous joints, meshes) mounted with ``pin-dem mount``, xarm7, and
panda (prismatic fingers) and z1 (gripper jaw) mounted with those joints locked (``--lock``),
all from example-robot-data. The equivalence check builds both models with
``pin.buildModelFromUrdf`` (SM: free-flyer root on the SM URDF as given; DEM: a fixed-base
model with a spherical ZYX passive root on the DEM URDF that ``pin-dem dem`` wrote), drives both
with the same torque history for 2 s from rest with the centre of mass at the origin, and
compares the end-effector relative to the centre of mass (SM) with the DEM's end-effector. The
DEM is exact (Liang, Xu, Bergerman 1998), so the difference is integration round-off: it must
stay below 1e-8 of the reach.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from pin_dem import DEMModel, SMModel, chain_from_urdf, sm_to_dem
from pin_dem.examples import example_robot_path
from pin_dem.sim.cli.main import main

SPART_CHASER = """<?xml version="1.0"?>
<robot name="spart_chaser">
  <link name="Spacecraft">
    <inertial><origin xyz="0.01 -0.02 0.03" rpy="0 0 0"/><mass value="120"/>
      <inertia ixx="20" ixy="0.5" ixz="-0.3" iyy="25" iyz="0.2" izz="30"/></inertial>
  </link>
  <link name="Link_1">
    <inertial><origin xyz="0 0 0.15" rpy="0 0 0"/><mass value="4"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="Link_2">
    <inertial><origin xyz="0.3 0 0" rpy="0 0 0"/><mass value="6"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.19" iyz="0" izz="0.19"/></inertial>
  </link>
  <link name="Link_3">
    <inertial><origin xyz="0.25 0 0" rpy="0 0 0"/><mass value="4"/>
      <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.09" iyz="0" izz="0.09"/></inertial>
  </link>
  <link name="Link_4">
    <inertial><origin xyz="0.05 0 0" rpy="0 0 0"/><mass value="1.5"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
  </link>
  <link name="Link_EE">
    <inertial><origin xyz="0.04 0 0" rpy="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/></inertial>
  </link>
  <joint name="Joint_1" type="revolute"><parent link="Spacecraft"/><child link="Link_1"/>
    <origin xyz="0.5 0.1 0.4" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit effort="100" velocity="2" lower="-3.14" upper="3.14"/></joint>
  <joint name="Joint_2" type="revolute"><parent link="Link_1"/><child link="Link_2"/>
    <origin xyz="0 0 0.3" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit effort="100" velocity="2" lower="-3.14" upper="3.14"/></joint>
  <joint name="Joint_3" type="revolute"><parent link="Link_2"/><child link="Link_3"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit effort="100" velocity="2" lower="-3.14" upper="3.14"/></joint>
  <joint name="Joint_4" type="revolute"><parent link="Link_3"/><child link="Link_4"/>
    <origin xyz="0.5 0 0" rpy="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit effort="100" velocity="2" lower="-3.14" upper="3.14"/></joint>
  <joint name="Joint_EE" type="fixed"><parent link="Link_4"/><child link="Link_EE"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/></joint>
</robot>
"""

ROBOTS = ["spart_chaser", "ur10", "kinova", "xarm7", "panda", "z1"]
#: arms mounted with joints locked: (URDF, --lock options, end-effector)
LOCKED = {
    "panda": ("panda_description/urdf/panda.urdf", ["--lock", "panda_finger_joint1=0.02"],
              "panda_hand_tcp"),  # both fingers (the second mimics the first) at 2 cm
    "z1": ("z1_description/urdf/z1.urdf", ["--lock", "jointGripper=-0.3"], "gripperMover"),
}


def _sm_urdf(label: str, folder: Path) -> tuple[Path, list[str], str]:
    """The SM URDF of a robot (written by the CLI where it takes a step), the options of
    ``pin-dem dem`` and the end-effector link name."""
    if label == "spart_chaser":
        path = folder / "spart_chaser.urdf"
        path.write_text(SPART_CHASER)
        return path, [], "Link_EE"
    if label == "ur10":
        return example_robot_path("ur_description/urdf/ur10_robot.urdf"), ["--ee", "tool0"], \
            "tool0"
    if label == "kinova":
        path = folder / "kinova_sm.urdf"
        arm = example_robot_path("kinova_description/robots/kinova.urdf")
        assert main(["mount", str(arm), "--base-mass", "150", "--base-inertia", "20", "25",
                     "30", "--base-size", "1", "0.9", "0.8", "--at", "0.5", "0", "0.4",
                     "-o", str(path)]) == 0
        return path, [], "j2s6s200_end_effector"
    if label in LOCKED:
        relative, lock, ee = LOCKED[label]
        path = folder / f"{label}_sm.urdf"
        assert main(["mount", str(example_robot_path(relative)), "--base-mass", "150",
                     "--base-inertia", "20", "25", "30", "--at", "0.5", "0", "0.4", *lock,
                     "-o", str(path)]) == 0
        return path, [], ee
    return example_robot_path("xarm_description/urdf/xarm7.urdf"), [], "link_eef"


def _sm_qdot(model: pin.Model, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """dq/dt of Pinocchio's free-flyer + revolute/continuous q (q in R^nq, no chart)."""
    qdot = np.zeros(model.nq)
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        iq, iv = jm.idx_q, jm.idx_v
        if jm.nq == 7:  # free flyer: v = [linear, angular] in the base frame
            quat = pin.Quaternion(q[iq + 6], q[iq + 3], q[iq + 4], q[iq + 5])
            qdot[iq:iq + 3] = quat.normalized().toRotationMatrix() @ v[iv:iv + 3]
            w = v[iv + 3:iv + 6]
            x, y, z, s = q[iq + 3:iq + 7]
            # d/dt quat = 1/2 quat (x) (w, 0), Hamilton product, coefficients (x, y, z, w)
            qdot[iq + 3:iq + 6] = 0.5 * (s * w + np.cross([x, y, z], w))
            qdot[iq + 6] = -0.5 * np.dot([x, y, z], w)
        elif jm.nq == 2:  # continuous: (cos, sin)
            qdot[iq], qdot[iq + 1] = -q[iq + 1] * v[iv], q[iq] * v[iv]
        else:
            qdot[iq] = v[iv]
    return qdot


def _simulate(model: pin.Model, q0: np.ndarray, tau_of_t, t_eval: np.ndarray,
              sm: bool) -> np.ndarray:
    data = model.createData()
    nq, nv = model.nq, model.nv

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, v = y[:nq], y[nq:]
        if sm:
            q = q.copy()
            q[3:7] /= np.linalg.norm(q[3:7])
        a = pin.aba(model, data, q, v, tau_of_t(t))
        return np.concatenate([_sm_qdot(model, q, v) if sm else v, a])

    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), np.concatenate([q0, np.zeros(nv)]),
                    method="DOP853", rtol=1e-12, atol=1e-13, t_eval=t_eval)
    assert sol.success, sol.message
    return sol.y[:nq].T


@pytest.mark.parametrize("label", ROBOTS)
def test_dem_equivalent_to_sm_by_pinocchio(label: str, tmp_path: Path) -> None:
    sm_path, options, ee = _sm_urdf(label, tmp_path)
    dem_path = tmp_path / f"{label}_dem.urdf"
    assert main(["dem", str(sm_path), *options, "-o", str(dem_path)]) == 0

    sm = pin.buildModelFromUrdf(str(sm_path), pin.JointModelFreeFlyer())
    dem = pin.buildModelFromUrdf(str(dem_path), pin.JointModelSphericalZYX())
    sm.gravity.linear[:] = 0.0
    dem.gravity.linear[:] = 0.0
    names = [dem.names[j] for j in range(2, dem.njoints)]  # the active joints, in order
    n = len(names)
    assert dem.nq == dem.nv == 3 + n and sm.nv == 6 + n

    angles = 0.4 * np.sin(1.0 + 1.3 * np.arange(n))
    q_dem0 = np.concatenate([np.zeros(3), angles])
    q_sm0 = pin.neutral(sm)
    for theta, name in zip(angles, names, strict=True):
        jm = sm.joints[sm.getJointId(name)]
        if jm.nq == 2:
            q_sm0[jm.idx_q:jm.idx_q + 2] = np.cos(theta), np.sin(theta)
        else:
            q_sm0[jm.idx_q] = theta
    sm_data = sm.createData()
    q_sm0[:3] -= pin.centerOfMass(sm, sm_data, q_sm0)  # centre of mass at the origin, at rest

    # torques that give about 0.3 rad/s^2 on each joint of the free-floating system:
    # a_i = 0.3 / (M^-1)_ii, three frequencies
    Minv = pin.computeMinverse(sm, sm_data, q_sm0)
    Minv = np.triu(Minv) + np.triu(Minv, 1).T
    sm_v_of = [sm.joints[sm.getJointId(nm)].idx_v for nm in names]
    amp = 0.3 / np.diag(Minv)[sm_v_of]
    freq = 0.3 + 0.2 * np.arange(n)

    def tau_active(t: float) -> np.ndarray:
        return amp * np.sin(2 * np.pi * freq * t + 0.5 * np.arange(n))

    def tau_sm(t: float) -> np.ndarray:
        out = np.zeros(sm.nv)
        out[sm_v_of] = tau_active(t)
        return out

    def tau_dem(t: float) -> np.ndarray:
        return np.concatenate([np.zeros(3), tau_active(t)])

    t = np.linspace(0.0, 2.0, 81)
    qs_sm = _simulate(sm, q_sm0, tau_sm, t, sm=True)
    qs_dem = _simulate(dem, q_dem0, tau_dem, t, sm=False)

    f_sm, f_dem = sm.getFrameId(ee), dem.getFrameId(ee)
    dem_data = dem.createData()
    p_sm, p_dem, r_err, joint_travel = [], [], 0.0, 0.0
    for q_s, q_d in zip(qs_sm, qs_dem, strict=True):
        q_s = q_s.copy()
        q_s[3:7] /= np.linalg.norm(q_s[3:7])
        pin.framesForwardKinematics(sm, sm_data, q_s)
        com = pin.centerOfMass(sm, sm_data, q_s)
        pin.framesForwardKinematics(dem, dem_data, q_d)
        p_sm.append(sm_data.oMf[f_sm].translation - com)
        p_dem.append(dem_data.oMf[f_dem].translation.copy())
        r_err = max(r_err, np.abs(sm_data.oMf[f_sm].rotation
                                  - dem_data.oMf[f_dem].rotation).max())
        joint_travel = max(joint_travel, np.abs(q_d[3:] - angles).max())
    diff = np.abs(np.array(p_sm) - np.array(p_dem)).max()
    reach = np.linalg.norm(np.array(p_sm), axis=1).max()
    print(f"{label}: n = {n}, reach {reach:.3f} m, joint travel {joint_travel:.3f} rad, "
          f"max |p_ee,SM - p_ee,DEM| = {diff:.3e} m = {diff / reach:.2e} of the reach, "
          f"max rotation difference {r_err:.2e}")
    assert joint_travel > 0.2  # the arm really moved
    assert diff <= 1e-8 * reach
    assert r_err <= 1e-8


def test_kinova_continuous_joints_dem_sm_round_trip(tmp_path: Path) -> None:
    """Defect: SMModel.state_from_dem raised a broadcast error and dem_state returned the
    (cos, sin) pairs of the continuous joints as angles."""
    sm_path, _, _ = _sm_urdf("kinova", tmp_path)
    sm = SMModel.from_urdf(sm_path)
    assert sm.nq == 7 + 6 + 3  # three continuous joints: two coordinates each
    dem = DEMModel(sm_to_dem(chain_from_urdf(sm_path)))
    rng = np.random.default_rng(8)
    for _ in range(3):
        q_d = np.concatenate([rng.uniform(-0.5, 0.5, 3), rng.uniform(-3.0, 3.0, 6)])
        v_d = rng.normal(size=9)
        q, v = sm.state_from_dem(q_d, v_d)
        q_back, v_back = sm.dem_state(q, v)
        np.testing.assert_allclose(q_back, q_d, atol=1e-12)
        np.testing.assert_allclose(v_back, v_d, atol=1e-12)
        # independent: the SM's end-effector from its centre of mass is the DEM's
        np.testing.assert_allclose(sm.ee_position_from_com(q),
                                   dem.ee_placement(q_d).translation, atol=1e-12)
        np.testing.assert_allclose(sm.centroidal_momentum(q, v)[0], 0.0, atol=1e-12)


def test_mount_pose_meshes_and_spacecraft(tmp_path: Path) -> None:
    """The mounted SM places the arm at the mounting pose (Pinocchio on the raw arm vs the SM),
    keeps the arm's meshes with paths that resolve, and roots at the spacecraft."""
    from lxml import etree

    arm = example_robot_path("kinova_description/robots/kinova.urdf")
    path = tmp_path / "sm.urdf"
    assert main(["mount", str(arm), "--base-mass", "150", "--base-inertia", "20", "25", "30",
                 "--at", "0.5", "0.1", "0.4", "--rpy", "0.1", "-0.2", "0.3", "-o",
                 str(path)]) == 0
    root = etree.parse(str(path)).getroot()
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes and all(Path(f).is_file() for f in meshes)
    chain = chain_from_urdf(path)
    assert chain.bodies[0].name == "spacecraft"
    assert chain.bodies[0].mass == pytest.approx(150.0 + 0.46784)  # + the arm's base link

    raw = pin.buildModelFromUrdf(str(arm))  # fixed base at the arm's root frame
    sm = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    q_raw = pin.neutral(raw)
    q_sm = pin.neutral(sm)
    raw_data, sm_data = raw.createData(), sm.createData()
    pin.framesForwardKinematics(raw, raw_data, q_raw)
    pin.framesForwardKinematics(sm, sm_data, q_sm)
    mount = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.5, 0.1, 0.4]))
    ee = "j2s6s200_end_effector"
    expected = mount * raw_data.oMf[raw.getFrameId(ee)]
    got = sm_data.oMf[sm.getFrameId(ee)]
    np.testing.assert_allclose(got.homogeneous, expected.homogeneous, atol=1e-12)
    arm_mass = sum(float(m.get("value")) for m in etree.parse(str(arm)).iter("mass"))
    np.testing.assert_allclose(pin.computeTotalMass(sm), 150.0 + arm_mass, rtol=1e-14)
