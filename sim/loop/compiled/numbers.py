"""The numbers of a built setup that the compiled period takes as its input ``theta``
(:mod:`sim.loop.compiled.period`), and those of them its structure fixes."""

from __future__ import annotations

from typing import Any

import numpy as np

from pin_dem.casadi_terms import model_params, n_model_params, rotation_entries
from pin_dem.sim.loop.compiled.law import CONSTRAINT_NUMERIC, LawConstants
from pin_dem.sim.setup.build import Setup


def _plant_constraint(setup: Setup) -> Any:
    """The plant's surface when it differs from the controller's (``Setup.plant_constraint``),
    else None."""
    pc = getattr(setup, "plant_constraint", None)
    return None if pc is None or pc is setup.constraint else pc


def law_constants(setup: Setup) -> tuple[LawConstants, LawConstants | None]:
    """(the law's constants, those of the plant's own surface when it differs)."""
    K = LawConstants.from_setup(setup)
    pc = _plant_constraint(setup)
    return K, (None if pc is None else K.with_constraint(pc))


def period_numbers(setup: Setup, constants: tuple[LawConstants, LawConstants | None] | None
                   = None, pristine: bool = False) -> np.ndarray:
    """``theta`` of the period (module doc) for ``setup``: the plant's and the nominal
    model's :func:`pin_dem.casadi_terms.model_params`, the law's numbers
    (:meth:`LawConstants.values`), the plant's surface, the Baumgarte gain alpha [1/s], the
    disturbance's [t_on, decay, omega, phase], the torque limits [N m] and the planar angle
    offsets [rad]; with ``[plant] com_translation`` the SM's total mass m [kg] last
    (:mod:`sim.loop.compiled.com_period`), then the contact controller's gains
    (:func:`sim.loop.compiled.contact.contact_gains`). The SM plant's:
    :func:`sim.loop.compiled.sm_period.sm_numbers`. ``constants``: :func:`law_constants` of
    ``setup`` when the caller has them. ``pristine``: ``setup`` is as :func:`build` made it
    (nobody has changed its models since): their parameters are those of its model part's
    templates, computed once per part."""
    if setup.scenario.plant_kind == "sm":
        from pin_dem.sim.loop.compiled.sm_period import sm_numbers

        return sm_numbers(setup)
    plant, nominal, pdem = setup.plant, setup.nominal, setup.plant_dem
    K, Kp = law_constants(setup) if constants is None else constants
    lim = setup.scenario.sensor.torque_limit
    com_mass = getattr(plant, "com_mass", None)  # the CoM translation's m [kg], last
    part = getattr(setup, "part", None) if pristine and plant.rigid is pdem else None
    return np.concatenate([
        _params(part, "plant_dem", plant.model, plant.ee),
        _params(part, "nominal", nominal._vmodel, nominal._vee),
        K.values(), (Kp if Kp is not None else K).values(CONSTRAINT_NUMERIC),
        [float(plant.alpha)], disturbance_numbers(setup),
        np.asarray(lim or (), dtype=float),
        [float(pdem._phi0) if pdem.planar else 0.0,
         float(nominal._phi0) if nominal.planar else 0.0],
        [] if com_mass is None else [float(com_mass)],
        _contact_gains(setup)])


def _params(part: Any, role: str, model: Any, frame: int) -> np.ndarray:
    """``model_params(model, frame)``; with the setup's model ``part`` (pristine setups),
    those of the part's template of the ``role`` model (``model`` is a copy of it, number
    for number: :meth:`pin_dem.DEMModel.owned_copy`), once per part, read-only."""
    if part is None:
        return model_params(model, frame)
    got = part.numbers.get((role, frame))
    if got is None:
        dem = getattr(part, role)
        got = model_params(dem.model if role == "plant_dem" else dem._vmodel, frame)
        got.setflags(write=False)
        part.numbers[(role, frame)] = got
    return got


def _contact_gains(setup: Setup) -> Any:
    """The contact controller's gains (:mod:`sim.loop.compiled.contact`), else none."""
    if setup.scenario.controller.kind != "contact":
        return []
    from pin_dem.sim.loop.compiled.contact import contact_gains

    return contact_gains(setup)


def disturbance_numbers(setup: Setup) -> list[float]:
    """[t_on [s], decay [1/s], omega [rad/s], phase [rad]] of the scenario's disturbance."""
    cfg = setup.scenario.disturbance
    return [float(cfg.t_on), float(cfg.decay), 2.0 * np.pi * float(cfg.frequency),
            float(cfg.phase)]


def fixed_numbers(setup: Setup, numbers: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(mask, numbers): the entries of :func:`period_numbers` (``numbers`` when given) the
    structure fixes: the models' rotations (joint and frame placements) and every exact
    zero."""
    if setup.scenario.plant_kind == "sm":
        from pin_dem.sim.loop.compiled.sm_period import sm_fixed_numbers

        return sm_fixed_numbers(setup)
    nums = period_numbers(setup) if numbers is None else numbers
    fixed = nums == 0.0
    plant = setup.plant.model
    fixed[_rotations(plant.njoints, setup.nominal._vmodel.njoints,
                     n_model_params(plant))] = True
    return fixed, nums


#: the rotation entries of the two models' parameters, by their numbers of joints
_ROTATIONS: dict[tuple[int, int, int], np.ndarray] = {}


def _rotations(nj_plant: int, nj_nominal: int, offset: int) -> np.ndarray:
    """Indices in :func:`period_numbers` of the plant's and the nominal model's rotations
    (:func:`pin_dem.casadi_terms.rotation_entries` of each, the second block offset by the
    first's :func:`~pin_dem.casadi_terms.n_model_params`, ``offset``), read-only, once per
    sizes."""
    key = (nj_plant, nj_nominal, offset)
    got = _ROTATIONS.get(key)
    if got is None:
        got = np.concatenate((rotation_entries(nj_plant - 1),
                              offset + rotation_entries(nj_nominal - 1)))
        got.setflags(write=False)
        _ROTATIONS[key] = got
    return got
