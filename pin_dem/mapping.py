"""SM <-> DEM mapping of Liang, Xu and Bergerman [Liang1998], paper section 2 and Fig. 1.

Notation (all vectors in body i's frame, bodies i = 1..n+1 with 1 the base):
``L_i`` from joint ``J_i`` to the centre of mass ``C_i`` (``L_1 = 0``), ``R_i`` from ``C_i`` to
``J_{i+1}`` (``R_{n+1}`` ends at the end-effector), ``S_i = m_1 + ... + m_i``, ``M_t = S_{n+1}``.

.. math::
    m'_i = m_i M_t^2 / (S_{i-1} S_i) \\ (i \\ge 2), \\quad I'_i = I_i, \\quad
    W_1 = R_1 m_1 / M_t, \\quad W_i = (R_i S_i + L_i S_{i-1}) / M_t, \\quad
    l_{c1} = 0, \\quad l_{ci} = L_i S_{i-1} / M_t.

The DEM's first joint (passive) sits at the SM's centre of mass and its first link carries the
base attitude; ``m'_1`` is free because that link's centre of mass is on the fixed joint.

[Liang1998] B. Liang, Y. Xu, M. Bergerman, "Mapping a space manipulator to a dynamically
equivalent manipulator", J. Dynamic Systems, Measurement and Control 120(1), 1998.
"""

from __future__ import annotations

import numpy as np

from .description import Body, Chain, Joint
from .errors import InfeasibleMappingError


def _next_joint_vector(chain: Chain, k: int) -> np.ndarray:
    """Vector from body k's frame origin to the next joint (or the end-effector) [m]."""
    if k < chain.n:
        return np.asarray(chain.joints[k].translation)
    return np.asarray(chain.ee_translation)


def _replace_translations(chain: Chain, bodies: list[Body], vectors: list[np.ndarray],
                          name: str) -> Chain:
    joints = tuple(
        Joint(j.name, j.rotation, vectors[k], j.axis) for k, j in enumerate(chain.joints)
    )
    return Chain(name, tuple(bodies), joints, chain.ee_name, chain.ee_rotation, vectors[-1])


#: the largest total mass the mappings take [kg]: they square it (m_k M_t^2 / (S_{k-1} S_k))
MAX_TOTAL_MASS = 1e100


def _check_mass_range(chain: Chain, masses: np.ndarray, extra: float | None) -> None:
    total = float(np.sum(masses)) + (float(extra) if extra is not None and extra > 0 else 0.0)
    if not total <= MAX_TOTAL_MASS:
        heavy = chain.bodies[int(np.argmax([b.mass for b in chain.bodies]))]
        what = f"link '{heavy.name}', {heavy.mass:.3g} kg"
        if extra is not None and extra > heavy.mass:
            what = f"the given mass, {extra:.3g} kg"
        raise InfeasibleMappingError(
            f"total mass {total:.3g} kg of {chain.name} (heaviest: {what}) is beyond "
            f"{MAX_TOTAL_MASS:g} kg, out of the mapping's floating-point range")


def sm_to_dem(sm: Chain, first_link_mass: float | None = None, name: str | None = None) -> Chain:
    """Map a space manipulator to its Dynamically Equivalent Manipulator.

    Args:
        sm: the SM chain (body 0 = spacecraft base).
        first_link_mass: m'_1 [kg], the free mass of the DEM's first link (default m_1); it
            has no dynamic effect since that link's centre of mass is on the passive joint.
        name: robot name of the DEM (default ``<sm>_dem``).

    Returns:
        The DEM chain; body frames have their origins on the joints, the first one on the
        passive joint at the SM's centre of mass.
    """
    masses = np.array([b.mass for b in sm.bodies])
    _check_mass_range(sm, masses, first_link_mass)
    S = np.cumsum(masses)  # S[k] = m_1 + ... + m_{k+1}
    M_t = float(S[-1])
    base = sm.bodies[0]
    m1 = float(masses[0]) if first_link_mass is None else float(first_link_mass)
    if not np.isfinite(m1) or m1 <= 0:
        raise InfeasibleMappingError(f"first_link_mass must be positive, got {m1!r} kg")
    R_1 = _next_joint_vector(sm, 0) - base.com
    bodies = [Body(base.name, m1, np.zeros(3), base.inertia)]
    vectors = [R_1 * masses[0] / M_t]  # W_1
    for k in range(1, sm.n + 1):
        body = sm.bodies[k]
        L_k = np.asarray(body.com)
        R_k = _next_joint_vector(sm, k) - L_k
        m_dem = masses[k] * M_t**2 / (S[k - 1] * S[k])
        l_c = L_k * S[k - 1] / M_t
        bodies.append(Body(body.name, m_dem, l_c, body.inertia))
        vectors.append((R_k * S[k] + L_k * S[k - 1]) / M_t)  # W_k
    return _replace_translations(sm, bodies, vectors,
                                 name or f"{sm.name.removesuffix('_sm')}_dem")


def fold_first_link(dem: Chain) -> Chain:
    """Move the DEM's first-link centre of mass onto the passive joint, folding its offset
    into the inertia by the parallel-axis theorem (exact, since that joint is fixed in space)."""
    first = dem.bodies[0]
    c = np.asarray(first.com)
    inertia = np.asarray(first.inertia) + first.mass * (c @ c * np.eye(3) - np.outer(c, c))
    folded = Body(first.name, first.mass, np.zeros(3), inertia)
    return dem.with_bodies((folded,) + dem.bodies[1:])


def dem_to_sm(dem: Chain, base_mass: float, name: str | None = None) -> Chain:
    """Map a DEM to the unique space manipulator with base mass ``base_mass`` it stands for.

    With ``m_1`` fixed, ``M_t`` solves ``M_t^2/m_1 - M_t = sum_{i>=2} m'_i``, then
    ``1/S_i = 1/S_{i-1} - m'_i/M_t^2``, ``L_i = l_ci M_t/S_{i-1}``, ``R_i = (W_i - l_ci) M_t/S_i``,
    ``R_1 = W_1 M_t/m_1``. A first DEM link whose centre of mass is off the passive joint is
    folded into the SM base inertia (:func:`fold_first_link`). The SM base frame has its
    origin at the base centre of mass.

    Raises:
        InfeasibleMappingError: for a non-positive or non-finite ``base_mass``.
    """
    m1 = float(base_mass)
    if not np.isfinite(m1) or m1 <= 0:
        raise InfeasibleMappingError(f"base_mass must be positive and finite, got {base_mass!r}")
    dem = fold_first_link(dem)
    m_dem = np.array([b.mass for b in dem.bodies[1:]])
    _check_mass_range(dem, m_dem, m1)
    sigma = float(m_dem.sum())
    M_t = 0.5 * (m1 + np.sqrt(m1 * m1 + 4.0 * m1 * sigma))
    S = [m1]
    for m_i in m_dem:
        inv = 1.0 / S[-1] - m_i / M_t**2
        if inv <= 0:  # cannot happen for positive masses; kept as a guard on round-off
            raise InfeasibleMappingError(f"partial mass sum diverges at DEM mass {m_i} kg")
        S.append(1.0 / inv)
    base = dem.bodies[0]
    bodies = [Body(base.name, m1, np.zeros(3), base.inertia)]
    vectors = [_next_joint_vector(dem, 0) * M_t / m1]  # L_1 + R_1 with L_1 = 0
    for k in range(1, dem.n + 1):
        body = dem.bodies[k]
        l_c = np.asarray(body.com)
        L_k = l_c * M_t / S[k - 1]
        R_k = (_next_joint_vector(dem, k) - l_c) * M_t / S[k]
        mass = S[k] - S[k - 1]
        bodies.append(Body(body.name, mass, L_k, body.inertia))
        vectors.append(L_k + R_k)
    return _replace_translations(dem, bodies, vectors,
                                 name or f"{dem.name.removesuffix('_dem')}_sm")
