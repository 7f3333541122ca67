"""Holonomic task-space constraints phi(p_a) = 0 and their partitions, eqs. (4)-(6)."""

from pin_dem.control.constraints.base import Constraint
from pin_dem.control.constraints.circle import CircleConstraint
from pin_dem.control.constraints.embedded import PositionConstraint
from pin_dem.control.constraints.generic import GenericConstraint
from pin_dem.control.constraints.hyperplane import LineConstraint, PlaneConstraint

__all__ = ["Constraint", "LineConstraint", "PlaneConstraint", "CircleConstraint",
           "GenericConstraint", "PositionConstraint"]
