"""Neural network of eqs. (11)-(14) against a slow pure-Python twin of eq. (11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pin_dem.control.network import NetworkConfigError, NeuralNetwork, network_input_into
from pin_dem.errors import DimensionError

RNG = np.random.default_rng(7)


def _slow_H(net: NeuralNetwork, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Eq. (11) literally: H_k = sum_i theta_ki tanh(sum_j w_ij^k x_j + b_i^k)."""
    out, off = [], 0
    for W, b in zip(net.weights, net.biases, strict=True):
        hk = 0.0
        for i in range(W.shape[0]):
            hk += theta[off + i] * math.tanh(sum(W[i, j] * x[j] for j in range(W.shape[1])) + b[i])
        out.append(hk)
        off += W.shape[0]
    return np.array(out)


def test_paper_default_configuration() -> None:
    net = NeuralNetwork.paper_default(2)
    assert (net.n, net.q, net.sizes, net.n_params) == (2, 10, (7, 7), 14)
    for W, b in zip(net.weights, net.biases, strict=True):
        np.testing.assert_array_equal(b, [-3, -2, -1, 0, 1, 2, 3])
        np.testing.assert_array_equal(W, np.tile([1, 1, 1, 1, -1, -1, -1, -1, -1, -1], (7, 1)))


@pytest.mark.parametrize("n", [1, 3])
def test_paper_default_pattern_for_other_n(n: int) -> None:
    """+1 on q_m and qdot_m (first 2 n inputs), -1 on the 3 n reference inputs (eq. 14);
    n = 3 is the spatial scenario's [1]*6 + [-1]*9."""
    net = NeuralNetwork.paper_default(n)
    assert (net.n, net.q, net.sizes) == (n, 5 * n, (7,) * n)
    row = [1.0] * (2 * n) + [-1.0] * (3 * n)
    for W, b in zip(net.weights, net.biases, strict=True):
        np.testing.assert_array_equal(W, np.tile(row, (7, 1)))
        np.testing.assert_array_equal(b, [-3, -2, -1, 0, 1, 2, 3])
    with pytest.raises(NetworkConfigError):
        NeuralNetwork.paper_default(0)


@pytest.mark.parametrize("net", [NeuralNetwork.paper_default(2),
                                 NeuralNetwork.random(3, 15, [4, 6, 5], seed=3)],
                         ids=["paper", "random_ragged"])
def test_Xi_block_diagonal_matches_eq_11(net: NeuralNetwork) -> None:
    x = RNG.normal(size=net.q)
    th = RNG.normal(size=net.n_params)
    Xi = net.Xi(x)
    assert Xi.shape == (net.n, net.n_params)
    np.testing.assert_allclose(Xi @ th, _slow_H(net, x, th), rtol=0, atol=1e-13)
    o = net.offsets
    for k in range(net.n):  # zero outside the k-th block
        mask = np.ones(net.n_params, bool)
        mask[o[k]:o[k + 1]] = False
        assert np.all(Xi[k, mask] == 0.0)
    # preallocated path gives the same and reuses the buffer
    buf, work = net.new_Xi(), np.empty(net.n_params)
    out = net.xi_into(x, buf, work)
    assert out is buf
    np.testing.assert_array_equal(buf, Xi)


def test_input_vector_eq_14() -> None:
    x_e = np.empty(10)
    network_input_into(x_e, np.array([1., 2]), np.array([3., 4]), np.array([5., 6]),
                       np.array([7., 8]), np.array([9., 10]))
    np.testing.assert_array_equal(x_e, np.arange(1, 11))


def test_bad_shapes_raise() -> None:
    net = NeuralNetwork.paper_default(2)
    with pytest.raises(DimensionError):
        net.Xi(np.zeros(9))
    with pytest.raises(DimensionError):
        net(np.zeros(10), np.zeros(13))
    with pytest.raises(DimensionError):
        NeuralNetwork(weights=(np.zeros((3, 4)),), biases=(np.zeros(2),))
    with pytest.raises(DimensionError):
        NeuralNetwork(weights=(np.zeros((3, 4)), np.zeros((3, 5))), biases=(np.zeros(3),) * 2)
    with pytest.raises(NetworkConfigError):
        NeuralNetwork(weights=(np.full((2, 2), np.nan),), biases=(np.zeros(2),))
    with pytest.raises(NetworkConfigError):
        NeuralNetwork(weights=(), biases=())
