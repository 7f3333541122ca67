"""Literal vs coupled input map on the paper's DEM (the finding reported in issue 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from control_plant import KKTPlant, simulate

from pin_dem import DEMModel
from pin_dem.control import (
    AdaptiveNNHinfController,
    HinfController,
    LineConstraint,
    QuinticReference,
)
from pin_dem.control.hinf_controller import literal_loop_gains
from pin_dem.errors import SimulationDiverged

ROOT = Path(__file__).resolve().parents[1]
QA = np.array([0.0, 1.6, 1.2])
QB = np.array([0.0, -1.2, -1.6])


@pytest.fixture(scope="module")
def dem() -> DEMModel:
    return DEMModel.from_urdf(ROOT / "urdf" / "uarm_dem.urdf")


def test_literal_loop_gains_explain_stability(dem: DEMModel) -> None:
    """Configuration A: the literal map reaches the plant with the right sign; B: reversed
    position feedback and a sampled force loop with gain > 1."""
    tA, tB = dem.task_mass(QA), dem.task_mass(QB)
    gpA, gfA = literal_loop_gains(tA, LineConstraint.paper(tA.p[1:]), tA.p[1:])
    gpB, gfB = literal_loop_gains(tB, LineConstraint.paper(tB.p[1:]), tB.p[1:])
    assert gpA[0, 0] > 1.0 and abs(0.5 * gfA[0, 0]) < 0.1
    assert gpB[0, 0] < 0.0 and 0.5 * gfB[0, 0] > 1.0


def test_literal_law_diverges_where_coupled_is_stable(dem: DEMModel) -> None:
    p0 = dem.task_vector(QB)
    c = LineConstraint.paper(p0[1:])
    ref = QuinticReference([p0[1]], [p0[1] - 0.1], tf=3.0)
    with pytest.raises(SimulationDiverged) as exc:
        simulate(KKTPlant(dem, c, QB, np.zeros(3)), HinfController(dem, c), ref, T=1.0)
    assert exc.value.t < 1.0
    log = simulate(KKTPlant(dem, c, QB, np.zeros(3)),
                   HinfController(dem, c, variant="coupled"), ref, T=1.0)
    assert log.max_tracking_error < 1e-3
    assert np.all(np.isfinite(log.tau))


def test_network_at_Z_I_barely_changes_the_error(dem: DEMModel) -> None:
    """Paper's Z = 1: the network changes the RMS error by only a few % over 1 s (5.0% at
    1 s, 0.6% over the whole 3 s task; config A, nominal plant)."""
    from pin_dem.control import NeuralNetwork

    p0 = dem.task_vector(QA)
    c = LineConstraint.paper(p0[1:])
    ref = QuinticReference([p0[1]], [p0[1] + 0.1], tf=3.0)
    off = simulate(KKTPlant(dem, c, QA, np.zeros(3)), HinfController(dem, c), ref, T=1.0)
    on = simulate(KKTPlant(dem, c, QA, np.zeros(3)),
                  AdaptiveNNHinfController(dem, c, NeuralNetwork.paper_default(2), Z=1.0),
                  ref, T=1.0)
    rel = (on.rms_tracking_error - off.rms_tracking_error) / off.rms_tracking_error
    # measured -5.03% (the network lowers the error); the band allows a few 1e-3 of drift
    # in integrator/libm details but catches a network that is off or much stronger
    assert -0.055 < rel < -0.045
