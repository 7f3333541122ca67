"""One Monte Carlo trial's draw from a scenario's ``[montecarlo]`` table, and its scenario.

A trial's random stream is ``numpy.random.SeedSequence(seed, spawn_key=(trial,))``, the
``trial``-th child that ``SeedSequence(seed).spawn`` would give: a draw depends on (seed,
trial) alone, never on the worker, the order, or how many trials run. Every parameter is drawn
in a fixed order whether or not the scenario can apply it, so adding a key to the scenario
schema does not shift the other draws; keys added later are drawn after the earlier ones
(``travel``, ``reverse``, ``friction`` after the run's seed), so that an older campaign's
draws stay what they were.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from pin_dem.errors import ScenarioError
from pin_dem.sim.setup.scenario import MonteCarloConfig, Scenario

#: controller names of a campaign -> the [controller] keys they set (gains from the scenario)
CONTROLLERS: dict[str, dict[str, str]] = {
    "paper": {"kind": "adaptive_hinf", "variant": "paper"},
    "coupled": {"kind": "adaptive_hinf", "variant": "coupled"},
    "nn_off": {"kind": "hinf_no_nn", "variant": "paper"},
    "model_based": {"kind": "model_based", "variant": "paper"},
    "pd": {"kind": "pd_force", "variant": "paper"},
    "contact": {"kind": "contact", "variant": "paper"},
}


def trial_seed_sequence(seed: int, trial: int) -> np.random.SeedSequence:
    """The random stream of trial ``trial`` of a campaign seeded ``seed``."""
    if seed < 0 or trial < 0:
        raise ScenarioError("montecarlo", f"seed and trial must be >= 0, got {seed}, {trial}")
    return np.random.SeedSequence(seed, spawn_key=(trial,))


@dataclass(frozen=True)
class TrialDraw:
    """The drawn parameters of one trial (SI units, see :class:`MonteCarloConfig`)."""

    trial: int
    seed: int  # campaign seed
    mass: tuple[float, ...]  # per-link factors
    inertia: tuple[float, ...]
    length: tuple[float, ...]
    com: tuple[float, ...]
    disturbance_amplitude: float  # factor on disturbance.amplitude
    disturbance_frequency: float  # [Hz]
    disturbance_phase: float  # [rad]
    start_q: tuple[float, ...]  # [rad] offsets of initial.q
    surface_tilt: float  # [rad]
    surface_offset: float  # [m]
    noise_q: float  # [rad]
    noise_qdot: float  # [rad/s]
    noise_lambda: float  # [N]
    sim_seed: int  # the trial scenario's ``seed`` (for the sensor-noise stream)
    travel: float = 1.0  # factor on the magnitude of reference.distance
    reversed: bool = False  # the trial travels the other way (reference.distance negated)
    friction: float | None = None  # MuJoCo Coulomb coefficient (None: the scenario's)

    def columns(self) -> dict[str, Any]:
        """Flat ``p_*`` columns of the campaign table."""
        out: dict[str, Any] = {}
        for name in _DRAWN:
            value = getattr(self, name)
            if isinstance(value, tuple):
                for i, v in enumerate(value):
                    out[f"p_{name}_{i}"] = float(v)
            elif name == "sim_seed":
                out["sim_seed"] = int(value)
            elif name == "reversed":
                out["p_reversed"] = bool(value)
            elif value is None:  # not drawn (friction without a range): no column
                continue
            else:
                out[f"p_{name}"] = float(value)
        return out


#: the drawn fields of a TrialDraw, in their order (its columns)
_DRAWN = tuple(f.name for f in dataclasses.fields(TrialDraw) if f.name not in ("trial", "seed"))


def draw_trial(mc: MonteCarloConfig, seed: int, trial: int, n_links: int, nq: int
               ) -> TrialDraw:
    """Draw trial ``trial``: ``n_links`` bodies in the DEM chain, ``nq`` entries of q."""
    rng = np.random.default_rng(trial_seed_sequence(seed, trial))

    def u(lo_hi: tuple[float, ...], size: int | None = None) -> Any:
        return rng.uniform(lo_hi[0], lo_hi[1], size)

    mass = tuple(u(mc.mass, n_links).tolist())
    inertia = tuple(u(mc.inertia, n_links).tolist())
    length = tuple(u(mc.length, n_links).tolist())
    com = tuple(u(mc.com, n_links).tolist())
    amp, freq, phase = u(mc.disturbance_amplitude), u(mc.disturbance_frequency), \
        u(mc.disturbance_phase)
    start_q = tuple(u(mc.start_q, nq).tolist())
    tilt, offset = u(mc.surface_tilt), u(mc.surface_offset)
    nq_, nqd, nlam = u(mc.noise_q), u(mc.noise_qdot), u(mc.noise_lambda)
    sim_seed = int(rng.integers(0, 2**31 - 1))
    # keys added later: drawn after the others, always (the earlier draws stay as they were)
    travel = float(u(mc.travel))
    reverse = bool(rng.uniform() < mc.reverse)
    unit = float(rng.uniform())  # mapped onto the friction range when there is one
    friction = float(mc.friction[0] + unit * (mc.friction[1] - mc.friction[0])) \
        if mc.friction else None
    return TrialDraw(trial, seed, mass, inertia, length, com, float(amp), float(freq),
                     float(phase), start_q, float(tilt), float(offset), float(nq_),
                     float(nqd), float(nlam), sim_seed, travel, reverse, friction)


def applied_groups(base: Scenario) -> dict[str, bool]:
    """Which drawn groups a trial of ``base`` applies (the ``applied_*`` columns of a row)."""
    return {"applied_disturbance": base.disturbance.kind != "none",
            "applied_surface": base.plant_kind != "mujoco",
            "applied_sensor": True,
            "applied_friction": base.plant_kind == "mujoco" and bool(base.montecarlo.friction)}


def trial_scenario(base: Scenario, draw: TrialDraw, controller: str
                   ) -> tuple[Scenario, dict[str, bool]]:
    """The scenario of one (trial, controller) and which drawn groups it applies.

    Mass/inertia/length/com factors, the start offset and the travel (its factor and
    direction on ``reference.distance``) always apply. The disturbance draw
    applies when the scenario has a disturbance (kind != "none"). The surface tilt/offset
    (``constraint.plant_tilt_rad``, ``constraint.plant_offset_m``) applies on the DEM and SM
    plants (the MuJoCo plant refuses a real surface off the controller's one: recorded, not
    applied), the sensor noise (``[sensor] noise_q, noise_qdot, noise_lambda``) on every
    plant, the friction draw on the MuJoCo plant when ``montecarlo.friction`` gives a range;
    the row records it (``applied_*``).
    """
    if controller not in CONTROLLERS:
        raise ScenarioError("--controllers", f"unknown controller {controller!r} "
                            f"(choose from {', '.join(CONTROLLERS)})")
    q0 = np.asarray(base.initial.q, dtype=float)
    if q0.size != len(draw.start_q):
        raise ScenarioError("initial.q", f"the draw has {len(draw.start_q)} offsets for "
                            f"{q0.size} entries")
    sections: dict[str, Any] = {
        "name": f"{base.name}_mc{draw.trial:05d}_{controller}",
        "seed": draw.sim_seed,
        "uncertainty": {"mass": 1.0, "inertia": 1.0, "length": 1.0, "com": 1.0,
                        "link_mass": draw.mass, "link_inertia": draw.inertia,
                        "link_length": draw.length, "link_com": draw.com},
        "initial": {"q": tuple((q0 + np.asarray(draw.start_q)).tolist())},
        "reference": {"distance": tuple((-1.0 if draw.reversed else 1.0) * draw.travel * d
                                        for d in base.reference.distance)},
        "controller": CONTROLLERS[controller],
    }
    # the MuJoCo plant places its surface where the controller's constraint is (it refuses a
    # tilted or offset real surface): there the surface draws are recorded, not applied
    applied = applied_groups(base)
    if applied["applied_disturbance"]:
        amp = tuple(a * draw.disturbance_amplitude for a in base.disturbance.amplitude)
        sections["disturbance"] = {"amplitude": amp, "frequency": draw.disturbance_frequency,
                                   "phase": draw.disturbance_phase}
    if applied["applied_surface"]:
        sections["constraint"] = {"plant_tilt_rad": draw.surface_tilt,
                                  "plant_offset_m": draw.surface_offset}
    if applied["applied_friction"]:
        sections["plant"] = {"mujoco": {"friction": draw.friction}}
    if applied["applied_sensor"]:
        sections["sensor"] = {"noise_q": draw.noise_q, "noise_qdot": draw.noise_qdot,
                              "noise_lambda": draw.noise_lambda}
    # one copy: Scenario.replace sets the plain fields (name, seed) as they are and merges
    # the sections
    return base.replace(**sections), applied
