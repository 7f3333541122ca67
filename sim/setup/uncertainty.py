"""Parametric uncertainty applied to the plant only (section 4: delta = [0.7 m, 1.2 I,
1.1 W, 0.8 l_c]); the controller keeps the nominal model."""

from __future__ import annotations

import numpy as np

from pin_dem.description import Chain
from pin_dem.errors import ScenarioError
from pin_dem.sim.setup.scenario import UncertaintyConfig


def perturb_dem(dem: Chain, delta: UncertaintyConfig) -> Chain:
    """The DEM with masses x ``delta.mass``, inertias x ``delta.inertia``, link vectors W_i
    (joint and end-effector translations) x ``delta.length`` and centre-of-mass offsets l_ci
    x ``delta.com``, each times its per-link factor ``delta.link_*[i]`` when given."""
    nb = len(dem.bodies)
    for name in ("mass", "inertia", "length", "com"):  # also when every factor is 1
        factors = getattr(delta, f"link_{name}")
        if factors and len(factors) != nb:
            raise ScenarioError(f"uncertainty.link_{name}", f"needs one entry per body of "
                                f"{dem.name} ({nb}), got {len(factors)}")
    if delta.nominal:
        return dem

    def per_link(name: str, overall: float) -> np.ndarray:
        factors = getattr(delta, f"link_{name}")
        if not factors:
            return np.full(nb, overall)
        return overall * np.asarray(factors, dtype=float)

    mass, inertia = per_link("mass", delta.mass), per_link("inertia", delta.inertia)
    length, com = per_link("length", delta.length), per_link("com", delta.com)
    # the new numbers checked as the constructors check them, the rest (names, rotations,
    # axes) carried over from the validated chain
    bodies = tuple(b.scaled(mass[i], com[i], inertia[i]) for i, b in enumerate(dem.bodies))
    joints = tuple(  # joints[i] leaves body i: its translation is body i's link vector
        j.moved(j.translation * length[i]) for i, j in enumerate(dem.joints))
    return dem.with_parts(f"{dem.name}_perturbed", bodies, joints,
                          dem.ee_translation * length[-1])
