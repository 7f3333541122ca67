"""The per-process memos of a setup's build and of its compiled loop's key give what a build
from empty memos gives, number for number, and no setup's objects reach another's.

References: a build with every memo emptied (the plain computation), the models parsed afresh
(tests/test_build_fast), the period key hashed from ``repr`` of its parts and the model keys
of :func:`pin_dem.casadi_terms.model_key`."""

from __future__ import annotations

import hashlib

import numpy as np
import pinocchio as pin
import pytest

import pin_dem.control.controller as controller_mod
import pin_dem.sim.loop.compiled.cache as cache_mod
import pin_dem.sim.loop.compiled.numbers as numbers_mod
import pin_dem.sim.setup.model_part as part_mod
from pin_dem.casadi_terms import model_key, rotation_entries
from pin_dem.sim.loop.compiled.numbers import fixed_numbers, law_constants, period_numbers
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario
from tests.test_build_fast import _same_model

SCENARIOS = ("paper_disturbed", "spatial_plane", "ur5_press")


def _empty_memos() -> None:
    for memo in (part_mod._PARTS, part_mod._SEEN, controller_mod._CONSTANTS, cache_mod._PARTS,
                 cache_mod._MODEL_KEYS, numbers_mod._ROTATIONS):
        memo.clear()


def _fresh(sc):
    """The setup of ``sc`` built from empty memos."""
    _empty_memos()
    return build(sc)


def _kept(sc):
    """A setup of ``sc`` from its kept model part (built twice: kept the second time)."""
    build(sc)
    return build(sc)


def _same_setup(a, b) -> None:
    """Every number of two setups' models, constraints, plant, controller and reference."""
    for x, y in ((a.nominal, b.nominal), (a.plant_dem, b.plant_dem)):
        assert x.model is not y.model and x.data is not y.data
        assert x._vmodel is not y._vmodel and x._vdata is not y._vdata
        assert (x._vmodel is x.model) == (y._vmodel is y.model)
        _same_model(x.model, y.model)
        _same_model(x._vmodel, y._vmodel)
        assert x.urdf == y.urdf and np.array_equal(x.orientation_ref, y.orientation_ref)
    assert a.plant is not b.plant and a.plant.data is not b.plant.data
    assert a.plant.model is a.plant_dem.model if a.scenario.plant_kind == "dem" else True
    assert np.array_equal(a.plant.q, b.plant.q) and np.array_equal(a.plant.v, b.plant.v)
    for ca, cb in ((a.constraint, b.constraint), (a.plant.constraint, b.plant.constraint)):
        assert type(ca) is type(cb) and ca.x1_index == cb.x1_index
        z = np.zeros(ca.n)
        assert np.array_equal(ca.phi(z), cb.phi(z)) and np.array_equal(ca.J_c(z), cb.J_c(z))
    ka, kb = a.controller, b.controller
    assert ka is not kb
    for f in ("_T", "_k0T", "_L_const", "_Jc_const", "_k0", "_Theta0"):
        if hasattr(ka, f):
            assert np.array_equal(getattr(ka, f), getattr(kb, f)), f
    for f in ("x1_start", "x1_end"):
        assert np.array_equal(getattr(a.reference, f), getattr(b.reference, f))
    for t in (0.0, 0.3, 1.7, 10.0):
        for u, w in zip(a.reference.sample(t), b.reference.sample(t), strict=True):
            assert np.array_equal(u, w)
    if a.scenario.plant_kind != "mujoco":
        assert np.array_equal(period_numbers(a), period_numbers(b))


@pytest.mark.parametrize("name", SCENARIOS)
def test_a_memo_hit_is_the_build_from_empty_memos(name):
    sc = load_scenario(name)
    first = _fresh(sc)  # seen once: built for this setup alone, not kept
    assert not part_mod._PARTS and first.part is not None
    assert first.nominal is first.part.nominal  # its own models, no copy
    miss = build(sc)  # seen twice: kept, the setup gets copies
    assert len(part_mod._PARTS) == 1 and miss.nominal is not miss.part.nominal
    gain = sc.replace(controller={"k0": sc.controller.k0 * 1.1})
    hit = build(gain)
    assert len(part_mod._PARTS) == 1  # the gain is not a model key: the same entry
    assert hit.plant_chain is miss.plant_chain and hit.constraint is miss.constraint
    assert hit.part is miss.part and hit.nominal is not miss.nominal
    _same_setup(first, miss)
    _same_setup(miss, build(sc))
    _same_setup(hit, _fresh(gain))


def test_a_setup_changed_after_its_build_reaches_no_other():
    sc = load_scenario("paper_disturbed")
    ref = _fresh(sc)  # the first sight: its own models
    a = build(sc)  # the second: copies of the kept part's
    own = _fresh(sc)
    _same_setup(own, ref)
    for s in (own, a):  # the templates' own Data written too (first sight)
        s.plant.model.inertias[2] = pin.Inertia.Zero()
        s.nominal.model.jointPlacements[1] = pin.SE3.Identity()
    build(sc)  # kept now (second sight after emptying)
    a.plant.reset(a.plant.q + 0.1, a.plant.v + 0.2)
    a.plant.model.inertias[1] = pin.Inertia.Zero()
    a.nominal.model.jointPlacements[2] = pin.SE3.Identity()
    a.nominal.mass_matrix(a.nominal.neutral())  # the Data scratch written
    a.plant_dem.task_jacobian(a.plant_dem.neutral())
    for arr in (a.controller._Theta0, a.controller._k0):
        arr[...] = 3.0
    with pytest.raises(ValueError, match="read-only"):
        a.controller._L_const[...] = 1.0  # shared by the setups of this constraint
    with pytest.raises(ValueError, match="read-only"):
        a.controller._T[...] = 1.0
    _same_setup(build(sc), ref)


def test_model_sections_miss_the_memo():
    sc = load_scenario("paper_disturbed")
    base = _kept(sc)
    heavier = build(sc.replace(uncertainty={"mass": 0.9}))
    assert heavier.plant_chain is not base.plant_chain
    assert [b.mass for b in heavier.plant_chain.bodies] != \
        [b.mass for b in base.plant_chain.bodies]
    _same_setup(heavier, _fresh(sc.replace(uncertainty={"mass": 0.9})))
    base = _kept(sc)  # the memos hold the base scenario's entry again
    moved = build(sc.replace(initial={"q": [0.1, 0.9, -0.7]}))
    assert not np.array_equal(moved.plant.q, base.plant.q)
    assert not np.array_equal(moved.constraint.point, base.constraint.point)
    _same_setup(moved, _fresh(sc.replace(initial={"q": [0.1, 0.9, -0.7]})))
    tilted = sc.replace(constraint={"normal": [-1.0, -2.0]})
    base = _kept(sc)
    longer = sc.replace(reference={"distance": [2.0 * sc.reference.distance[0]]})
    far = build(longer)  # the same model part, another reference
    assert far.reference is not base.reference and build(sc).reference is base.reference
    assert not np.array_equal(far.reference.x1_end, base.reference.x1_end)
    _same_setup(far, _fresh(longer))
    base = _kept(sc)
    other = build(tilted)  # after the base scenario's constraint, without emptying the memos
    assert not np.array_equal(other.constraint.normal, base.constraint.normal)
    assert not np.array_equal(other.controller._L_const, base.controller._L_const)
    _same_setup(other, _fresh(tilted))


def test_a_python_run_after_a_compiled_one_starts_where_a_fresh_build_does():
    sc = load_scenario("paper_disturbed").replace(sim={"duration": 0.3})
    compiled = simulate(sc, backend="compiled")
    assert compiled.backend == "compiled"
    after = simulate(sc, backend="python")
    _empty_memos()
    alone = simulate(sc, backend="python")
    assert after.status == alone.status == "ok"
    for k in alone.log.data:
        assert np.array_equal(after.log.data[k], alone.log.data[k]), k
    # the compiled run on a setup from the memo: the same logs as one from empty memos
    again = simulate(sc, backend="compiled")
    _empty_memos()
    first = simulate(sc, backend="compiled")
    for k in first.log.data:
        assert np.array_equal(again.log.data[k], first.log.data[k]), k


@pytest.mark.parametrize("name", ("paper_disturbed", "spatial_plane"))
def test_the_period_key_from_its_memos_is_the_plain_hash(name, monkeypatch):
    sc = load_scenario(name)
    if name == "spatial_plane":  # its contact controller compiles with the CoM translation
        sc = sc.replace(plant={"com_translation": True})
    s = build(sc)
    K = law_constants(s)
    key = cache_mod.period_key(s, numbers=period_numbers(s, K), constants=K)
    _empty_memos()
    assert cache_mod.period_key(s) == key == cache_mod.period_key(s)
    other = sc.replace(controller={"k0": 2.0 * sc.controller.k0},
                       sim={"substeps": sc.sim.substeps + 1})
    assert cache_mod.period_key(build(other)) != key  # another graph: another key
    with monkeypatch.context() as m:  # the plain computation: repr hashed, keys afresh
        m.setattr(cache_mod, "_parts_hash", lambda p: hashlib.sha256(repr(p).encode()))
        m.setattr(cache_mod, "_model_key", lambda r, model, f: model_key(model, f))
        assert cache_mod.period_key(s) == key
    for model, frame in ((s.plant.model, s.plant.ee), (s.nominal._vmodel, s.nominal._vee)):
        assert cache_mod._model_key(s.nominal if model is s.nominal._vmodel else s.plant.rigid,
                                    model, frame) == model_key(model, frame)
    rigid = s.plant.rigid  # another frame of the same model: its own key
    for frame in (s.plant.ee, 1, s.plant.ee):
        assert cache_mod._model_key(rigid, rigid.model, frame) == model_key(rigid.model, frame)
    assert model_key(rigid.model, 1) != model_key(rigid.model, s.plant.ee)
    # the parts' sha256 kept: a copy handed out, fed the same bytes as a fresh one
    parts = ("a", 1, (2, 3))
    h = cache_mod._parts_hash(parts)
    h.update(b"x")
    assert cache_mod._parts_hash(parts).hexdigest() == hashlib.sha256(repr(parts).encode()
                                                                      ).hexdigest()
    assert cache_mod._parts_hash(([1],)).hexdigest() == hashlib.sha256(b"([1],)").hexdigest()
    # the fixed entries: the rotations of both models by the plain loop, and every zero
    fixed, nums = fixed_numbers(s)
    plain = nums == 0.0
    o = 0
    for model in (s.plant.model, s.nominal._vmodel):
        plain[o + rotation_entries(model.njoints - 1)] = True
        o += 22 * (model.njoints - 1) + 12
    assert np.array_equal(fixed, plain)
    # a model with gravity is still refused, though its key is kept
    s.plant.model.gravity.linear[:] = [0.0, 0.0, -9.81]
    with pytest.raises(Exception, match="zero gravity"):
        cache_mod._model_key(s.plant.rigid, s.plant.model, s.plant.ee)


def test_a_folder_of_the_robot_name_is_not_the_robot(tmp_path, monkeypatch):
    from pin_dem.sim.setup.model_part import _shipped_path, resolve_urdf

    monkeypatch.chdir(tmp_path)
    (tmp_path / "uarm_dem").mkdir()  # not a file: the shipped URDF of that name
    assert resolve_urdf("uarm_dem") == _shipped_path("uarm_dem")
    (tmp_path / "gone.urdf").mkdir()
    with pytest.raises(Exception, match="no URDF named 'gone.urdf'"):
        resolve_urdf("gone.urdf")


@pytest.mark.parametrize("name", ("paper_disturbed", "spatial_plane"))
def test_a_pristine_setups_numbers_are_its_own(name):
    """theta of a just-built setup from its model part's templates is theta from its own
    models; a setup changed after its build is read from its own models."""
    sc = load_scenario(name).replace(plant={"com_translation": True})
    for k in range(2):  # a miss of the part's numbers, then a hit
        s = build(sc.replace(controller={"k0": 50.0 + k}))
        assert np.array_equal(period_numbers(s, pristine=True), period_numbers(s))
    assert s.part is not None and len(s.part.numbers) == 2
    s.plant.model.inertias[2] = pin.Inertia.Random()  # changed: not pristine any more
    s.nominal._vmodel.jointPlacements[1] = pin.SE3.Random()
    own = period_numbers(s)
    assert not np.array_equal(own, period_numbers(s, pristine=True))
    from pin_dem.casadi_terms import model_params

    n = model_params(s.plant.model, s.plant.ee).size
    assert np.array_equal(own[:n], model_params(s.plant.model, s.plant.ee))


def test_simulate_takes_a_given_setup_as_it_is():
    """A setup changed after its build and passed to simulate runs its own numbers (only a
    setup simulate built itself is pristine)."""
    sc = load_scenario("paper_disturbed").replace(sim={"duration": 0.2})
    first = simulate(sc, backend="compiled")
    heavier = simulate(_heavier_setup(sc), backend="compiled")
    python = simulate(_heavier_setup(sc), backend="python")
    assert not np.array_equal(heavier.log.data["q"], first.log.data["q"])
    assert np.abs(heavier.log.data["q"] - python.log.data["q"]).max() < 1e-9


def _heavier_setup(sc):
    s = build(sc)
    Y = s.plant.model.inertias[2]
    s.plant.model.inertias[2] = pin.Inertia(2.0 * Y.mass, Y.lever, Y.inertia)
    return s


def test_a_zero_of_the_other_sign_misses_the_memos() -> None:
    """Sections equal but for the sign of a zero (equal as dataclasses) are other keys: a
    kept part or reference is never handed to the other sign."""
    base = load_scenario("paper_disturbed").replace(sim={"duration": 0.2})
    pos = base.replace(initial={"v": (0.0, 0.0, 0.0)}, reference={"distance": (0.0,)})
    neg = base.replace(initial={"v": (0.0, -0.0, 0.0)}, reference={"distance": (-0.0,)})
    assert pos.initial == neg.initial and pos.reference == neg.reference  # what == sees
    _kept(pos)
    a, b = _kept(pos), build(neg)
    assert not np.signbit(a.plant.v[1]) and np.signbit(b.plant.v[1])
    assert a.reference is not b.reference
    _same_setup(b, _fresh(neg))
