"""Monte Carlo trial draws, per-link uncertainty, disturbance phase and scenario TOML output.

No dask needed here: the draws and the trial scenarios are plain functions.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pin_dem import DEMModel, chain_from_urdf
from pin_dem.description import Body, Chain
from pin_dem.errors import ScenarioError
from pin_dem.sim.campaign.sampling import CONTROLLERS, draw_trial, trial_scenario
from pin_dem.sim.setup.build import resolve_urdf
from pin_dem.sim.setup.disturbance import make_disturbance
from pin_dem.sim.setup.scenario import (
    SCENARIO_DIR,
    DisturbanceConfig,
    MonteCarloConfig,
    UncertaintyConfig,
    load_scenario,
    scenario_from_dict,
    scenario_to_toml,
)
from pin_dem.sim.setup.uncertainty import perturb_dem

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
MC = MonteCarloConfig()


def test_draw_is_the_trial_th_spawned_child():
    """draw(seed, i) uses SeedSequence(seed).spawn(n)[i], whatever else is drawn or when."""
    seed, n = 7, 6
    children = np.random.SeedSequence(seed).spawn(n)
    for i in (5, 0, 3):  # any order
        rng = np.random.default_rng(children[i])
        expected_mass0 = rng.uniform(*MC.mass)
        d = draw_trial(MC, seed, i, 3, 3)
        assert d.mass[0] == expected_mass0
        assert d == draw_trial(MC, seed, i, 3, 3)  # again, same process
    assert draw_trial(MC, seed, 1, 3, 3) != draw_trial(MC, seed, 2, 3, 3)
    assert draw_trial(MC, seed, 1, 3, 3) != draw_trial(MC, seed + 1, 1, 3, 3)


def test_draws_stay_in_their_ranges_and_fixed_ranges_fix():
    mc = dataclasses.replace(MC, mass=(0.5, 0.5), disturbance_frequency=(2.0, 3.0))
    for i in range(20):
        d = draw_trial(mc, 0, i, 3, 3)
        assert d.mass == (0.5, 0.5, 0.5)
        assert 2.0 <= d.disturbance_frequency <= 3.0
        assert all(MC.inertia[0] <= v <= MC.inertia[1] for v in d.inertia)
        assert all(MC.start_q[0] <= v <= MC.start_q[1] for v in d.start_q)
        assert MC.noise_q[0] <= d.noise_q <= MC.noise_q[1]


@pytest.mark.parametrize("patch, key", [
    ({"mass": [0.9, 0.8]}, "montecarlo.mass"),
    ({"mass": [0.0, 0.8]}, "montecarlo.mass[0]"),
    ({"noise_q": [-1.0, 0.0]}, "montecarlo.noise_q"),
    ({"start_q": [0.1]}, "montecarlo.start_q"),
    ({"wobble": [0, 1]}, "montecarlo.wobble"),
    ({"reverse": 1.5}, "montecarlo.reverse"),
    ({"friction": [-0.1, 0.5]}, "montecarlo.friction"),
    ({"friction": [0.5]}, "montecarlo.friction"),
    ({"travel": [0.0, 1.0]}, "montecarlo.travel[0]"),
])
def test_bad_montecarlo_table_names_its_key(patch, key):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict({"name": "t", "initial": {"q": [0.785, 1.6, 1.2]},
                            "montecarlo": patch})
    assert err.value.key == key


def _mass_matrix(chain: Chain, q: np.ndarray) -> np.ndarray:
    return DEMModel(chain).mass_matrix(q)


def test_per_link_mass_and_inertia_factors_act_on_their_own_body():
    """M(q) is linear in each body's (mass, inertia) pair: scaling body i by f_i must give
    M(1) + sum_i (f_i - 1) (M(body i doubled, built by hand) - M(1))."""
    chain = chain_from_urdf(resolve_urdf("uarm_dem"))
    q = np.array([0.785, 1.6, 1.2])
    f = (0.7, 1.3, 0.9)
    pert = perturb_dem(chain, UncertaintyConfig(link_mass=f, link_inertia=f))
    M1 = _mass_matrix(chain, q)
    expected = M1.copy()
    for i, fi in enumerate(f):
        b = chain.bodies[i]
        bodies = list(chain.bodies)
        bodies[i] = Body(b.name, 2 * b.mass, np.asarray(b.com), 2 * np.asarray(b.inertia))
        doubled = dataclasses.replace(chain, bodies=tuple(bodies))
        expected += (fi - 1.0) * (_mass_matrix(doubled, q) - M1)
    np.testing.assert_allclose(_mass_matrix(pert, q), expected, rtol=1e-12, atol=1e-14)
    assert not np.allclose(_mass_matrix(pert, q), M1)


def test_per_link_factors_equal_to_the_global_one_give_the_global_perturbation():
    chain = chain_from_urdf(resolve_urdf("uarm_dem"))
    glob = perturb_dem(chain, UncertaintyConfig(0.7, 1.2, 1.1, 0.8))
    per = perturb_dem(chain, UncertaintyConfig(link_mass=(0.7,) * 3, link_inertia=(1.2,) * 3,
                                               link_length=(1.1,) * 3, link_com=(0.8,) * 3))
    q = np.array([0.785, 1.6, 1.2])
    np.testing.assert_allclose(DEMModel(per).task_vector(q), DEMModel(glob).task_vector(q),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(_mass_matrix(per, q), _mass_matrix(glob, q), rtol=0, atol=1e-15)


def test_per_link_factor_count_is_checked():
    chain = chain_from_urdf(resolve_urdf("uarm_dem"))
    with pytest.raises(ScenarioError, match="uncertainty.link_mass"):
        perturb_dem(chain, UncertaintyConfig(link_mass=(0.7, 0.7)))


def test_disturbance_phase_shifts_the_sine():
    """phase = pi/2 turns the paper's sine into a cosine; phase 0 is the paper's form."""
    base = DisturbanceConfig(kind="paper", t_on=0.0, amplitude=(0.02, 0.01), decay=2.0)
    shifted = make_disturbance(dataclasses.replace(base, phase=math.pi / 2), 2)
    plain = make_disturbance(base, 2)
    for t in (0.0, 0.3, 1.7):
        env = np.array([0.02, 0.01]) * math.exp(-2.0 * t)
        np.testing.assert_allclose(shifted(t), env * math.cos(2 * math.pi * t), atol=1e-16)
        np.testing.assert_allclose(plain(t), env * math.sin(2 * math.pi * t), atol=1e-16)


@pytest.mark.parametrize("name", SHIPPED)
def test_scenario_toml_round_trip(name, tmp_path):
    sc = load_scenario(name)
    path = tmp_path / "sc.toml"
    path.write_text(scenario_to_toml(sc, header="a header\nover two lines"))
    assert load_scenario(path) == sc


def test_trial_scenario_applies_the_draw_and_is_paired_across_controllers(tmp_path):
    base = load_scenario("paper_disturbed")
    d = draw_trial(base.montecarlo, 3, 11, 3, 3)
    scs = {}
    for c in CONTROLLERS:
        sc, applied = trial_scenario(base, d, c)
        scs[c] = sc
        assert sc.uncertainty.link_mass == d.mass and sc.uncertainty.link_com == d.com
        np.testing.assert_array_equal(np.asarray(sc.initial.q),
                                      np.asarray(base.initial.q) + np.asarray(d.start_q))
        assert sc.disturbance.frequency == d.disturbance_frequency
        assert sc.disturbance.phase == d.disturbance_phase
        assert sc.disturbance.amplitude == tuple(a * d.disturbance_amplitude
                                                 for a in base.disturbance.amplitude)
        assert applied["applied_disturbance"]
        # the drawn real surface and sensor noise reach the plant's scenario
        assert applied["applied_surface"] and applied["applied_sensor"]
        assert sc.constraint.plant_tilt_rad == d.surface_tilt
        assert sc.constraint.plant_offset_m == d.surface_offset
        assert (sc.sensor.noise_q, sc.sensor.noise_qdot, sc.sensor.noise_lambda) == (
            d.noise_q, d.noise_qdot, d.noise_lambda)
        path = tmp_path / f"{c}.toml"
        path.write_text(scenario_to_toml(sc))
        assert load_scenario(path) == sc
    # the MuJoCo plant refuses a tilted real surface: the draw is recorded, not applied
    mj = load_scenario("paper_force_mujoco")
    sc, applied = trial_scenario(mj, draw_trial(mj.montecarlo, 3, 11, 3, 3), "paper")
    assert not applied["applied_surface"] and sc.constraint == mj.constraint
    assert scs["nn_off"].controller.kind == "hinf_no_nn"
    assert scs["coupled"].controller.variant == "coupled"
    assert scs["pd"].controller.kind == "pd_force"
    # paired: the plant, start and disturbance are the same for every controller
    for c, sc in scs.items():
        same = dataclasses.replace(sc, controller=base.controller, name="x")
        assert same == dataclasses.replace(scs["paper"], controller=base.controller, name="x"), c
    with pytest.raises(ScenarioError, match="unknown controller"):
        trial_scenario(base, d, "magic")


WIDE = load_scenario("campaign_contact_wide")


def test_every_draw_of_the_wide_scenario_falls_in_its_range_and_replays_from_the_seed():
    """campaign_contact_wide: each drawn quantity within its [low, high] (both sides of 1 for
    the model factors, both travel directions), the same from (seed, trial) again, another
    seed another draw."""
    mc = WIDE.montecarlo
    ranges = {f.name: getattr(mc, f.name) for f in dataclasses.fields(mc)
              if f.name != "reverse"}
    draws = [draw_trial(mc, 4, i, 3, 3) for i in range(120)]
    for d in draws:
        for name, (lo, hi) in ranges.items():
            values = getattr(d, name)
            for v in (values if isinstance(values, tuple) else (values,)):
                assert lo <= v <= hi, (name, v)
        assert d == draw_trial(mc, 4, d.trial, 3, 3)
        assert d != draw_trial(mc, 5, d.trial, 3, 3)
    for name in ("mass", "inertia", "length", "com"):  # parameter errors both ways
        values = np.concatenate([getattr(d, name) for d in draws])
        assert values.min() < 1.0 < values.max(), name
    amp = np.array([d.disturbance_amplitude for d in draws])
    assert amp.max() > 15 and amp.min() < 5
    rev = np.mean([d.reversed for d in draws])
    assert 0.35 <= rev <= 0.65  # reverse = 0.5 (binomial sd 0.046 over 120)
    assert np.abs(np.concatenate([d.start_q for d in draws])).max() > 0.25


def test_keys_added_later_leave_the_earlier_draws_and_the_campaign_id_as_they_were():
    """travel, reverse and friction are drawn after the run's seed: setting them changes
    no earlier entry, and at their defaults neither the trial scenario nor the campaign id."""
    from pin_dem.sim.campaign.spec import CampaignSpec

    wide = dataclasses.replace(MC, travel=(0.5, 1.5), reverse=0.5, friction=(0.2, 0.8))
    for i in range(10):
        a, b = draw_trial(MC, 2, i, 3, 3), draw_trial(wide, 2, i, 3, 3)
        assert dataclasses.replace(b, travel=1.0, reversed=False, friction=a.friction) == a
        assert (a.travel, a.reversed, a.friction) == (1.0, False, None)
    base = load_scenario("paper_disturbed")
    sc, applied = trial_scenario(base, draw_trial(base.montecarlo, 2, 3, 3, 3), "paper")
    assert sc.reference == base.reference and sc.plant == base.plant
    assert not applied["applied_friction"]
    ident = CampaignSpec(base, 3, ("paper",), 0).identity["scenario"]["montecarlo"]
    assert not {"travel", "reverse", "friction"} & set(ident)
    moved = base.replace(montecarlo={"reverse": 0.5})
    assert CampaignSpec(moved, 3, ("paper",), 0).identity["scenario"]["montecarlo"][
        "reverse"] == 0.5
    assert CampaignSpec(moved, 3, ("paper",), 0).campaign_id != \
        CampaignSpec(base, 3, ("paper",), 0).campaign_id


def test_trial_scenario_applies_travel_direction_and_friction():
    seen = set()
    for i in range(12):
        d = draw_trial(WIDE.montecarlo, 0, i, 3, 3)
        sc, applied = trial_scenario(WIDE, d, "contact")
        sign = -1.0 if d.reversed else 1.0
        assert sc.reference.distance == (sign * d.travel * WIDE.reference.distance[0],)
        assert applied["applied_friction"] and sc.plant.mujoco.friction == d.friction
        assert sc.plant.mujoco.solimp == WIDE.plant.mujoco.solimp  # the rest of the plant kept
        assert sc.controller.kind == "contact"
        seen.add(d.reversed)
        path_toml = scenario_to_toml(sc)
        assert "friction" in path_toml
    assert seen == {True, False}
