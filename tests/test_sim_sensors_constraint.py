"""Sensor realism (noise, delay, saturation) and constraint uncertainty (tilted / offset real
surface) as scenario keys."""

from __future__ import annotations

import numpy as np
import pytest

from pin_dem.errors import ScenarioError
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.plants.base import PlantOutput
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import SensorConfig, load_scenario
from pin_dem.sim.setup.sensors import Sensors


def _out(k: int) -> PlantOutput:
    z = np.zeros(2)
    return PlantOutput(0.001 * k, np.full(3, float(k)), np.full(2, float(k)), np.zeros(3), z,
                       np.array([float(k)]), np.zeros(1))


def test_delay_returns_the_reading_of_d_periods_ago():
    s = Sensors(SensorConfig(delay_periods=3), n=2)
    got = [s.measure(_out(k))[0][0] for k in range(8)]
    assert got == [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]


def test_noise_has_the_asked_spread_and_is_seeded():
    cfg = SensorConfig(noise_lambda=0.01)
    a = np.array([Sensors(cfg, 2, seed=1).measure(_out(0))[4][0] for _ in range(1)])
    b = np.array([Sensors(cfg, 2, seed=1).measure(_out(0))[4][0] for _ in range(1)])
    np.testing.assert_array_equal(a, b)
    s = Sensors(cfg, 2, seed=2)
    lam = np.array([s.measure(_out(0))[4][0] for _ in range(4000)])
    assert np.std(lam) == pytest.approx(0.01, rel=0.05)  # 4000 draws: 1.1 % standard error
    assert abs(np.mean(lam)) < 4 * 0.01 / np.sqrt(4000)


def test_torque_limit_saturates_what_the_plant_receives():
    sc = load_scenario("paper_disturbed").replace(sim={"duration": 0.5},
                                                  sensor={"torque_limit": (0.002, 0.002)})
    res = simulate(sc)
    tau = res.log.trimmed()["tau"]
    assert np.abs(tau).max() == pytest.approx(0.002)  # the law asks more (about 4 mN m)
    with pytest.raises(ScenarioError, match="sensor.torque_limit"):
        build(sc.replace(sensor={"torque_limit": (1.0,)}))
    with pytest.raises(ScenarioError, match="sensor.delay_periods"):
        sc.replace(sensor={"delay_periods": -1})


def test_real_line_tilted_and_offset_from_the_nominal_one():
    tilt, off = 0.1, 0.004
    sc = load_scenario("paper_nominal").replace(
        sim={"duration": 1.0}, constraint={"plant_tilt_rad": tilt, "plant_offset_m": off})
    res = simulate(sc)
    setup = res.setup
    L = res.log.trimmed()
    p_a = L["p"][:, 1:]
    assert np.abs(L["phi"]).max() < 1e-9  # the plant holds the real (tilted) line
    real, nom = setup.plant_constraint, setup.constraint
    n0 = np.array([-1.0, -1.0]) / np.sqrt(2)
    n_real = real.J_c(p_a[0])[0] / np.linalg.norm(real.J_c(p_a[0]))
    assert np.arccos(np.clip(n0 @ n_real, -1, 1)) == pytest.approx(tilt, rel=1e-9)
    # the start point lies on the real line, off the nominal one by the offset
    assert nom.phi(p_a[0])[0] / np.linalg.norm(nom.J_c(p_a[0])) == pytest.approx(off)
    # along the travel the nominal line's distance changes by |dp| sin(tilt)
    d = np.abs(nom.phi(p_a[-1])[0] - nom.phi(p_a[0])[0]) / np.sqrt(2)
    assert d == pytest.approx(np.linalg.norm(p_a[-1] - p_a[0]) * np.sin(tilt), rel=1e-6)


def test_real_plane_tilted_about_the_axis_across_its_first_travel():
    """A plane's tilt turns its normal about ``unit(n x e_x1[0])``: spatial_plane's z normal
    about y, so that the real plane falls along x by tan(tilt) per metre; the plant holds it,
    the start lies on it, off the nominal plane by the offset."""
    tilt, off = 0.05, 0.003
    sc = load_scenario("spatial_plane").replace(
        sim={"duration": 1.0}, constraint={"plant_tilt_rad": tilt, "plant_offset_m": off})
    res = simulate(sc)
    setup, L = res.setup, res.log.trimmed()
    p_a = L["p"][:, -3:]  # [ZYX angles; position]
    assert np.abs(L["phi"]).max() < 1e-9  # the plant holds the real (tilted) plane
    real, nom = setup.plant_constraint, setup.constraint
    n_real = real.J_c(p_a[0])[0] / np.linalg.norm(real.J_c(p_a[0]))
    assert np.arccos(np.clip(n_real[2], -1, 1)) == pytest.approx(tilt, rel=1e-9)
    assert n_real[1] == 0.0 and n_real[0] == pytest.approx(np.sin(tilt), rel=1e-12)
    assert nom.phi(p_a[0])[0] == pytest.approx(off)
    dx = p_a[-1, 0] - p_a[0, 0]
    assert abs(dx) > 0.01  # it travelled along x
    assert nom.phi(p_a[-1])[0] - nom.phi(p_a[0])[0] == pytest.approx(-np.tan(tilt) * dx,
                                                                      rel=1e-6)
    with pytest.raises(ScenarioError, match="plant_tilt_rad"):
        load_scenario("paper_nominal").replace(
            constraint={"kind": "circle", "radius": 0.5, "plant_tilt_rad": 0.1})
