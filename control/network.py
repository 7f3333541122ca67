r"""Fixed-hidden-layer neural networks H(x_e, Theta) = Xi(x_e) Theta, eqs. (11)-(14).

``n`` single-output networks, one per controlled task variable:

.. math::
    H_k(x_e, \Theta_k) = \sum_{i=1}^{p_k} \theta_{ki}\,
        \tanh\Big(\sum_{j=1}^{q} w^k_{ij} x_{e,j} + b^k_i\Big) = \xi_k^T \Theta_k
                                                                        \quad (11)

    H = \mathrm{blockdiag}(\xi_1^T, \dots, \xi_n^T)\,\Theta = \Xi\,\Theta
                                                                        \quad (12)

with the input of eq. (14), ``x_e = [q_m, qdot_m, p_a^d, pdot_a^d, pddot_a^d]`` (size
q = 5 n for n active joints): no base or passive-variable data. The hidden weights ``W_k``
(p_k x q) and biases ``b_k`` (p_k) are fixed by the designer; only Theta is adapted.

The equations are evaluated by :mod:`control.hinf_law` (:func:`~control.hinf_law.regressor`,
:func:`~control.hinf_law.network_input`), the law's one source; this module holds the
designer's hidden layer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem.control import hinf_law
from pin_dem.control.xp import NUMPY
from pin_dem.errors import DimensionError, PinDemError

Array = NDArray[np.float64]

PAPER_BIASES = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)                     # section 4
PAPER_INPUT_WEIGHTS = (1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0)


class NetworkConfigError(PinDemError, ValueError):
    """Hidden-layer weights or biases are inconsistent or non-finite."""


@dataclass(frozen=True)
class NeuralNetwork:
    """``n`` single-output tanh networks sharing the input x_e (eqs. 11-12).

    Attributes:
        weights: per output k, the hidden weights W_k of shape (p_k, q).
        biases: per output k, the hidden biases b_k of shape (p_k,).
    """

    weights: tuple[Array, ...]
    biases: tuple[Array, ...]
    n: int = field(init=False)
    q: int = field(init=False)
    sizes: tuple[int, ...] = field(init=False)
    offsets: tuple[int, ...] = field(init=False)
    _W: Array = field(init=False, repr=False)
    _b: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if len(self.weights) == 0 or len(self.weights) != len(self.biases):
            raise NetworkConfigError(
                f"need one (W_k, b_k) pair per output, got {len(self.weights)} weights and "
                f"{len(self.biases)} biases")
        Ws, bs = [], []
        q: int | None = None
        for k, (W, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            W = np.array(W, dtype=float, ndmin=2)
            b = np.array(b, dtype=float).reshape(-1)
            if q is None:
                q = W.shape[1]
            if W.shape[1] != q:
                raise DimensionError(f"weights[{k}]", (W.shape[0], q), W.shape)
            if b.shape != (W.shape[0],):
                raise DimensionError(f"biases[{k}]", (W.shape[0],), b.shape)
            if not (np.all(np.isfinite(W)) and np.all(np.isfinite(b))):
                raise NetworkConfigError(f"output {k}: non-finite hidden weights or biases")
            W.setflags(write=False)
            b.setflags(write=False)
            Ws.append(W)
            bs.append(b)
        assert q is not None  # at least one output (checked above)
        sizes = tuple(W.shape[0] for W in Ws)
        object.__setattr__(self, "weights", tuple(Ws))
        object.__setattr__(self, "biases", tuple(bs))
        object.__setattr__(self, "n", len(Ws))
        object.__setattr__(self, "q", int(q))
        object.__setattr__(self, "sizes", sizes)
        object.__setattr__(self, "offsets", tuple(int(o) for o in np.cumsum((0,) + sizes)))
        # stacked hidden layer: one matrix product evaluates every neuron of every output
        W_all = np.vstack(Ws)
        b_all = np.concatenate(bs)
        W_all.setflags(write=False)
        b_all.setflags(write=False)
        object.__setattr__(self, "_W", W_all)
        object.__setattr__(self, "_b", b_all)

    # ---- constructors ------------------------------------------------------------------
    @classmethod
    def uniform(cls, n: int, input_weights: ArrayLike, biases: ArrayLike) -> NeuralNetwork:
        """Every output has the same hidden layer: every neuron i gets the weight row
        ``input_weights`` (length q) and bias ``biases[i]``.
        """
        w = np.asarray(input_weights, dtype=float).reshape(-1)
        b = np.asarray(biases, dtype=float).reshape(-1)
        if n < 1:
            raise NetworkConfigError(f"n must be >= 1, got {n}")
        W = np.tile(w, (b.size, 1))
        return cls(weights=tuple(W for _ in range(n)), biases=tuple(b for _ in range(n)))

    @classmethod
    def paper_default(cls, n: int = 2) -> NeuralNetwork:
        """Section 4: p_k = 7 neurons, b_k = [-3 -2 -1 0 1 2 3] and, for every neuron, the
        input weights [1 1 1 1 -1 -1 -1 -1 -1 -1] (q = 10 for n = 2): +1 on q_m and qdot_m
        (the first 2 n inputs of eq. 14), -1 on the 3 n reference inputs, for any n.
        """
        if n < 1:
            raise NetworkConfigError(f"n must be >= 1, got {n}")
        q = 5 * n
        if n == 2:
            w = np.array(PAPER_INPUT_WEIGHTS)
        else:  # same pattern: +1 on [q_m, qdot_m], -1 on [p_a^d, pdot_a^d, pddot_a^d]
            w = -np.ones(q)
            w[: 2 * n] = 1.0
        return cls.uniform(n, w, PAPER_BIASES)

    @classmethod
    def random(cls, n: int, q: int, sizes: Sequence[int] | int, scale: float = 1.0,
               seed: int = 0) -> NeuralNetwork:
        """Random Gaussian hidden layer (for experiments and tests), seeded."""
        rng = np.random.default_rng(seed)
        sz = [sizes] * n if isinstance(sizes, int) else list(sizes)
        if len(sz) != n:
            raise NetworkConfigError(f"need one size per output: n = {n}, got sizes {sz}")
        if any(not isinstance(p, (int, np.integer)) or p < 1 for p in sz):
            raise NetworkConfigError(f"sizes must be integers >= 1, got {sz}")
        return cls(weights=tuple(scale * rng.normal(size=(p, q)) for p in sz),
                   biases=tuple(scale * rng.normal(size=p) for p in sz))

    # ---- evaluation --------------------------------------------------------------------
    @property
    def n_params(self) -> int:
        """Total number of output weights, sum_k p_k (length of Theta)."""
        return self.offsets[-1]

    def new_Xi(self) -> Array:
        """A zero (n, sum p_k) buffer for :meth:`xi_into`."""
        return np.zeros((self.n, self.n_params))

    def xi_into(self, x_e: Array, Xi: Array, work: Array | None = None) -> Array:
        """Fill ``Xi`` (n, sum p_k) with blockdiag(xi_1^T, ..., xi_n^T), eq. (12)
        (:func:`control.hinf_law.regressor`); ``work`` is accepted for compatibility."""
        Xi[:] = hinf_law.regressor(NUMPY, self._W, self._b, self.offsets, x_e)
        return Xi

    def Xi(self, x_e: ArrayLike) -> Array:
        """Xi(x_e) (n, sum p_k), eq. (12); input checked."""
        x = np.asarray(x_e, dtype=float).reshape(-1)
        if x.shape != (self.q,):
            raise DimensionError("x_e", (self.q,), x.shape)
        return self.xi_into(x, self.new_Xi())

    def __call__(self, x_e: ArrayLike, Theta: ArrayLike) -> Array:
        """H(x_e, Theta) = Xi Theta (n,), eq. (12)."""
        th = np.asarray(Theta, dtype=float).reshape(-1)
        if th.shape != (self.n_params,):
            raise DimensionError("Theta", (self.n_params,), th.shape)
        return self.Xi(x_e) @ th


def network_input_into(x_e: Array, q_m: Array, qdot_m: Array, p_ad: Array, pdot_ad: Array,
                       pddot_ad: Array) -> Array:
    """Write x_e = [q_m, qdot_m, p_a^d, pdot_a^d, pddot_a^d] (eq. 14) into ``x_e``."""
    x_e[:] = hinf_law.network_input(NUMPY, q_m, qdot_m, p_ad, pdot_ad, pddot_ad)
    return x_e
