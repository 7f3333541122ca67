"""Z-Y-X Euler angles ``[yaw, pitch, roll]`` with ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

This is the convention of Pinocchio's ``JointModelSphericalZYX`` (the DEM's passive root) and
of the end-effector orientation in the spatial task vector. It is singular at
``pitch = +-pi/2`` (gimbal lock), where :func:`rate_matrix` is not invertible.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def rotation_to_zyx(R: Array) -> Array:
    """ZYX angles [rad] of a rotation matrix, yaw and roll in (-pi, pi], pitch in [-pi/2, pi/2]."""
    (r00, _, _), (r10, _, _), (r20, r21, r22) = np.asarray(R).tolist()  # scalar math
    return np.array((math.atan2(r10, r00), math.atan2(-r20, math.hypot(r21, r22)),
                     math.atan2(r21, r22)))


def zyx_to_rotation(angles: Array) -> Array:
    """Rotation matrix of ZYX angles [rad]."""
    cy, sy = np.cos(angles[0]), np.sin(angles[0])
    cp, sp = np.cos(angles[1]), np.sin(angles[1])
    cr, sr = np.cos(angles[2]), np.sin(angles[2])
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def rate_matrix(angles: Array) -> Array:
    """E(angles) with world angular velocity ``omega = E @ d(angles)/dt``.

    ``omega = yaw_dot e_z + pitch_dot Rz e_y + roll_dot Rz Ry e_x``.
    """
    y, p = float(angles[0]), float(angles[1])
    cy, sy, cp, sp = math.cos(y), math.sin(y), math.cos(p), math.sin(p)
    return np.array([[0.0, -sy, cy * cp], [0.0, cy, sy * cp], [1.0, 0.0, -sp]])


def rate_matrix_inverse(angles: Array) -> Array:
    """E(angles)^{-1} in closed form (d(angles)/dt = E^{-1} omega); singular at cos(pitch) = 0.

    From the rows of E: pitch_dot = -sy wx + cy wy, cp roll_dot = cy wx + sy wy,
    yaw_dot = wz + sp roll_dot.
    """
    y, p = float(angles[0]), float(angles[1])
    cy, sy, cp, sp = math.cos(y), math.sin(y), math.cos(p), math.sin(p)
    return np.array([[sp * cy / cp, sp * sy / cp, 1.0], [-sy, cy, 0.0],
                     [cy / cp, sy / cp, 0.0]])


def rate_matrix_dot(angles: Array, rates: Array) -> Array:
    """Time derivative of :func:`rate_matrix` along ``rates = d(angles)/dt``."""
    cy, sy = np.cos(angles[0]), np.sin(angles[0])
    cp, sp = np.cos(angles[1]), np.sin(angles[1])
    dy, dp = rates[0], rates[1]
    return np.array(
        [
            [0.0, -cy * dy, -sy * cp * dy - cy * sp * dp],
            [0.0, -sy * dy, cy * cp * dy - sy * sp * dp],
            [0.0, 0.0, -cp * dp],
        ]
    )
