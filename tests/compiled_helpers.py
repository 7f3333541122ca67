"""Shared helpers of the compiled-path tests: the worst log difference between two runs and
a random trial of one robot structure."""

from __future__ import annotations

import numpy as np


def max_log_difference(a, b) -> tuple[str, float]:
    """(name, difference) of the worst logged quantity of runs ``a`` and ``b``, in units of
    max(|x|, 1) of that quantity of ``b`` (a degraded run can press with lambda ~ 2e3: its
    rounding is ~1e-13 relative)."""
    la, lb = a.log.trimmed(), b.log.trimmed()
    worst = ("", 0.0)
    for name, arr in lb.items():
        scale = max(float(np.abs(arr).max()), 1.0) if arr.size else 1.0
        d = float(np.abs(la[name] - arr).max()) / scale if arr.size else 0.0
        if not d <= worst[1]:
            worst = (name, d)
    return worst


def perturbed_draw(rng: np.random.Generator, base, base_mass: bool = False):
    """A trial of ``base``'s structure: per-link masses, inertias, lengths and centres of mass
    of the plant (with ``base_mass`` the overall mass factor too: the SM's base), the
    controller's gains, the disturbance's amplitude, frequency and phase, the real surface's
    tilt and offset, the Baumgarte gain, the start and the reference drawn."""
    links = len(base.initial.q)
    draw = {k: tuple(float(a) for a in rng.uniform(0.8, 1.2, links))
            for k in ("link_mass", "link_inertia", "link_length", "link_com")}
    if base_mass:
        draw["mass"] = float(rng.uniform(0.8, 1.2))
    return base.replace(
        uncertainty=draw,
        initial={"q": tuple(float(a) for a in np.asarray(base.initial.q)
                            + rng.uniform(-0.05, 0.05, links))},
        # (a draw that drives the loop unstable, lambda ~ 1e3, amplifies rounding past any
        # tolerance: the ranges keep to stable runs, the paper's gains within +-30 %)
        reference={"distance": (float(rng.uniform(0.03, 0.06)),),
                   "t_f": float(rng.uniform(0.7, 1.0))},
        controller={"k0": float(rng.uniform(40, 70)), "p": float(rng.uniform(1.0, 2.0)),
                    "k_lambda": float(rng.uniform(0.1, 0.8)),
                    "Z_inv": float(rng.uniform(0.5, 2.0))},
        disturbance={"t_on": float(rng.uniform(0.2, 0.5)),
                     "amplitude": tuple(float(a) for a in rng.uniform(0.01, 0.2, 2)),
                     "frequency": float(rng.uniform(0.5, 3.0)),
                     "phase": float(rng.uniform(-3, 3))},
        constraint={"plant_tilt_rad": float(rng.uniform(0.01, 0.05)),
                    "plant_offset_m": float(rng.uniform(0.0005, 0.003))},
        sim={"duration": 1.0, "baumgarte": float(rng.uniform(30, 70))})


def assert_trials_map_equals_single_runs(setups) -> list:
    """``run_trials`` over ``setups`` of one structure (one mapped chunk, each trial its own
    numbers and start) ends where each setup's own compiled run ends, to 1e-12 rad; returns
    the setups' loops."""
    from pin_dem.sim.loop.compiled.loop import CompiledLoop, run_trials
    from pin_dem.sim.loop.compiled.numbers import period_numbers

    loops = [CompiledLoop.build(s) for s in setups]
    x0 = np.column_stack([lp.x0() for lp in loops])
    theta = np.column_stack([period_numbers(s) for s in setups])
    xf = run_trials(loops[0], x0, theta=theta)
    nq = setups[0].plant.rigid.nq
    for j, lp in enumerate(loops):
        np.testing.assert_allclose(xf[:nq, j], lp.run().log.trimmed()["q"][-1], rtol=0,
                                   atol=1e-12)
    return loops
