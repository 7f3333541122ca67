"""The compiled period of a structure, built once: kept in memory per process and saved on
disk (``$PIN_DEM_CACHE/periods``), keyed by what shapes its graph (:func:`period_key`)."""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.casadi_terms import CompiledPathUnavailable, cache_dir, model_key
from pin_dem.memo import recall, remember
from pin_dem.sim.loop.compiled.contact import SOURCES as CONTACT_SOURCES
from pin_dem.sim.loop.compiled.contact import contact_structure
from pin_dem.sim.loop.compiled.law import CONSTRAINT_NUMERIC, SOURCES
from pin_dem.sim.loop.compiled.numbers import fixed_numbers, law_constants, period_numbers
from pin_dem.sim.loop.compiled.period import Layout, build_graph, layout_of, unsupported
from pin_dem.sim.setup.build import Setup

#: bump when the period's graph changes in a way its key does not see
_VERSION = "period-3"


def period_key(setup: Setup, disturbance_input: bool = False,
               numbers: np.ndarray | None = None, constants: Any = None) -> str:
    """What shapes the period's graph (module doc), hashed with the source of the compiled
    path and the casadi version: the key of its caches in memory and on disk (``numbers``:
    the setup's :func:`period_numbers`, ``constants`` its :func:`law_constants`, when the
    caller has them). Raises
    CompiledPathUnavailable for a setup it does not compile."""
    why = unsupported(setup)
    if why is not None:
        raise CompiledPathUnavailable(f"not compiled: {why}")
    sc = setup.scenario
    plant, nominal, pdem, con = setup.plant, setup.nominal, setup.plant_dem, setup.constraint
    K, Kp = law_constants(setup) if constants is None else constants
    parts = (
        _VERSION, ca.CasadiMeta.version(), _SOURCE_HASH,
        _model_key(plant.rigid, plant.model, plant.ee),
        _model_key(nominal, nominal._vmodel, nominal._vee), K.structure(),
        None if Kp is None else Kp.structure(CONSTRAINT_NUMERIC),
        plant.rigid.nq, plant.rigid.nv, nominal.nq, nominal.n_active, con.m, con.n, con.r,
        pdem.planar, pdem.task_dim, nominal.planar,
        tuple(pdem._phi_signs) if pdem.planar else (),
        tuple(nominal._phi_signs) if nominal.planar else (),
        float(sc.sim.dt_control), int(sc.sim.substeps), sc.disturbance.kind,
        sc.disturbance.time_origin, len(sc.sensor.torque_limit or ()), bool(disturbance_input),
        sc.plant_kind,
        _model_key(pdem, pdem._vmodel, pdem._vee) if sc.plant_kind == "sm" else None,
        bool(sc.plant.com_translation), sc.controller.kind,
        contact_structure(setup) if sc.controller.kind == "contact" else None)
    fixed, nums = fixed_numbers(setup, numbers)
    h = _parts_hash(parts)
    h.update(np.packbits(fixed).tobytes())
    h.update(nums[fixed].tobytes())
    return h.hexdigest()[:24]


#: sha256 of ``repr(parts)`` by the parts of :func:`period_key` (hashable ones): a sweep over
#: numbers hashes the same structure once
_PARTS: dict[tuple[Any, ...], Any] = {}


def _parts_hash(parts: tuple[Any, ...]) -> Any:
    """A fresh sha256 object fed ``repr(parts)``, from a copy of the one kept for equal
    parts (the repr computed afresh when they are not hashable)."""
    try:
        got = _PARTS.get(parts)
    except TypeError:  # an unhashable part: no memo
        return hashlib.sha256(repr(parts).encode())
    if got is None:
        got = remember(_PARTS, parts, hashlib.sha256(repr(parts).encode()))
    return got.copy()


#: :func:`model_key` by (class, URDF text, model or twin, frame, njoints, nq, nv) of a
#: model's owner: every setup's models are copies of the ones parsed from that text, so the
#: structure it hashes is the text's (the sizes guard against a model swapped in)
_MODEL_KEYS: dict[tuple[Any, ...], str] = {}


def _model_key(rigid: Any, model: Any, frame: int) -> str:
    """:func:`model_key` of ``model`` (``rigid.model`` or the twin ``rigid._vmodel`` of a
    :class:`pin_dem.rigid.RigidModel`), once per URDF text; the zero-gravity check of
    :func:`~pin_dem.casadi_terms.model_structure` on every call."""
    urdf = getattr(rigid, "urdf", None)
    if urdf is None or (model is not rigid.model and model is not rigid._vmodel):
        return model_key(model, frame)
    if np.any(np.asarray(model.gravity.linear) != 0.0):
        raise CompiledPathUnavailable("the generator assumes zero gravity")
    k = (type(rigid), urdf, model is rigid.model, int(frame), model.njoints, model.nq,
         model.nv)
    return recall(_MODEL_KEYS, k, lambda: model_key(model, frame))


def _source_hash() -> str:
    h = hashlib.sha256()
    here = Path(__file__).parent
    # every module of the compiled path: the graph (period, kinematics, law, numbers), the
    # chunk around it (loop, native) and this key; a module added later counts too
    for path in sorted(here.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    # the laws' one source in control/, which law.py and contact.py evaluate
    for path in dict.fromkeys((*SOURCES, *CONTACT_SOURCES)):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


_SOURCE_HASH = _source_hash()


@dataclass(frozen=True)
class Parametric:
    """A structure's period ``F(x, s, w, theta[, d])`` (module doc), its layout and key."""

    F: Any
    layout: Layout
    key: str


#: parametric periods built or loaded in this process, by :func:`period_key`
_PERIODS: dict[str, Parametric] = {}


def parametric_period(setup: Setup, verbose: bool = True,
                      disturbance_input: bool = False,
                      numbers: np.ndarray | None = None,
                      constants: Any = None) -> Parametric:
    """The period of ``setup``'s structure with its numbers as the input ``theta``
    (:func:`period_numbers`, computed here unless given as ``numbers``, as are the
    ``constants`` of :func:`law_constants`): from memory, from the disk cache (``periods/``)
    or built now (and saved). Raises CompiledPathUnavailable."""
    key = period_key(setup, disturbance_input, numbers, constants)
    got = _PERIODS.get(key)
    if got is not None:
        return got
    path = cache_dir() / "periods" / f"period_{key}.casadi"
    layout = layout_of(setup, disturbance_input)
    F = None
    if path.is_file():
        try:
            F = ca.Function.load(str(path))
        except RuntimeError:  # a truncated or foreign file: rebuild it
            F = None
    if F is None:
        F, layout = build_graph(setup, verbose, disturbance_input)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        F.save(str(tmp))
        tmp.replace(path)
    got = Parametric(F, layout, key)
    _PERIODS[key] = got
    return got


def build_period(setup: Setup, verbose: bool = True,
                 disturbance_input: bool = False) -> tuple[Any, Layout]:
    """The period of ``setup`` with its own numbers, ``F(x, s, w[, d]) -> (x_next, y)``
    (the structure's :func:`parametric_period` at :func:`period_numbers`), and its layout.
    Raises CompiledPathUnavailable."""
    par = parametric_period(setup, verbose, disturbance_input)
    theta = ca.DM(period_numbers(setup))
    ins = [ca.SX.sym(par.F.name_in(i), par.F.sparsity_in(i))
           for i in range(par.F.n_in()) if par.F.name_in(i) != "theta"]
    args = dict(zip([n for n in par.F.name_in() if n != "theta"], ins, strict=True))
    out = par.F(**args, theta=theta)
    return ca.Function("period", ins, [out["x_next"], out["y"]], list(args),
                       ["x_next", "y"]), par.layout
