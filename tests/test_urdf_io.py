"""URDF <-> Chain: every bad input of issue 2 section 2 raises its named error, fixed joints
are merged by the parallel-axis theorem, and writing then reading is lossless."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pin_dem import DEMModel, SMModel, chain_from_urdf, chain_to_urdf
from pin_dem.errors import (
    BranchingTreeError,
    DuplicateNameError,
    EndEffectorError,
    InvalidInertiaError,
    InvalidModelError,
    KinematicLoopError,
    UnsupportedJointError,
    URDFParseError,
)
from pin_dem.examples import _ur5_path, spatial3_sm, uarm_dem, urdf_path


def link(name: str, mass: float | None = 1.0, xyz: str = "0.1 0 0",
         inertia: str = 'ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"') -> str:
    if mass is None:
        return f'<link name="{name}"/>'
    return (f'<link name="{name}"><inertial><origin xyz="{xyz}" rpy="0 0 0"/>'
            f'<mass value="{mass}"/><inertia {inertia}/></inertial></link>')


def joint(name: str, parent: str, child: str, kind: str = "revolute", xyz: str = "0.3 0 0",
          rpy: str = "0 0 0", axis: str = "0 0 1") -> str:
    limit = '<limit effort="1" velocity="1" lower="-3" upper="3"/>' if kind in (
        "revolute", "prismatic") else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{limit}</joint>')


def robot(*parts: str) -> str:
    return '<?xml version="1.0"?><robot name="r">' + "".join(parts) + "</robot>"


def good_parts() -> list[str]:
    """base -j1-> l1 -j2-> l2 -fixed-> tip (massless end-effector)."""
    return [link("base", 10.0, "0 0 0", 'ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"'),
            link("l1"), link("l2"), link("tip", None),
            joint("j1", "base", "l1"), joint("j2", "l1", "l2"),
            joint("tip_fixed", "l2", "tip", "fixed", xyz="0.25 0 0")]


def test_good_chain() -> None:
    chain = chain_from_urdf(robot(*good_parts()))
    assert chain.n == 2 and chain.ee_name == "tip"
    assert [b.name for b in chain.bodies] == ["base", "l1", "l2"]
    np.testing.assert_array_equal(chain.ee_translation, [0.25, 0, 0])
    assert chain.planar


# ------------------------------------------------------------------- rejected inputs
def test_branching_tree() -> None:
    parts = good_parts() + [link("l3"), joint("j3", "l1", "l3")]
    with pytest.raises(BranchingTreeError, match="l1"):
        chain_from_urdf(robot(*parts))


def test_branching_through_a_fixed_joint() -> None:
    """Two revolute joints leaving one rigid cluster (via a fixed link) also branch."""
    parts = good_parts() + [link("plate", 0.5), joint("plate_fixed", "l1", "plate", "fixed"),
                            link("l3"), link("tip3", None), joint("j3", "plate", "l3"),
                            joint("tip3_fixed", "l3", "tip3", "fixed")]
    with pytest.raises(BranchingTreeError):
        chain_from_urdf(robot(*parts))


@pytest.mark.parametrize("kind", ["prismatic", "floating", "planar"])
def test_unsupported_joint(kind: str) -> None:
    parts = good_parts()
    parts[5] = joint("j2", "l1", "l2", kind)
    with pytest.raises(UnsupportedJointError) as info:
        chain_from_urdf(robot(*parts))
    assert (info.value.joint, info.value.joint_type) == ("j2", kind)


def test_continuous_joint_accepted() -> None:
    parts = good_parts()
    parts[5] = joint("j2", "l1", "l2", "continuous")
    assert chain_from_urdf(robot(*parts)).n == 2


@pytest.mark.parametrize("mass", ["0", "0.0", "-1", "-0.001"])
def test_non_positive_mass(mass: str) -> None:
    parts = good_parts()
    parts[1] = link("l1", mass)  # type: ignore[arg-type]
    with pytest.raises(InvalidInertiaError) as info:
        chain_from_urdf(robot(*parts))
    assert info.value.link == "l1"
    # Pinocchio alone accepts the negative mass silently; our loaders do not
    if float(mass) < 0:
        pin.buildModelFromXML(robot(*parts))
        with pytest.raises(InvalidInertiaError):
            SMModel.from_urdf(robot(*parts))


def test_zero_mass_everywhere_on_a_moving_body() -> None:
    parts = good_parts()
    parts[1] = link("l1", None)  # no <inertial> at all
    with pytest.raises(InvalidInertiaError, match="no mass"):
        chain_from_urdf(robot(*parts))


@pytest.mark.parametrize(
    "inertia",
    [
        'ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0"',  # singular
        'ixx="0.01" ixy="0" ixz="0" iyy="-0.02" iyz="0" izz="0.02"',  # negative
        'ixx="0.01" ixy="0.05" ixz="0" iyy="0.02" iyz="0" izz="0.02"',  # indefinite
    ],
)
def test_inertia_not_positive_definite(inertia: str) -> None:
    parts = good_parts()
    parts[2] = link("l2", 1.0, inertia=inertia)
    with pytest.raises(InvalidInertiaError, match="positive definite"):
        chain_from_urdf(robot(*parts))


def test_triangle_inequality_violated() -> None:
    parts = good_parts()
    parts[2] = link("l2", 1.0, inertia='ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.04"')
    with pytest.raises(InvalidInertiaError, match="triangle"):
        chain_from_urdf(robot(*parts))


def test_missing_end_effector() -> None:
    parts = good_parts()[:3] + good_parts()[4:6]  # no tip link, no fixed joint
    with pytest.raises(EndEffectorError, match="missing"):
        chain_from_urdf(robot(*parts))
    with pytest.raises(EndEffectorError, match="nonexistent"):
        chain_from_urdf(robot(*good_parts()), ee="nonexistent")
    with pytest.raises(EndEffectorError):  # a link that is not on the last body
        chain_from_urdf(robot(*good_parts()), ee="l1")


def test_ambiguous_end_effector() -> None:
    parts = good_parts() + [link("camera", None),
                            joint("camera_fixed", "l2", "camera", "fixed", xyz="0 0.1 0")]
    with pytest.raises(EndEffectorError, match="ambiguous"):
        chain_from_urdf(robot(*parts))
    chain = chain_from_urdf(robot(*parts), ee="camera")
    np.testing.assert_array_equal(chain.ee_translation, [0, 0.1, 0])


def test_raw_ur5_is_ambiguous() -> None:
    """example-robot-data's UR5 has two massless leaves on its wrist (tool0 and ee_link)."""
    path = _ur5_path()
    with pytest.raises(EndEffectorError, match="ambiguous") as info:
        chain_from_urdf(path)
    assert "tool0" in str(info.value) and "ee_link" in str(info.value)
    chain = chain_from_urdf(path, ee="tool0")
    assert chain.n == 6 and chain.ee_name == "tool0"


@pytest.mark.parametrize(
    "text",
    [
        '<?xml version="1.0"?><robot name="r"><link name="a"></robot>',  # unclosed tag
        "<robot name='r'><link name='a'/><joint name='j' type='revolute'>",  # truncated
        "<notxml",
    ],
)
def test_malformed_xml(text: str) -> None:
    with pytest.raises(URDFParseError):
        chain_from_urdf(text)
    with pytest.raises(URDFParseError):
        DEMModel.from_urdf(text)


def test_truncated_file_is_malformed(tmp_path) -> None:
    """A committed URDF cut inside its last element: lxml's recover mode (yourdfpy's fallback)
    would return a chain whose end-effector offset is silently zero."""
    text = urdf_path("uarm_sm").read_text()
    start = text.index('<joint name="end_effector_fixed"')
    cut = text.index("<origin", start) + len("<origin xyz=")
    path = tmp_path / "truncated.urdf"
    path.write_text(text[:cut])
    with pytest.raises(URDFParseError):
        chain_from_urdf(path)
    with pytest.raises(URDFParseError):
        chain_from_urdf(text[:cut])
    assert np.abs(chain_from_urdf(text).ee_translation).max() > 0.2  # the intact file


def test_missing_file(tmp_path) -> None:
    with pytest.raises(URDFParseError, match="no such file"):
        chain_from_urdf(tmp_path / "nope.urdf")
    with pytest.raises(URDFParseError):
        SMModel.from_urdf(tmp_path / "nope.urdf")


def test_other_structural_errors() -> None:
    parts = good_parts() + [joint("j_twice", "base", "l2")]  # l2 gets a second parent
    with pytest.raises(KinematicLoopError, match="kinematic loop"):
        chain_from_urdf(robot(*parts))
    with pytest.raises(URDFParseError, match="unknown link"):
        chain_from_urdf(robot(*good_parts(), joint("j3", "l2", "ghost")))
    with pytest.raises(InvalidModelError, match="no revolute joint"):
        chain_from_urdf(robot(link("base", 1.0), link("tip", None),
                              joint("f", "base", "tip", "fixed")))


# ------------------------------------------------------------------ fixed-joint merging
def test_fixed_joint_merged_by_parallel_axis() -> None:
    """l2 (2 kg, CoM (0.1, 0, 0), I = diag(0.01, 0.02, 0.03)) carries a fixed payload placed at
    (0.3, 0, 0) rotated 90 deg about z: 1 kg, CoM (0, 0.1, 0) and I = diag(1, 2, 3) e-3 in its
    own frame. By hand, in l2's frame:
      payload CoM = (0.3, 0, 0) + Rz(90) (0, 0.1, 0) = (0.2, 0, 0),
      payload I   = Rz I Rz^T = diag(2, 1, 3) e-3,
      mass 3 kg, CoM = (2 x 0.1 + 1 x 0.2) / 3 = (0.4/3, 0, 0),
      offsets along x d = -1/30 (l2) and +1/15 (payload): m d^2 sum = 2/900 + 4/900 = 1/150,
      I = diag(0.012, 0.021 + 1/150, 0.033 + 1/150).
    The end-effector hangs off the payload, and the next revolute joint too."""
    parts = [
        link("base", 10.0, "0 0 0", 'ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"'),
        link("l1"),
        link("l2", 2.0, "0.1 0 0", 'ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"'),
        link("payload", 1.0, "0 0.1 0",
             'ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"'),
        link("l3"), link("tip", None),
        joint("j1", "base", "l1"), joint("j2", "l1", "l2"),
        joint("payload_fixed", "l2", "payload", "fixed", xyz="0.3 0 0", rpy=f"0 0 {np.pi / 2}"),
        joint("j3", "payload", "l3", xyz="0.5 0 0"),  # in the payload frame
        joint("tip_fixed", "l3", "tip", "fixed", xyz="0.25 0 0"),
    ]
    chain = chain_from_urdf(robot(*parts))
    assert [b.name for b in chain.bodies] == ["base", "l1", "l2", "l3"]
    merged = chain.bodies[2]
    assert merged.mass == pytest.approx(3.0, rel=1e-15)
    np.testing.assert_allclose(merged.com, [0.4 / 3, 0, 0], atol=1e-15)
    np.testing.assert_allclose(merged.inertia, np.diag([0.012, 0.021 + 1 / 150, 0.033 + 1 / 150]),
                               atol=1e-15)
    # j3 is placed in l2's frame through the fixed transform: (0.3, 0, 0) + Rz(90) (0.5, 0, 0)
    np.testing.assert_allclose(chain.joints[2].translation, [0.3, 0.5, 0], atol=1e-15)
    np.testing.assert_allclose(chain.joints[2].rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
                               atol=1e-15)
    # the model Pinocchio builds from the original URDF has the same dynamics
    ours = SMModel(chain)
    assert ours.planar  # all axes along z: planar root on both sides
    model = pin.buildModelFromXML(robot(*parts), pin.JointModelPlanar())
    q = pin.randomConfiguration(ours.model, -np.ones(ours.nq), np.ones(ours.nq))
    np.testing.assert_allclose(ours.mass_matrix(q),
                               pin.crba(model, model.createData(), q), atol=1e-13)


def test_massless_world_root_dropped() -> None:
    parts = [link("world", None), joint("world_fixed", "world", "base", "fixed")] + good_parts()
    chain = chain_from_urdf(robot(*parts))
    assert chain.bodies[0].name == "base"


# ------------------------------------------------------------------------ round trip
@pytest.mark.parametrize("make", [uarm_dem, spatial3_sm])
def test_write_read_round_trip(make) -> None:
    chain = make()
    text = chain_to_urdf(chain, comment="round trip")
    assert "<!-- round trip -->" in text
    back = chain_from_urdf(text)
    assert back.name == chain.name and back.ee_name == chain.ee_name
    # floats are written with repr(): exact, up to the fixed-frame transforms of yourdfpy
    for a, b in zip(back.bodies, chain.bodies, strict=True):
        assert (a.name, a.mass) == (b.name, b.mass)
        np.testing.assert_allclose(a.com, b.com, rtol=0, atol=1e-15)
        np.testing.assert_allclose(a.inertia, b.inertia, rtol=0, atol=1e-17)
    for a, b in zip(back.joints, chain.joints, strict=True):
        assert a.name == b.name
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-15)
        np.testing.assert_allclose(a.translation, b.translation, atol=1e-15)
        np.testing.assert_allclose(a.axis, b.axis, atol=1e-15)
    np.testing.assert_allclose(back.ee_translation, chain.ee_translation, atol=1e-15)
    # the text is a fixed point after one cycle (yourdfpy's 4x4 origins may move a value by
    # one ulp on the first write, e.g. 0.096 -> 0.09600000000000002)
    again = chain_to_urdf(chain_from_urdf(chain_to_urdf(back, comment="round trip")),
                          comment="round trip")
    assert again == chain_to_urdf(back, comment="round trip")


def test_written_urdf_loads_in_pinocchio() -> None:
    chain = spatial3_sm()
    model = pin.buildModelFromXML(chain_to_urdf(chain), pin.JointModelFreeFlyer())
    assert model.nq == 7 + 3 and model.nv == 6 + 3
    assert sum(model.inertias[i].mass for i in range(model.njoints)) == pytest.approx(
        chain.total_mass, rel=1e-15)
    # revolute (not continuous): plain angle coordinates as in the paper
    assert all(j.shortname().startswith("JointModelR") for j in list(model.joints)[2:])


def test_committed_files_parse() -> None:
    for name in ("uarm_dem", "uarm_sm", "spatial3_sm", "spatial3_dem", "ur5_sm", "ur5_dem"):
        chain = chain_from_urdf(urdf_path(name))
        assert chain.n >= 2


# ------------------------------------------------- issue 8: everyday mistakes, named
def test_duplicate_names_rejected() -> None:
    """Defect: duplicates were accepted, then Pinocchio refused the DEM."""
    with pytest.raises(DuplicateNameError, match="link 'l1'"):
        chain_from_urdf(robot(*good_parts(), link("l1")))
    parts = good_parts()
    parts[5] = joint("j1", "l1", "l2")  # second joint named j1
    with pytest.raises(DuplicateNameError, match="joint 'j1'"):
        chain_from_urdf(robot(*parts))


def test_directory_is_not_a_urdf(tmp_path) -> None:
    with pytest.raises(URDFParseError, match="is a directory"):
        chain_from_urdf(tmp_path)


def test_nan_origin_reported_as_origin() -> None:
    parts = good_parts()
    parts[5] = joint("j2", "l1", "l2", xyz="nan 0 0")
    with pytest.raises(InvalidModelError, match="joint 'j2'.*origin xyz"):
        chain_from_urdf(robot(*parts))
    parts[5] = joint("j2", "l1", "l2", rpy="0 nan 0")
    with pytest.raises(InvalidModelError, match="joint 'j2'.*origin rpy"):
        chain_from_urdf(robot(*parts))


def test_zero_axis_reported_as_zero() -> None:
    parts = good_parts()
    parts[5] = joint("j2", "l1", "l2", axis="0 0 0")
    with pytest.raises(InvalidModelError, match="joint 'j2'.*axis.*zero"):
        chain_from_urdf(robot(*parts))


def test_kinematic_loop_reported_as_loop() -> None:
    parts = [link("a"), link("b"), joint("ab", "a", "b"), joint("ba", "b", "a")]
    with pytest.raises(KinematicLoopError, match="loop"):
        chain_from_urdf(robot(*parts))


def test_dem_model_refuses_or_warns_on_sm_urdfs() -> None:
    from pin_dem.errors import ModelRoleError, PinDemWarning

    with pytest.raises(ModelRoleError, match="pin-dem dem"):
        DEMModel.from_urdf(urdf_path("uarm_sm"))
    with pytest.warns(PinDemWarning, match="marker"):
        DEMModel.from_urdf(robot(*good_parts()))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DEMModel.from_urdf(urdf_path("uarm_dem"))  # marked: no warning


# ------------------------------------------------------ issue 8: end-effector choice
def test_massive_end_effector_link_is_the_default() -> None:
    """SPART-style: the last link Link_EE has mass; its frame is the end-effector and its mass
    is merged into the last moving body."""
    parts = good_parts()[:3] + good_parts()[4:6] + [
        link("Link_EE", 0.5, "0.05 0 0"), joint("ee_fixed", "l2", "Link_EE", "fixed",
                                               xyz="0.2 0 0")]
    chain = chain_from_urdf(robot(*parts))
    assert chain.ee_name == "Link_EE"
    np.testing.assert_allclose(chain.ee_translation, [0.2, 0, 0])
    assert chain.bodies[-1].mass == pytest.approx(1.5)
    np.testing.assert_allclose(chain.bodies[-1].com, [(0.1 + 0.5 * 0.25) / 1.5, 0, 0])


def test_massless_leaf_preferred_over_massive_leaves() -> None:
    parts = good_parts() + [link("finger", 0.1, "0 0 0"),
                            joint("finger_fixed", "l2", "finger", "fixed", xyz="0 0.1 0")]
    assert chain_from_urdf(robot(*parts)).ee_name == "tip"
    assert chain_from_urdf(robot(*parts), ee="finger").ee_name == "finger"


def test_two_massive_leaves_are_ambiguous() -> None:
    parts = good_parts()[:3] + good_parts()[4:6] + [
        link("f1", 0.1, "0 0 0"), link("f2", 0.1, "0 0 0"),
        joint("f1_fixed", "l2", "f1", "fixed"), joint("f2_fixed", "l2", "f2", "fixed")]
    with pytest.raises(EndEffectorError, match="ambiguous.*'f1', 'f2'.*--ee"):
        chain_from_urdf(robot(*parts))


def test_frame_only_links_and_point_masses() -> None:
    """A zero-mass zero-inertia link in the middle (force-torque frame) merges silently; a
    point mass (mass, zero inertia) is accepted and merged by the parallel-axis theorem."""
    zero = 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'
    parts = good_parts() + [link("ft_frame", 0.0, "0 0 0", zero),
                            joint("ft_fixed", "l1", "ft_frame", "fixed", xyz="0.1 0 0"),
                            link("point", 0.2, "0 0 0", zero),
                            joint("point_fixed", "l1", "point", "fixed", xyz="0 0.1 0")]
    chain = chain_from_urdf(robot(*parts), ee="tip")
    l1 = chain.bodies[1]
    assert l1.mass == pytest.approx(1.2)
    com = (1.0 * np.array([0.1, 0, 0]) + 0.2 * np.array([0, 0.1, 0])) / 1.2
    np.testing.assert_allclose(l1.com, com, atol=1e-15)
    d_point = np.array([0, 0.1, 0]) - com
    d_link = np.array([0.1, 0, 0]) - com
    expected = np.diag([0.01, 0.02, 0.02]) + sum(
        m * (d @ d * np.eye(3) - np.outer(d, d)) for m, d in ((0.2, d_point), (1.0, d_link)))
    np.testing.assert_allclose(l1.inertia, expected, atol=1e-15)
