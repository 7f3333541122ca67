"""control: constraint models, reduced-order model, neural network, adaptive law, H-infinity
gain design and the adaptive neural-network H-infinity controller of the paper (sections 2.2,
2.3 and 3), with baselines.

Installed as ``pin_dem.control``, unrelated to python-control's ``control`` (never imported).
"""

from pin_dem.control.adaptive_law import AdaptiveLaw, AdaptiveLawError
from pin_dem.control.baselines import ModelBasedHinfController, PDForceController
from pin_dem.control.constraints import (
                          CircleConstraint,
                          Constraint,
                          GenericConstraint,
                          LineConstraint,
                          PlaneConstraint,
                          PositionConstraint,
)
from pin_dem.control.contact_controller import ContactController, ContactGains
from pin_dem.control.controller import ConstrainedController, Controller, LawGains
from pin_dem.control.gains import (
                          HinfGains,
                          chen_residual,
                          design_gains,
                          paper_weight,
                          riccati_residual,
                          weights_from_gains,
)
from pin_dem.control.hinf_controller import (
                          VARIANTS,
                          AdaptiveNNHinfController,
                          HinfController,
                          input_map,
)
from pin_dem.control.measurement import Measurement
from pin_dem.control.network import NetworkConfigError, NeuralNetwork
from pin_dem.control.performance import CriterionReport, estimate_theta_star, performance_criterion
from pin_dem.control.reduced_model import (
                          E_u,
                          F_a,
                          PassiveElimination,
                          ReducedOrderModel,
                          eliminate_passive,
                          reduced_order_model,
                          tracking_errors,
)
from pin_dem.control.reference import QuinticReference, Reference, quintic

__all__ = [
    "AdaptiveLaw", "AdaptiveLawError", "AdaptiveNNHinfController", "CircleConstraint",
    "ConstrainedController", "Constraint", "ContactController", "ContactGains", "Controller",
    "CriterionReport", "E_u", "F_a",
    "GenericConstraint", "HinfController", "HinfGains", "LawGains", "LineConstraint",
    "Measurement", "ModelBasedHinfController", "NetworkConfigError", "NeuralNetwork",
    "PDForceController", "PassiveElimination", "PlaneConstraint", "PositionConstraint",
    "QuinticReference",
    "ReducedOrderModel", "Reference", "VARIANTS", "chen_residual", "design_gains",
    "eliminate_passive", "estimate_theta_star", "input_map", "paper_weight",
    "performance_criterion", "quintic", "reduced_order_model", "riccati_residual",
    "tracking_errors", "weights_from_gains",
]
