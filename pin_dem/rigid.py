"""Pinocchio-backed rigid multibody model: the joint-space queries shared by DEM and SM.

Gravity is zero (the SM floats; its DEM lives in the centre-of-mass frame). One Pinocchio
``Data`` is created per model and reused by every query.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree
from numpy.typing import ArrayLike, NDArray

from . import linalg
from .description import Chain
from .errors import DimensionError, InvalidModelError
from .lock import lock_joints
from .urdf_io import chain_from_urdf, chain_to_urdf, read_xml

Array = NDArray[np.float64]


#: models parsed in this process by (URDF text, root joint), each handed out as a copy: the
#: nominal model of a campaign is parsed once, not once per trial
_PARSED: dict[tuple[str, str | None], pin.Model] = {}
#: root joints known by their name alone (no axis or other parameter), and None (no root)
_PLAIN_ROOTS = frozenset((None, "JointModelRX", "JointModelRY", "JointModelRZ",
                          "JointModelSphericalZYX", "JointModelSpherical",
                          "JointModelFreeFlyer", "JointModelPlanar"))


def parsed_model(urdf: str, root: pin.JointModel | None) -> pin.Model:
    """A copy of Pinocchio's model of URDF text (``root`` joint added; None: the root link
    fixed to the universe), gravity zero, parsed once per text and root."""
    name = None if root is None else root.shortname()
    key = (urdf, name)
    got = _PARSED.get(key) if name in _PLAIN_ROOTS else None
    if got is None:
        try:
            got = pin.buildModelFromXML(urdf) if root is None \
                else pin.buildModelFromXML(urdf, root)
        except Exception as exc:  # Pinocchio's own parser errors, wrapped at the boundary
            raise InvalidModelError("URDF", f"Pinocchio could not load it: {exc}") from exc
        got.gravity.linear[:] = 0.0
        if name not in _PLAIN_ROOTS:  # a root with parameters (an axis...): not by name
            return got
        if len(_PARSED) >= 32:  # the texts of a campaign's perturbed plants: one each
            _PARSED.clear()
        _PARSED[key] = got
    return pin.Model(got)  # a copy: the caller may change its own


def build_pinocchio_model(urdf: str, root: pin.JointModel) -> pin.Model:
    """Load URDF text with Pinocchio, adding ``root`` as the root joint; gravity zero."""
    return parsed_model(urdf, root)


#: strictly lower-triangle indices by size, shared read-only (a model per campaign trial)
_TRIL: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}


def _tril_indices(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``np.tril_indices(n, -1)``, computed once per ``n`` (read-only arrays)."""
    got = _TRIL.get(n)
    if got is None:
        i, j = np.tril_indices(n, -1)
        i.setflags(write=False)
        j.setflags(write=False)
        got = _TRIL[n] = (i, j)
    return got


#: B_tau by (nv, n), shared read-only
_B_TAU: dict[tuple[int, int], Array] = {}


def _input_matrix(nv: int, n: int) -> Array:
    """``[0; I_n]`` (nv x n), read-only, built once per size."""
    got = _B_TAU.get((nv, n))
    if got is None:
        got = np.zeros((nv, n))
        got[nv - n:, :] = np.eye(n)
        got.setflags(write=False)
        _B_TAU[(nv, n)] = got
    return got


class RigidModel:
    """A chain loaded in Pinocchio with a given root joint.

    Attributes:
        chain: the validated :class:`Chain` description (from yourdfpy).
        urdf: the URDF text Pinocchio loaded.
        model, data: Pinocchio model and its (reused) data.
        ee_frame: Pinocchio frame id of the end-effector.
    """

    def __init__(self, chain: Chain, root: pin.JointModel, urdf: str | None = None) -> None:
        self.chain = chain
        self.urdf = chain_to_urdf(chain) if urdf is None else urdf
        self.model = build_pinocchio_model(self.urdf, root)
        self.data = pin.Data(self.model)  # model.createData(), without its Python wrapper
        #: model/data for the velocity-dependent algorithms (Coriolis matrix, Jacobian time
        #: variation, ABA derivatives); the spatial DEM swaps in a twin (see ``pin_dem.dem``)
        self._vmodel, self._vdata = self.model, self.data
        if not self.model.existFrame(chain.ee_name):
            raise InvalidModelError(chain.ee_name, "end-effector frame missing in Pinocchio model")
        self.ee_frame = self.model.getFrameId(chain.ee_name)
        self.nq = int(self.model.nq)
        self.nv = int(self.model.nv)
        self.n_active = chain.n
        self.n_base = self.nv - chain.n
        #: input matrix B_tau = [0; I_n] of eq. (1): torques act on the active joints only
        self.B_tau = _input_matrix(self.nv, self.n_active)
        self._tril = _tril_indices(self.nv)

    # ----------------------------------------------------------------- construction helpers
    @staticmethod
    def _read(source: str | os.PathLike[str] | Chain, ee: str | None,
              lock: Mapping[str, float] | None = None) -> tuple[Chain, str | None]:
        if isinstance(source, Chain):
            return source, None
        chain = chain_from_urdf(source, ee=ee, lock=lock)
        if lock:  # Pinocchio loads the URDF with those joints fixed
            return chain, etree.tostring(lock_joints(read_xml(source), lock), encoding="unicode")
        text = str(source)
        urdf = text if text.lstrip().startswith("<") else Path(text).read_text()
        return chain, urdf

    # ----------------------------------------------------------------------- validation
    def _q(self, q: ArrayLike) -> Array:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise DimensionError("q", (self.nq,), arr.shape)
        return arr

    def _v(self, v: ArrayLike, name: str = "v") -> Array:
        arr = np.asarray(v, dtype=float)
        if arr.shape != (self.nv,):
            raise DimensionError(name, (self.nv,), arr.shape)
        return arr

    def tau_full(self, tau: ArrayLike) -> Array:
        """Generalized force ``B_tau tau`` [N m] from active-joint torques (eq. 1)."""
        t = np.asarray(tau, dtype=float)
        if t.shape == (self.nv,):
            return t
        if t.shape != (self.n_active,):
            raise DimensionError("tau", (self.n_active,), t.shape)
        full = np.zeros(self.nv)
        full[self.n_base:] = t  # B_tau tau without the product
        return full

    # -------------------------------------------------------------------- joint space
    def neutral(self) -> Array:
        """Neutral configuration (zero angles, identity base)."""
        return np.asarray(pin.neutral(self.model))

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space inertia matrix M(q) [kg m^2] (CRBA), symmetric."""
        M = pin.crba(self.model, self.data, self._q(q))  # a fresh copy, upper triangle set
        return linalg.symmetrize_upper(M, self._tril)

    def coriolis_matrix(self, q: ArrayLike, v: ArrayLike) -> Array:
        """Coriolis matrix C(q, v) with ``Mdot - 2C`` skew-symmetric (Pinocchio's)."""
        return np.array(pin.computeCoriolisMatrix(self._vmodel, self._vdata, self._q(q),
                                                  self._v(v)))

    def forward_dynamics(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike) -> Array:
        """Joint accelerations [rad/s^2] (ABA) under ``tau`` (active torques or full nv)."""
        return np.array(pin.aba(self.model, self.data, self._q(q), self._v(v),
                                self.tau_full(tau)))

    def inverse_dynamics(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> Array:
        """Generalized forces M a + C v (RNEA) [N m]; zero gravity."""
        return np.array(pin.rnea(self.model, self.data, self._q(q), self._v(v),
                                 self._v(a, "a")))

    def forward_dynamics_derivatives(
        self, q: ArrayLike, v: ArrayLike, tau: ArrayLike
    ) -> tuple[Array, Array, Array]:
        """Analytic ``(d qddot/dq, d qddot/dv, d qddot/dtau)`` (Pinocchio ABA derivatives).

        Derivatives w.r.t. q are taken in the tangent space (``pin.integrate``), which for
        revolute and spherical-ZYX joints is the ordinary partial derivative.
        """
        dq, dv, dtau = pin.computeABADerivatives(
            self._vmodel, self._vdata, self._q(q), self._v(v), self.tau_full(tau)
        )
        Minv = linalg.symmetrize_upper(np.array(dtau), self._tril)
        return np.array(dq), np.array(dv), Minv

    def ee_placement(self, q: ArrayLike) -> pin.SE3:
        """Placement oMf of the end-effector frame in the inertial frame."""
        pin.framesForwardKinematics(self.model, self.data, self._q(q))
        return self.data.oMf[self.ee_frame].copy()

    def kinetic_energy(self, q: ArrayLike, v: ArrayLike) -> float:
        """Kinetic energy 1/2 v^T M v [J]."""
        return float(pin.computeKineticEnergy(self.model, self.data, self._q(q), self._v(v)))
