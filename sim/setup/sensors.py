"""Sensor and actuator realism between the plant and the controller (``[sensor]`` keys).

A small object the closed loop applies to every sample when the scenario asks for it
(:class:`sim.setup.sections.SensorConfig`): Gaussian noise on q, qdot_m and lambda (seeded by the
scenario's ``seed``), a measurement delay of whole control periods (the first sample is
repeated until the delay has passed) and a saturation of the applied torque per joint. The
log records the true state and the *applied* (saturated) torque.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from pin_dem.errors import ScenarioError
from pin_dem.sim.plants.base import PlantOutput
from pin_dem.sim.setup.scenario import SensorConfig

Array = NDArray[np.float64]

Reading = tuple[Array, Array, Array, Array, Array]  # q_dem, qdot_m, p, pdot, lambda


class Sensors:
    """Noise, delay and saturation of ``cfg`` for a robot with ``n`` active joints."""

    def __init__(self, cfg: SensorConfig, n: int, seed: int = 0) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        if cfg.torque_limit and len(cfg.torque_limit) != n:
            raise ScenarioError("sensor.torque_limit", f"needs {n} entries (one per active "
                                f"joint), got {len(cfg.torque_limit)}")
        self.limit = np.asarray(cfg.torque_limit, dtype=float) if cfg.torque_limit else None
        self._buffer: deque[Reading] = deque(maxlen=cfg.delay_periods + 1)

    def measure(self, out: PlantOutput) -> Reading:
        """What the controller reads at this sample (noisy, then delayed)."""
        c, rng = self.cfg, self.rng
        q, qd, lam = out.q_dem.copy(), out.qdot_m.copy(), out.lam.copy()
        if c.noise_q:
            q += rng.normal(0.0, c.noise_q, q.shape)
        if c.noise_qdot:
            qd += rng.normal(0.0, c.noise_qdot, qd.shape)
        if c.noise_lambda:
            lam += rng.normal(0.0, c.noise_lambda, lam.shape)
        self._buffer.append((q, qd, out.p.copy(), out.pdot.copy(), lam))
        return self._buffer[0]  # the oldest kept: delay_periods samples ago (or the first)

    def saturate(self, tau: Array) -> Array:
        """The torque the joints can apply: ``clip(tau, -limit, limit)``."""
        if self.limit is None:
            return tau
        return np.clip(tau, -self.limit, self.limit)


def noise_sequence(cfg: SensorConfig, nq: int, n: int, m: int, samples: int,
                   seed: int = 0) -> Array:
    """The noise :meth:`Sensors.measure` adds over ``samples`` samples, drawn ahead (the
    compiled loop's input): (samples, nq + n + m) columns [on q, on qdot_m, on lambda].

    The same stream as ``Sensors(cfg, n, seed)``: per sample the active blocks in the order
    q, qdot_m, lambda, each ``normal(0, sigma)`` = ``sigma * standard_normal`` (numpy's
    Generator, bitwise; tested against the Python loop)."""
    blocks = [(0, nq, cfg.noise_q), (nq, n, cfg.noise_qdot), (nq + n, m, cfg.noise_lambda)]
    active = [(o, k, sigma) for o, k, sigma in blocks if sigma]
    if not active:
        return np.zeros((samples, nq + n + m))
    Z = np.random.default_rng(seed).standard_normal((samples, sum(k for _, k, _ in active)))
    # sigma * z in place, the row of sigmas over the columns repeated for every sample (the
    # same products as a broadcast row, in one contiguous pass)
    row = np.concatenate([np.full(k, float(sigma)) for _, k, sigma in active])
    Z.reshape(-1)[:] *= np.tile(row, samples)
    if len(active) == len(blocks):  # every block drawn: the columns are W's own
        return Z
    W = np.zeros((samples, nq + n + m))
    c = 0
    for o, k, _ in active:
        W[:, o:o + k] = Z[:, c:c + k]
        c += k
    return W
