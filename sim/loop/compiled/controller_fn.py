r"""The controller alone as one compiled CasADi function (for plants that stay outside
CasADi, e.g. the MuJoCo plant: :mod:`sim.loop.compiled.mujoco_loop`).

``controller(t, meas, state, theta) -> (tau, state_next, y)`` with ``meas = [q, qdot_m, p,
pdot, lambda]`` (the :class:`control.Measurement` of one sample: the nominal DEM's q, the
active joint rates, the task vector and its rate, the multiplier), the controller's state
``state = Theta`` (the network weights; empty for the laws without one), the setup's numbers
``theta`` (:func:`controller_numbers`: the nominal model's masses, inertias, centres of mass
and link placements, the gains, the network, the reference, the constraint) and the log row
``y = [s~, x1^d, lambda^d, ||Theta_next||, Xi (row by row), ratio, det]`` (what
:func:`sim.loop.run.simulate` logs of the controller, and the Hadamard ratio and determinant
of the nominal task Jacobian for the controller's singularity stop).

The contact controller (``[controller] kind = "contact"``) has the same signature: its law
is :func:`sim.loop.compiled.contact.contact_function` (the traced
:func:`control.contact_law.step`, not written again here), its state
``z = [Theta, xi, mu_hat, c']`` (the weights, the force integral, the friction estimate, the
predicted CoM velocity), its ``theta`` :func:`sim.loop.compiled.contact.contact_numbers`
(the contact gains after the law's numbers).

The law is :func:`sim.loop.compiled.law.step` (the controllers' one source,
:mod:`control.hinf_law` and :mod:`control.baseline_law`, on CasADi: eq. (9), (20), (22),
(23)) on the nominal model's terms at the measured q, exactly as the compiled period's
step 2 (:mod:`sim.loop.compiled.period`). Only the structure
(the nominal robot's joint tree, the controller's and the constraint's kind, the network's
shape) shapes the graph, so one function serves every gain and every trial of a structure:
built once, kept in memory and on disk (``$PIN_DEM_CACHE/controllers``).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.casadi_terms import (
    CompiledPathUnavailable,
    cache_dir,
    model_key,
    model_params,
    structure_terms,
)
from pin_dem.control import CircleConstraint, LineConstraint, PlaneConstraint
from pin_dem.sim.loop.compiled import contact as contact_fn
from pin_dem.sim.loop.compiled import law
from pin_dem.sim.loop.compiled.kinematics import task
from pin_dem.sim.loop.compiled.law import LawConstants
from pin_dem.sim.loop.compiled.period import _changed_in_python
from pin_dem.sim.setup.build import Setup

#: the controller kinds the function covers (those :mod:`sim.loop.compiled.law` expresses)
COMPILED_KINDS = ("adaptive_hinf", "hinf_no_nn", "pd_force", "model_based")

#: bump when the graph changes in a way the key does not see
_VERSION = "controller-2"


def _contact(setup: Setup) -> bool:
    """Whether the setup's controller is the contact controller (its own law and state)."""
    return setup.scenario.controller.kind == "contact"


def controller_unsupported(setup: Setup) -> str | None:
    """Why the compiled controller cannot run ``setup``'s controller (None when it can)."""
    sc = setup.scenario
    if _contact(setup):
        try:
            contact_fn.contact_structure(setup)  # what contact_function traces
        except CompiledPathUnavailable as exc:
            return str(exc)
        return _changed_in_python("controller", setup.controller)
    if sc.controller.kind not in COMPILED_KINDS:
        return f"controller '{sc.controller.kind}' (not compiled)"
    if setup.nominal.base_rooted:  # (its theta has no R_ref: the contact controller's has)
        return f"task coordinates with the base attitude (more than three joints) with " \
               f"controller '{sc.controller.kind}' (compiled on MuJoCo: the contact controller)"
    if not isinstance(setup.constraint, (LineConstraint, PlaneConstraint, CircleConstraint)):
        return f"constraint {type(setup.constraint).__name__}"
    why = _changed_in_python("controller", setup.controller)
    if why is not None:
        return why
    lw = getattr(setup.controller, "law", None)
    if lw is not None and not lw._scalar:
        return "a matrix adaptation weight Z"
    return None


def controller_numbers(setup: Setup) -> np.ndarray:
    """``theta`` of the controller function for ``setup``: the nominal model's
    :func:`pin_dem.casadi_terms.model_params`, the law's numbers
    (:meth:`LawConstants.values`) and the nominal planar angle offset [rad] (the contact
    controller: :func:`sim.loop.compiled.contact.contact_numbers`)."""
    if _contact(setup):
        return contact_fn.contact_numbers(setup)
    nominal = setup.nominal
    K = LawConstants.from_setup(setup)
    return np.concatenate([model_params(nominal._vmodel, nominal._vee), K.values(),
                           [float(nominal._phi0) if nominal.planar else 0.0]])


@dataclass(frozen=True)
class ControllerLayout:
    """Sizes of the measurement, the state and the log row of the controller function
    (``n_theta`` network weights, of the ``n_state`` state entries)."""

    nq: int
    n: int
    task_dim: int
    m: int
    r: int
    n_theta: int
    n_state: int

    @property
    def n_meas(self) -> int:
        return self.nq + self.n + 2 * self.task_dim + self.m

    @property
    def sizes(self) -> dict[str, int]:
        """The log row's blocks, in order."""
        return {"s_tilde": 2 * self.r, "x1d": self.r, "lamd": self.m, "theta_norm": 1,
                "Xi": self.n * self.n_theta, "ratio_nominal": 1, "det_nominal": 1}

    @property
    def ny(self) -> int:
        return sum(self.sizes.values())

    def slices(self) -> dict[str, slice]:
        out, o = {}, 0
        for name, s in self.sizes.items():
            out[name] = slice(o, o + s)
            o += s
        return out


def controller_layout(setup: Setup) -> ControllerLayout:
    """The sizes of ``setup``'s controller function."""
    nominal, con = setup.nominal, setup.constraint
    P = LawConstants.from_setup(setup).n_theta
    n_state = P + con.m + 1 + nominal.n_active if _contact(setup) else P  # z of contact.py
    return ControllerLayout(nominal.nq, nominal.n_active, nominal.task_dim, con.m, con.r, P,
                            n_state)


def build_controller_graph(setup: Setup, verbose: bool = True) -> Any:
    """The controller function (module doc), every number of the setup a part of ``theta``
    (:func:`controller_numbers` order). Raises CompiledPathUnavailable."""
    why = controller_unsupported(setup)
    if why is not None:
        raise CompiledPathUnavailable(f"not compiled: {why}")
    if _contact(setup):
        return _contact_graph(setup, verbose)
    nominal = setup.nominal
    lay = controller_layout(setup)
    f_nom_p = structure_terms(nominal._vmodel, nominal._vee, verbose=verbose)
    th_nom = ca.SX.sym("theta_nominal", f_nom_p.size1_in(2))
    K0 = LawConstants.from_setup(setup)
    K, th_law = K0.symbolic("K_")
    th_phi0 = ca.SX.sym("phi0")
    theta = ca.vertcat(th_nom, th_law, th_phi0)
    nq, n, nt, m = lay.nq, lay.n, lay.task_dim, lay.m
    nv = nominal._vmodel.nv
    t = ca.SX.sym("t")
    meas = ca.SX.sym("meas", lay.n_meas)
    Theta = ca.SX.sym("state", lay.n_theta)
    o = np.cumsum([0, nq, n, nt, nt, m])
    q, qdot_m, p, pdot, lam = (meas[o[i]:o[i + 1]] for i in range(5))

    def f_nom(qq: Any, vv: Any) -> Any:
        return f_nom_p(q=qq, v=vv, theta=th_nom)

    # the nominal model at the measured q (as the compiled period's step 2)
    T0 = f_nom(q, ca.SX.zeros(nv))
    p_nom, J_nom = task(nominal, q, T0["pos"], T0["rot"], T0["J"], th_phi0)

    def rates(v_est: Any) -> tuple[Any, Any]:
        """Nominal C(q, v_est) and Jdot(q, v_est) (the model-based baseline)."""
        from pin_dem.sim.loop.compiled.kinematics import task_dot

        Tv = f_nom(q, v_est)
        return Tv["C"], task_dot(nominal, p_nom, J_nom, Tv["dJ"], v_est)

    out = law.step(K, t, q, qdot_m, p, pdot, lam, Theta, J_nom, T0["M"], rates)
    nth = lay.n_theta
    rows = {"s_tilde": out.s_tilde, "x1d": out.x1d, "lamd": out.lam_d,
            "theta_norm": ca.sqrt(ca.dot(out.Theta_next, out.Theta_next)) if nth
            else ca.SX(0.0),
            "Xi": ca.vec(out.Xi.T) if nth else ca.SX(0, 1),
            "ratio_nominal": out.ratio_nominal, "det_nominal": out.det_nominal}
    y = ca.vertcat(*[rows[k] for k in lay.sizes])
    tau, Theta_next = out.tau, out.Theta_next if nth else ca.SX(0, 1)
    tau, Theta_next, y = ca.cse([ca.densify(tau), ca.densify(Theta_next), ca.densify(y)])
    return ca.Function("controller", [t, meas, Theta, theta], [tau, Theta_next, y],
                       ["t", "meas", "state", "theta"], ["tau", "state_next", "y"])


def _contact_graph(setup: Setup, verbose: bool) -> Any:
    """The contact controller in the controller function's signature (module doc): one call
    of :func:`sim.loop.compiled.contact.contact_function` on the split measurement, the log
    row from its outputs (||Theta_next|| from the weights of z_next)."""
    cf = contact_fn.contact_function(setup, verbose=verbose)
    lay = controller_layout(setup)
    t, meas = ca.SX.sym("t"), ca.SX.sym("meas", lay.n_meas)
    z, theta = ca.SX.sym("state", lay.n_state), ca.SX.sym("theta", cf.F.size1_in(7))
    o = np.cumsum([0, lay.nq, lay.n, lay.task_dim, lay.task_dim, lay.m])
    q, qdot_m, p, pdot, lam = (meas[o[i]:o[i + 1]] for i in range(5))
    out = cf.F(t=t, q=q, qdot_m=qdot_m, p=p, pdot=pdot, lam=lam, z=z, theta=theta)
    z_next, P = out["z_next"], cf.n_theta
    Theta_next = z_next[:P]
    rows = {"s_tilde": out["s_tilde"], "x1d": out["x1d"], "lamd": out["lam_d"],
            "theta_norm": ca.sqrt(ca.dot(Theta_next, Theta_next)) if P else ca.SX(0.0),
            "Xi": out["Xi"], "ratio_nominal": out["ratio"], "det_nominal": out["det"]}
    y = ca.vertcat(*[rows[k] for k in lay.sizes])
    tau, z_next, y = ca.cse([ca.densify(out["tau"]), ca.densify(z_next), ca.densify(y)])
    return ca.Function("controller", [t, meas, z, theta], [tau, z_next, y],
                       ["t", "meas", "state", "theta"], ["tau", "state_next", "y"])


def controller_key(setup: Setup) -> str:
    """What shapes the controller's graph, hashed with the source it is built from and the
    casadi version. Raises CompiledPathUnavailable for a controller it does not compile."""
    why = controller_unsupported(setup)
    if why is not None:
        raise CompiledPathUnavailable(f"not compiled: {why}")
    nominal = setup.nominal
    K = LawConstants.from_setup(setup)
    parts = (_VERSION, ca.CasadiMeta.version(), _SOURCE_HASH,
             model_key(nominal._vmodel, nominal._vee), K.structure(), nominal.nq,
             nominal.n_active, nominal.task_dim, nominal.planar,
             tuple(nominal._phi_signs) if nominal.planar else (),
             setup.constraint.m, setup.constraint.r,
             contact_fn.contact_structure(setup) if _contact(setup) else None)
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:24]


def _source_hash() -> str:
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in ("law.py", "period.py", "controller_fn.py", "kinematics.py"):
        h.update((here / name).read_bytes())
    # the laws' one source in control/ (law.py and contact.py evaluate it), and contact.py
    for path in dict.fromkeys((*law.SOURCES, *contact_fn.SOURCES)):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


_SOURCE_HASH = _source_hash()

#: controller functions built or loaded in this process, by :func:`controller_key`
_FUNCTIONS: dict[str, Any] = {}


def controller_function(setup: Setup, verbose: bool = True) -> tuple[Any, str]:
    """(the controller function of ``setup``'s structure, its key): from memory, from the
    disk cache (``controllers/``) or built now (and saved). Raises CompiledPathUnavailable."""
    key = controller_key(setup)
    F = _FUNCTIONS.get(key)
    if F is not None:
        return F, key
    path = cache_dir() / "controllers" / f"controller_{key}.casadi"
    if path.is_file():
        try:
            F = ca.Function.load(str(path))
        except RuntimeError:  # a truncated or foreign file: rebuild it
            F = None
    if F is None:
        F = build_controller_graph(setup, verbose)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        F.save(str(tmp))
        tmp.replace(path)
    _FUNCTIONS[key] = F
    return F, key


class CompiledController:
    """A setup's controller as its structure's compiled function (VM or generated C) at the
    setup's numbers, called through CasADi's buffer interface (no DM conversions).

    ``step(t, q, qdot_m, p, pdot, lam)`` returns tau (a view, valid until the next call) and
    advances the state (the weights Theta; the contact controller's z); ``y`` holds the last
    call's log row (:class:`ControllerLayout`)."""

    def __init__(self, setup: Setup, codegen: bool = False, verbose: bool = True) -> None:
        F, key = controller_function(setup, verbose)
        if codegen:
            F = _C_FUNCTIONS.get(key) or _controller_c(F, key, verbose)
            _C_FUNCTIONS[key] = F
        self.codegen = codegen
        self.key = key
        self.layout = lay = controller_layout(setup)
        self.theta = controller_numbers(setup)
        self._t = np.zeros(1)
        self._meas = np.zeros(lay.n_meas)
        if _contact(setup):  # z = [Theta0, xi = 0, mu0, c' = 0]
            state0 = contact_fn.initial_state(setup)
        else:
            state0 = np.asarray(getattr(setup.controller, "_Theta0", np.zeros(0)), dtype=float)
        self.state0 = state0.ravel().copy()
        self.state = self.state0.copy()
        self._state_next = np.zeros(lay.n_state)
        self.tau = np.zeros(lay.n)
        self.y = np.zeros(lay.ny)
        self._buf, self._eval = F.buffer()
        for i, a in enumerate((self._t, self._meas, self.state, self.theta)):
            self._buf.set_arg(i, a.data)
        for i, a in enumerate((self.tau, self._state_next, self.y)):
            self._buf.set_res(i, a.data)
        o = np.cumsum([0, lay.nq, lay.n, lay.task_dim, lay.task_dim, lay.m])
        self._cuts = [slice(int(o[i]), int(o[i + 1])) for i in range(5)]

    def reset(self) -> None:
        """The state back to its start (as the controller's ``reset``): Theta0, and for the
        contact controller xi = 0, mu_hat = mu0, c' = 0."""
        self.state[:] = self.state0

    def step(self, t: float, q: np.ndarray, qdot_m: np.ndarray, p: np.ndarray,
             pdot: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """tau [N m] of this sample (eq. 23); the state advanced by dt (eq. 22; the contact
        controller's xi, mu_hat and c' too)."""
        self._t[0] = t
        c, mv = self._cuts, self._meas
        mv[c[0]], mv[c[1]], mv[c[2]], mv[c[3]], mv[c[4]] = q, qdot_m, p, pdot, lam
        self._eval()
        self.state[:] = self._state_next
        return self.tau


#: generated-C controller functions of this process, by key
_C_FUNCTIONS: dict[str, Any] = {}


def _controller_c(F: Any, key: str, verbose: bool) -> Any:
    """``F`` as generated C (``cc -O3``), compiled once per structure and cached on disk
    beside the periods (:func:`sim.loop.compiled.native.compile_c`)."""
    import time

    from pin_dem.sim.loop.compiled.native import _FLAGS_TAG, compile_c

    # the library compile_c writes (its name carries the compiler flags' tag)
    new = not (cache_dir() / "periods" / f"{F.name()}_{key}_{_FLAGS_TAG}.so").is_file()
    t0 = time.perf_counter()
    out = compile_c(F, False, key)
    if new and verbose:
        import sys

        print(f"pin-dem: compiled the controller to C in {time.perf_counter() - t0:.1f} s "
              f"(once per robot structure and controller kind, cached in "
              f"{cache_dir() / 'periods'})", file=sys.stderr)
    return out

