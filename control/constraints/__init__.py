"""Holonomic task-space constraints phi(p_a) = 0 and their partitions, eqs. (4)-(6)."""

from .base import Constraint
from .circle import CircleConstraint
from .embedded import PositionConstraint
from .generic import GenericConstraint
from .hyperplane import LineConstraint, PlaneConstraint

__all__ = ["Constraint", "LineConstraint", "PlaneConstraint", "CircleConstraint",
           "GenericConstraint", "PositionConstraint"]
