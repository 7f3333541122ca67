"""The shortcuts of a campaign row (:func:`sim.campaign.trial.run_trial`) change no bit.

The compiled run shares its evaluators and scratch blocks between the runs of a process: two
results kept, the first is unchanged by the second run and does not share its memory. The
verdict and the metrics share the finiteness check of p_a and x1^d and the cached projector
and lift of a line or plane: the same floats as checking and computing them every time. The
sensor noise scaled in one contiguous pass: the same products as the broadcast row.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from pin_dem.control import LineConstraint
from pin_dem.sim.campaign.sampling import TrialDraw, draw_trial, trial_scenario
from pin_dem.sim.campaign.trial import chain_sizes, run_trial
from pin_dem.sim.evaluation import tracking
from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.setup.scenario import SensorConfig, load_scenario
from pin_dem.sim.setup.sensors import noise_sequence

#: columns of a row that are timings or the process (not results)
TIMING = ("task_wall_time_s", "wall_time_s", "real_time_factor", "us_per_control_period",
          "worker")


def _base():
    return load_scenario("paper_disturbed").replace(sim={"duration": 0.6})


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _compiled():
    pytest.importorskip("casadi", reason="the [fast] extra (casadi) is not installed")
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler for the generated C")


@pytest.mark.parametrize("duration,lengths", [(0.6, [500, 101]), (0.55, [500, 51])])
def test_two_kept_runs_share_no_buffer(duration, lengths):
    """Two trials of one structure through one process's evaluators (a full C chunk, then
    the remainder as the full chunk into the scratch block (101 samples) or as a VM chunk of
    its own (51)): the first result's logs and metrics are the same bits after the second
    run, share no memory with it, and a rerun of the first trial gives them again."""
    _compiled()
    from pin_dem.sim.loop.compiled.loop import CompiledLoop
    from pin_dem.sim.setup.build import build

    base = _base().replace(sim={"duration": duration})
    n_links = chain_sizes(base)[0]

    def run(trial: int):
        sc, _ = trial_scenario(base, draw_trial(base.montecarlo, 0, trial, n_links,
                                                len(base.initial.q)), "paper")
        loop = CompiledLoop.build(build(sc), codegen=True).prepare()
        assert loop.lengths() == lengths and loop.codegen
        return loop.run()

    first = run(1)
    kept = {k: v.copy() for k, v in first.log.data.items()}
    kept_metrics = compute_metrics(first)
    second = run(2)
    assert first.log.count == second.log.count == sum(lengths)
    for name, arr in first.log.data.items():
        assert arr.tobytes() == kept[name].tobytes(), name
        assert not np.shares_memory(arr, second.log.data[name]), name
    assert not np.array_equal(first.log.data["q"], second.log.data["q"])
    again = compute_metrics(first)
    assert all(_same(v, kept_metrics[k]) for k, v in again.items() if k not in TIMING)
    rerun = run(1)
    for name, arr in rerun.log.data.items():
        assert arr.tobytes() == kept[name].tobytes(), name


def test_a_row_is_the_same_bits_whatever_ran_before():
    """run_trial of one (seed, trial) after other trials, with the caches warm and cleared:
    the same row (every column but the timings), bit for bit."""
    _compiled()
    base = _base()
    n_links = chain_sizes(base)[0]
    tracking._AFFINE.clear()
    cold = run_trial(base, 3, 4, "paper", "compiled-c", n_links)
    run_trial(base, 3, 5, "paper", "compiled-c", n_links)
    warm = run_trial(base, 3, 4, "paper", "compiled-c", n_links)
    assert cold["status"] in ("ok", "degraded")
    assert cold.keys() == warm.keys()
    bad = [k for k in cold if k not in TIMING and not _same(cold[k], warm[k])]
    assert not bad, bad


def _line(tilt: float) -> LineConstraint:
    return LineConstraint.from_direction([0.4, 0.1], [math.cos(tilt), math.sin(tilt)])


@pytest.mark.parametrize("tilt", [-0.75, 0.0, 0.3, math.pi / 2 - 0.2])
def test_cached_affine_parts_and_shared_finiteness_change_no_bit(tilt):
    """along_error with the hyperplane's parts cached (a second constraint of the same
    numbers) and the finiteness given equals the uncached, checked computation bit for bit;
    the distance across and the contact force too."""
    rng = np.random.default_rng(7)
    p_a = rng.normal(0.3, 0.2, (257, 2))
    x1d = rng.normal(0.3, 0.2, (257, 1))
    lam = rng.normal(0.0, 1.0, (257, 1))
    phi = rng.normal(0.0, 1e-9, (257, 1))
    tracking._AFFINE.clear()
    ref = tracking.along_error(_line(tilt), p_a, x1d)
    ref_across = tracking.distance_across(_line(tilt), p_a, phi)
    ref_force = tracking.contact_force_n(_line(tilt), p_a, lam)
    assert len(tracking._AFFINE) == 1  # the parts kept for the next constraint
    # a line of other numbers meanwhile: its own parts, not the cached ones
    other = _line(tilt + 0.1)
    tracking._AFFINE.clear()
    other_ref = tracking.along_error(other, p_a, x1d)
    assert tracking.along_error(_line(tilt), p_a, x1d).tobytes() == ref.tobytes()
    assert tracking.along_error(other, p_a, x1d).tobytes() == other_ref.tobytes()
    for finite in (None, True):
        con = _line(tilt)  # another object, the same numbers: the cached parts
        assert tracking.along_error(con, p_a, x1d, finite).tobytes() == ref.tobytes()
        assert tracking.distance_across(con, p_a, phi, finite).tobytes() == \
            ref_across.tobytes()
        assert tracking.contact_force_n(con, p_a, lam, finite).tobytes() == \
            ref_force.tobytes()
    # the line's own arithmetic, written out: (p_a - p_a^d) projected on the tangent
    con = _line(tilt)
    pd = np.array([con._lift(x, p_a[0, 1:]) for x in x1d])
    P = np.eye(2) - con.normal[:, None] * con.normal[None, :] / (con.normal @ con.normal)
    d = (p_a - pd) @ P.T
    np.testing.assert_allclose(np.abs(ref), np.linalg.norm(d, axis=1), rtol=1e-12,
                               atol=1e-15)
    # a NaN row: masked, as before
    p_nan = p_a.copy()
    p_nan[5] = np.nan
    got = tracking.along_error(con, p_nan, x1d)
    assert math.isnan(got[5]) and got[6:].tobytes() == \
        tracking.along_error(con, p_a[6:], x1d[6:]).tobytes()


@pytest.mark.parametrize("sigmas", [(2e-6, 4e-4, 3e-4), (1e-4, 0.0, 1e-3), (0.0, 2e-3, 0.0)])
def test_noise_scaled_in_one_pass_equals_the_broadcast_row(sigmas):
    """noise_sequence: the same numbers as sigma times the generator's standard normals,
    the sigmas broadcast over the columns of the active blocks."""
    cfg = SensorConfig(noise_q=sigmas[0], noise_qdot=sigmas[1], noise_lambda=sigmas[2])
    nq, n, m, samples = 3, 2, 1, 1001
    W = noise_sequence(cfg, nq, n, m, samples, seed=12)
    blocks = [(0, nq, sigmas[0]), (nq, n, sigmas[1]), (nq + n, m, sigmas[2])]
    active = [(o, k, s) for o, k, s in blocks if s]
    Z = np.random.default_rng(12).standard_normal((samples, sum(k for _, k, _ in active)))
    ref = np.zeros((samples, nq + n + m))
    c = 0
    for o, k, s in active:
        ref[:, o:o + k] = Z[:, c:c + k] * np.full(k, s)
        c += k
    assert W.tobytes() == ref.tobytes()


def test_draw_columns_are_the_fields_in_order():
    """TrialDraw.columns: one column per drawn number, in the fields' order, typed."""
    base = _base()
    draw = draw_trial(base.montecarlo, 1, 2, 4, len(base.initial.q))
    cols = draw.columns()
    import dataclasses

    expected: dict[str, object] = {}
    for f in dataclasses.fields(TrialDraw):
        value = getattr(draw, f.name)
        if f.name in ("trial", "seed") or value is None:
            continue
        if isinstance(value, tuple):
            expected.update({f"p_{f.name}_{i}": float(v) for i, v in enumerate(value)})
        elif f.name == "sim_seed":
            expected["sim_seed"] = int(value)
        elif f.name == "reversed":
            expected["p_reversed"] = bool(value)
        else:
            expected[f"p_{f.name}"] = float(value)
    assert list(cols) == list(expected)
    assert all(_same(cols[k], expected[k]) for k in cols)


def test_metrics_of_a_log_with_non_finite_p_a_equal_the_twin():
    """A log whose p_a has NaN rows (where lambda is large, so that a row left unmasked
    would show in the contact force): the verdict's finiteness (False) passed on, the
    metrics mask those rows as the twin does, with the verdict's measures and without."""
    import twin_evaluation as twin

    from pin_dem.sim.evaluation.outcome import with_outcome
    from pin_dem.sim.loop.run import simulate

    res = simulate(load_scenario("paper_disturbed").replace(sim={"duration": 0.3}),
                   backend="python")
    assert res.status == "ok"
    res.log.data["p"][[7, 40]] = np.nan
    res.log.data["lam"][[7, 40]] = 1e3
    res.measures = None
    with_outcome(res)
    assert res.measures is not None and res.measures[1].finite is False
    for measures in (res.measures, None):
        res.measures = measures
        new, old = compute_metrics(res), twin.compute_metrics(res)
        assert list(new) == list(old)
        assert old["max_contact_force_n"] < 10.0  # the rows masked
        for key, b in old.items():
            a = new[key]
            if isinstance(b, float) and not isinstance(a, bool):
                assert (math.isnan(a) and math.isnan(b)) or a == b or \
                    abs(a - b) <= 1e-12 * max(abs(a), abs(b)), (key, a, b)
            else:
                assert a == b, key


@pytest.mark.parametrize("controller", ["paper", "pd"])
def test_trial_scenario_in_one_copy_equals_the_two_step_copy(controller):
    """trial_scenario's one Scenario.replace: the scenario of the sections merged first and
    the name and seed set after (its earlier form)."""
    import dataclasses

    base = _base()
    for trial in range(3):
        draw = draw_trial(base.montecarlo, 4, trial, chain_sizes(base)[0],
                          len(base.initial.q))
        sc, _ = trial_scenario(base, draw, controller)
        sections = {k: getattr(sc, k) for k in ("uncertainty", "initial", "reference",
                                                "controller", "disturbance", "constraint",
                                                "sensor")}
        two_step = dataclasses.replace(base.replace(**sections), name=sc.name,
                                       seed=draw.sim_seed)
        assert sc == two_step and sc.seed == draw.sim_seed
        assert sc.name == f"{base.name}_mc{trial:05d}_{controller}"
