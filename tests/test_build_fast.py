"""The cheap setup build gives what the plain one gave, number for number.

References here are the plain computations the fast paths replaced: the uncertainty applied
through the validating constructors, Pinocchio models parsed afresh from the URDF text the
former writer gave (tests/test_urdf_write.reference_urdf), the spatial twin built from a
fresh parse, a scenario section rebuilt from all its keys, the sensor noise assembled block
by block, a hyperplane's L, T, J_c computed by the constraint itself."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pinocchio as pin
import pytest

from pin_dem.description import Body, Chain, Joint
from pin_dem.errors import InvalidInertiaError, InvalidModelError, ScenarioError
from pin_dem.sim.loop.compiled import auto_backend, c_compiler
from pin_dem.sim.loop.compiled.law import LawConstants, _constraint_fields
from pin_dem.sim.setup.build import build, make_constraint, resolve_urdf
from pin_dem.sim.setup.scenario import SensorConfig, UncertaintyConfig, load_scenario
from pin_dem.sim.setup.sensors import noise_sequence
from pin_dem.sim.setup.validate import build_section, merged
from tests.test_urdf_write import reference_urdf

SCENARIOS = ("paper_disturbed", "spatial_plane", "ur5_press")


def _draw(nb: int, rng: np.random.Generator) -> UncertaintyConfig:
    def f() -> tuple[float, ...]:
        return tuple(rng.uniform(0.3, 2.0, nb).tolist())

    return UncertaintyConfig(mass=rng.uniform(0.5, 1.5), inertia=rng.uniform(0.5, 1.5),
                             length=rng.uniform(0.5, 1.5), com=rng.uniform(0.5, 1.5),
                             link_mass=f(), link_inertia=f(), link_length=f(), link_com=f())


def reference_perturb(dem: Chain, d: UncertaintyConfig) -> Chain:
    """The former perturb_dem: every body, joint and the chain through their constructors."""
    if d.nominal:
        return dem
    nb = len(dem.bodies)

    def per(name: str, overall: float) -> np.ndarray:
        f = getattr(d, f"link_{name}")
        return np.full(nb, overall) if not f else overall * np.asarray(f, dtype=float)

    m, i, le, c = (per("mass", d.mass), per("inertia", d.inertia), per("length", d.length),
                   per("com", d.com))
    bodies = tuple(Body(b.name, b.mass * m[k], np.asarray(b.com) * c[k],
                        np.asarray(b.inertia) * i[k]) for k, b in enumerate(dem.bodies))
    joints = tuple(Joint(j.name, j.rotation, np.asarray(j.translation) * le[k], j.axis)
                   for k, j in enumerate(dem.joints))
    return Chain(f"{dem.name}_perturbed", bodies, joints, dem.ee_name, dem.ee_rotation,
                 np.asarray(dem.ee_translation) * le[-1])


def _same_chain(a: Chain, b: Chain) -> None:
    assert (a.name, a.ee_name) == (b.name, b.ee_name)
    for x, y in zip(a.bodies, b.bodies, strict=True):
        assert x.name == y.name and x.mass == y.mass and type(x.mass) is float
        assert np.array_equal(x.com, y.com) and np.array_equal(x.inertia, y.inertia)
        assert not (x.com.flags.writeable or x.inertia.flags.writeable)
    for x, y in zip(a.joints, b.joints, strict=True):
        assert x.name == y.name
        for f in ("rotation", "translation", "axis"):
            assert np.array_equal(getattr(x, f), getattr(y, f))
            assert not getattr(x, f).flags.writeable
    assert np.array_equal(a.ee_rotation, b.ee_rotation)
    assert np.array_equal(a.ee_translation, b.ee_translation)


def _same_model(a: pin.Model, b: pin.Model) -> None:
    """Every number and name Pinocchio keeps of a chain, bit for bit."""
    assert str(a) == str(b) and a.name == b.name and a.nbodies == b.nbodies
    for i in range(b.njoints):
        assert np.array_equal(a.jointPlacements[i].homogeneous, b.jointPlacements[i].homogeneous)
        ya, yb = a.inertias[i], b.inertias[i]
        assert ya.mass == yb.mass and np.array_equal(ya.lever, yb.lever)
        assert np.array_equal(ya.inertia, yb.inertia)
    assert [f.name for f in a.frames] == [f.name for f in b.frames]
    for fa, fb in zip(a.frames, b.frames, strict=True):
        assert (fa.parentJoint, fa.parentFrame, fa.type) == (fb.parentJoint, fb.parentFrame,
                                                              fb.type)
        assert np.array_equal(fa.placement.homogeneous, fb.placement.homogeneous)
        assert np.array_equal(fa.inertia.toDynamicParameters(),
                              fb.inertia.toDynamicParameters())
    for f in ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "velocityLimit",
              "rotorInertia", "armature", "damping", "friction"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert np.array_equal(a.gravity.vector, b.gravity.vector)


def _fresh_twin(urdf: str) -> pin.Model:
    """The spatial DEM's revolute twin built on a fresh parse of ``urdf`` (no cached model)."""
    from pin_dem.dem import _twin

    return _twin(pin.buildModelFromXML(urdf))


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_perturbed_chain_and_the_models_of_a_setup_are_the_plainly_built_ones(name):
    base = load_scenario(name)
    rng = np.random.default_rng(11)
    nb = len(build(base).nominal_chain.bodies)
    for k in range(3):
        sc = base if k == 0 else base.replace(uncertainty=dataclasses.asdict(_draw(nb, rng)))
        s = build(sc)
        _same_chain(s.plant_chain, reference_perturb(s.nominal_chain, sc.uncertainty))
        file_text = resolve_urdf(sc.robot.dem).read_text()
        for dem, text in ((s.nominal, file_text), (s.plant_dem, reference_urdf(s.plant_chain))):
            assert dem.urdf == text
            root = pin.JointModelRZ() if dem.planar else pin.JointModelSphericalZYX()
            plain = pin.buildModelFromXML(text, root)
            plain.gravity.linear[:] = 0.0
            _same_model(dem.model, plain)
            twin = plain if dem.planar else _fresh_twin(text)
            _same_model(dem._vmodel, twin)
            pdata, tdata = plain.createData(), twin.createData()
            ee = twin.getFrameId(dem.chain.ee_name)
            for _ in range(2):  # the dynamics the controller and the plant use, exactly
                q, v = rng.uniform(-1, 1, dem.nq), rng.uniform(-1, 1, dem.nv)
                assert np.array_equal(np.triu(dem.mass_matrix(q)),
                                      np.triu(pin.crba(plain, pdata, q)))
                assert np.array_equal(dem.inverse_dynamics(q, v, v),
                                      pin.rnea(plain, pdata, q, v, v))
                assert np.array_equal(dem.coriolis_matrix(q, v),
                                      pin.computeCoriolisMatrix(twin, tdata, q, v))
                for m, d in ((dem._vmodel, dem._vdata), (twin, tdata)):
                    pin.computeJointJacobians(m, d, q)
                J = pin.getFrameJacobian(twin, tdata, ee, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                assert np.array_equal(J, pin.getFrameJacobian(
                    dem._vmodel, dem._vdata, dem._vee, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))


def test_every_setup_owns_its_models():
    """Models are copies of the parsed ones: a change to one setup's model reaches no other."""
    sc = load_scenario("paper_disturbed")
    a, b = build(sc), build(sc)
    assert a.nominal.model is not b.nominal.model
    a.nominal.model.inertias[1] = pin.Inertia.Zero()
    a.plant_dem.model.jointPlacements[2] = pin.SE3.Identity()
    c = build(sc)
    for s in (b, c):
        assert s.nominal.model.inertias[1].mass > 0.0
        assert s.plant_dem.model.jointPlacements[2].translation[0] > 0.0
    spatial = load_scenario("spatial_plane")  # the revolute twin of a spatial DEM too
    a = build(spatial)
    mass = a.nominal._vmodel.inertias[4].mass
    a.nominal._vmodel.inertias[4] = pin.Inertia.Zero()
    assert build(spatial).nominal._vmodel.inertias[4].mass == mass > 0.0


def test_perturbed_numbers_are_still_checked():
    dem = build(load_scenario("paper_disturbed")).nominal_chain
    with pytest.raises(InvalidInertiaError, match="mass must be positive"):
        dem.bodies[0].scaled(-1.0, 1.0, 1.0)
    with pytest.raises(InvalidInertiaError, match="not positive definite"):
        dem.bodies[0].scaled(1.0, 1.0, -1.0)
    with pytest.raises(InvalidModelError, match="com: contains non-finite"):
        dem.bodies[0].scaled(1.0, np.nan, 1.0)
    bad = dataclasses.replace(dem.bodies[1], name="other")
    renamed = dem.with_parts("x", (dem.bodies[0], bad, dem.bodies[2]), dem.joints, np.zeros(3))
    assert renamed.name == "x"  # not this chain's names: the constructor's full check ran
    with pytest.raises(Exception, match="duplicate link names"):
        dem.with_parts("x", (dem.bodies[0], dem.bodies[0], dem.bodies[2]), dem.joints,
                       np.zeros(3))


UPDATES = (
    {"controller": {"k0": 41.0}},
    {"uncertainty": {"link_mass": (1.1, 0.9, 1.0), "mass": 1}, "seed": 4},
    {"initial": {"q": [0.1, 0.2, 0.3]}, "reference": {"distance": (0.01,)}},
    {"plant": {"mujoco": {"friction": 1.5}}, "sensor": {"noise_q": 1e-4}},
    {"controller": {"contact": {"k_i": 2}, "kind": "contact"}},
)
BAD = (
    ({"controller": {"k00": 1.0}}, "controller.k00"),
    ({"controller": {"k0": "x"}}, "controller.k0"),
    ({"sensor": {"noise_q": float("nan")}}, "sensor.noise_q"),
    ({"tolerances": {"max_force_error": 1.0}}, "tolerances.max_force_error"),
    ({"sensor": {"delay_periods": -1}}, "sensor.delay_periods"),
    ({"plant": {"mujoco": 3}}, "plant.mujoco"),
    ({"controller": {"k0": "x", "p": "y"}}, "controller.p"),  # field order: p first
)


def _rebuilt(sc, **sections):
    """Scenario.replace as it was: each section rebuilt from all its keys."""
    out = {}
    for key, value in sections.items():
        cur = getattr(sc, key)
        out[key] = build_section(type(cur), merged(dataclasses.asdict(cur), value), key) \
            if isinstance(value, dict) else value
    return dataclasses.replace(sc, **out)


def test_replace_equals_rebuilding_every_key_and_raises_the_same_errors():
    sc = load_scenario("paper_disturbed")
    for upd in UPDATES:
        assert sc.replace(**upd) == _rebuilt(sc, **upd)
    for upd, key in BAD:
        with pytest.raises(ScenarioError) as fast:
            sc.replace(**upd)
        with pytest.raises(ScenarioError) as plain:
            _rebuilt(sc, **upd)
        assert str(fast.value) == str(plain.value) and key in str(fast.value)


@pytest.mark.parametrize("name", ("paper_disturbed", "ur5_press", "contact_sm",
                                  "kinova_press_mujoco", "campaign_contact_wide"))
def test_built_sections_are_what_coercion_gives_back(name):
    """What makes the fast replace equal to the rebuild: every section of a loaded scenario
    (those from the file and the defaults) holds exactly the values, and their types, that
    rebuilding it from its keys gives."""

    def walk(obj, key):
        d = dataclasses.asdict(obj)
        assert repr(dataclasses.asdict(build_section(type(obj), d, key))) == repr(d), key
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                walk(v, f"{key}.{f.name}" if key else f.name)

    sc = load_scenario(name)
    walk(sc, "")
    for upd in UPDATES:
        assert repr(sc.replace(**upd).to_dict()) == repr(_rebuilt(sc, **upd).to_dict())


def _reference_noise(cfg, nq, n, m, samples, seed):
    blocks = [(0, nq, cfg.noise_q), (nq, n, cfg.noise_qdot), (nq + n, m, cfg.noise_lambda)]
    active = [(o, k, s) for o, k, s in blocks if s]
    W = np.zeros((samples, nq + n + m))
    if active:
        Z = np.random.default_rng(seed).standard_normal((samples, sum(k for _, k, _ in active)))
        c = 0
        for o, k, s in active:
            W[:, o:o + k] = s * Z[:, c:c + k]
            c += k
    return W


@pytest.mark.parametrize("sig", [(0, 0, 0), (1e-3, 0, 0), (0, 2e-2, 0), (0, 0, 0.3),
                                 (1e-3, 0, 0.3), (1e-5, 7e-4, 1.3e-4)])
def test_noise_is_the_block_by_block_draw(sig):
    cfg = SensorConfig(noise_q=sig[0], noise_qdot=sig[1], noise_lambda=sig[2])
    got = noise_sequence(cfg, 3, 2, 1, 97, seed=5)
    assert got.shape == (97, 6) and got.flags.c_contiguous
    assert np.array_equal(got, _reference_noise(cfg, 3, 2, 1, 97, 5))


def test_hyperplane_constants_shared_only_where_they_are_the_same():
    sc = load_scenario("paper_disturbed")
    for pos, normal in (((0.1, 0.2), None), ((0.3, -0.1), None), ((0.3, -0.1), (1.0, -2.0))):
        s = sc if normal is None else sc.replace(constraint={"normal": normal})
        con = make_constraint(s, np.array(pos))
        got = _constraint_fields(con, con.r)
        assert np.array_equal(got["L"], con.L(np.zeros(con.r), np.zeros(con.n)))
        assert np.array_equal(got["Jc"], con.J_c(np.zeros(con.n)))
        assert np.array_equal(got["T"], con.T) and np.array_equal(got["point"], con.point)
        assert np.array_equal(got["normal"], con.normal)
    spatial = build(load_scenario("spatial_plane"))
    K = LawConstants.from_setup(spatial)
    assert np.array_equal(K.Jc, spatial.constraint.J_c(np.zeros(spatial.constraint.n)))


def test_the_compiler_lookup_follows_cc_and_path(monkeypatch, tmp_path):
    monkeypatch.delenv("CC", raising=False)
    found = c_compiler()
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert c_compiler() is None
    setup = build(load_scenario("paper_disturbed"))
    assert auto_backend(setup)[0] == "compiled"  # CasADi's VM without a compiler
    monkeypatch.delenv("CC")
    assert c_compiler() == found
    if found:
        monkeypatch.setenv("PATH", str(tmp_path))  # no gcc nor cc on this PATH
        assert c_compiler() is None


def test_a_robot_file_is_found_again_where_it_is_and_read_again_when_it_changes(
        tmp_path, monkeypatch):
    src = resolve_urdf("uarm_dem").read_text()
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "arm.urdf").write_text(src)
    sc = load_scenario("paper_disturbed").replace(robot={"dem": "arm.urdf"})
    monkeypatch.chdir(tmp_path / "a")
    assert resolve_urdf("arm.urdf").resolve() == (tmp_path / "a" / "arm.urdf").resolve()
    mass = build(sc).nominal_chain.bodies[0].mass
    (tmp_path / "a" / "arm.urdf").write_text(src.replace(f'"{mass!r}"', '"1.25"', 1))
    assert build(sc).nominal_chain.bodies[0].mass == 1.25  # the same file, rewritten
    monkeypatch.chdir(tmp_path / "b")
    assert resolve_urdf("arm.urdf").resolve() == (tmp_path / "b" / "arm.urdf").resolve()
    assert build(sc).nominal_chain.bodies[0].mass == mass
    os.remove(tmp_path / "b" / "arm.urdf")
    with pytest.raises(ScenarioError, match="robot.dem"):
        build(sc)
    # a shipped robot's name, then a file of that name in the working folder: the file
    named = load_scenario("paper_disturbed").replace(robot={"dem": "uarm_dem"})
    assert build(named).nominal_chain.bodies[0].mass == mass
    (tmp_path / "b" / "uarm_dem").write_text(src.replace(f'"{mass!r}"', '"1.5"', 1))
    assert build(named).nominal_chain.bodies[0].mass == 1.5


def test_parsed_models_are_kept_by_text_and_root():
    """A root joint with an axis is told apart by its axis, not by its name."""
    from pin_dem.rigid import build_pinocchio_model

    text = resolve_urdf("uarm_dem").read_text()
    axes = []
    for axis in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):
        m = build_pinocchio_model(text, pin.JointModelRevoluteUnaligned(*axis))
        axes.append(np.asarray(m.joints[1].extract().axis))
    assert np.array_equal(axes[0], [1.0, 0.0, 0.0]) and np.array_equal(axes[1], [0.0, 1.0, 0.0])
    a, b = build_pinocchio_model(text, pin.JointModelRZ()), build_pinocchio_model(
        text, pin.JointModelFreeFlyer())
    assert (a.nq, b.nq) == (3, 9)
