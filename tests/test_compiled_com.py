"""The compiled DEM plant with the centre-of-mass translation (``[plant] com_translation``,
sim.loop.compiled.com_period) against the Python loop: ``simulate(reference=True)`` (the whole
KKT system assembled and solved by numpy) and the fast loop (Pinocchio's damped KKT), to
1e-10 on every logged quantity, planar and spatial, one-sided and bilateral, with drawn
numbers on one compiled function; and against the compiled SM plant it stands for.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

casadi = pytest.importorskip("casadi", reason="the [fast] extra (casadi) is not installed")
if shutil.which("g++") is None:
    pytest.skip("no g++ to build the CasADi term generator", allow_module_level=True)

from compiled_helpers import max_log_difference  # noqa: E402

from pin_dem.sim.loop.compiled.cache import parametric_period, period_key  # noqa: E402
from pin_dem.sim.loop.compiled.loop import CompiledLoop  # noqa: E402
from pin_dem.sim.loop.compiled.period import unsupported  # noqa: E402
from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.setup.build import build  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.slow
TOL = 1e-10
COM = {"com_translation": True}


@pytest.mark.parametrize("name,changes", [
    ("paper_pressing", {}),
    ("paper_force", {"contact": {"unilateral": False}}),
    ("paper_force", {}),  # one-sided: pulls within milliseconds, contact_lost
    ("spatial_plane", {"controller": {"kind": "adaptive_hinf", "variant": "coupled"},
                       "contact": {"unilateral": False}})])
def test_com_translation_matches_both_python_twins(name, changes):
    sc = load_scenario(name).replace(plant=COM, sim={"duration": 1.2}, **changes)
    setup = build(sc)
    assert unsupported(setup) is None and setup.plant.ncom == setup.constraint.n
    res = CompiledLoop.build(setup).run()
    for twin in (simulate(sc, reference=True), simulate(sc, backend="python")):
        assert (res.status, res.log.count, res.reason) == (twin.status, twin.log.count,
                                                           twin.reason)
        key, diff = max_log_difference(res, twin)
        assert diff < TOL, (key, diff)
    if res.status != "contact_lost":
        # the CoM really moved (the comparison could fail): millimetres under the contact
        c = res.log.trimmed()["q"][:, setup.plant.rigid.nq:]
        assert np.abs(c).max() > 1e-4


def test_one_function_serves_drawn_masses_and_equals_the_sm_plant():
    """Three draws of masses and lengths (and so of the SM's total mass m, an input) on one
    period object, each equal to its own twin; the pinned plant is another structure. The
    compiled CoM-translation DEM and the compiled SM agree on the motion (the barycentric
    split: measured 9e-12 rad, 6e-11 in lambda over 1 s), the pinned DEM does not (8e-3 rad:
    the CoM's translation under the contact force)."""
    base = load_scenario("paper_pressing").replace(plant=COM, sim={"duration": 1.0})
    rng = np.random.default_rng(4)
    first = None
    masses = []
    for _ in range(3):
        sc = base.replace(uncertainty={k: tuple(float(a) for a in rng.uniform(0.8, 1.2, 3))
                                       for k in ("link_mass", "link_length")})
        setup = build(sc)
        par = parametric_period(setup)
        first = par if first is None else first
        assert par is first
        masses.append(setup.plant.com_mass)
        res, ref = CompiledLoop.build(setup).run(), simulate(sc, reference=True)
        assert (res.status, res.log.count) == (ref.status, ref.log.count)
        assert max_log_difference(res, ref)[1] < TOL
    assert len(set(masses)) == 3
    assert period_key(build(base.replace(plant={"com_translation": False}))) != first.key
    sm = CompiledLoop.build(build(base.replace(plant={"kind": "sm", "com_translation": False},
                                               sim={"duration": 1.0}))).run()
    com = CompiledLoop.build(build(base)).run()
    ls, lc = sm.log.trimmed(), com.log.trimmed()
    assert ls["q_dem"].shape == lc["q_dem"].shape
    np.testing.assert_allclose(ls["q_dem"], lc["q_dem"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ls["lam"], lc["lam"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ls["p"], lc["p"], rtol=0, atol=1e-9)
    pinned = CompiledLoop.build(build(base.replace(plant={"com_translation": False}))).run()
    assert np.abs(pinned.log.trimmed()["q_dem"] - ls["q_dem"]).max() > 1e-3


@pytest.mark.parametrize("name", ["paper_pressing", "contact_sm_short"])
def test_contact_controller_with_the_com_translation_matches_python(name):
    """The contact controller on the DEM plant with the CoM translation (its law in the
    period's controller slot, sim.loop.compiled.contact) against ``simulate(backend=
    "python")``: the same samples and verdict, every logged quantity within 1e-9 of its own
    size (1e-14 absolute at rounding level); the CoM moved and the network adapted."""
    sc = load_scenario(name).replace(plant={"kind": "dem", **COM},
                                     controller={"kind": "contact"}, sim={"duration": 1.5})
    setup = build(sc)
    assert unsupported(setup) is None
    py = simulate(sc, backend="python")
    res = CompiledLoop.build(setup).run()
    assert (res.status, res.log.count, res.reason) == (py.status, py.log.count, py.reason)
    got, want = res.log.trimmed(), py.log.trimmed()
    assert set(got) == set(want)
    for key, arr in want.items():
        scale = max(float(np.abs(arr).max()), 1e-5)
        assert float(np.abs(got[key] - arr).max()) <= 1e-9 * scale, key
    nq = setup.plant.rigid.nq
    assert np.abs(got["q"][:, nq:]).max() > 1e-4 and got["theta_norm"].max() > 0.0
    # the contact controller on the pinned DEM plant is not compiled
    pinned = build(sc.replace(plant={"com_translation": False}))
    assert unsupported(pinned).startswith("controller 'contact' on plant 'dem'")
