"""The controller's sections of a scenario: ``[controller]`` (kind and gains, with the contact
controller's additions in ``[controller.contact]``), ``[network]`` (the fixed hidden layer) and
``[task]`` (task coordinates of arms with more than three joints)."""

from __future__ import annotations

from dataclasses import dataclass, field

from pin_dem.errors import ScenarioError
from pin_dem.sim.setup.validate import positive


@dataclass(frozen=True)
class ContactLawConfig:
    """The additions of the contact controller (``[controller] kind = "contact"``), see
    :mod:`control.contact_controller`; the paper's p, k0, k_lambda, Z_inv, M_theta and the
    network stay in ``[controller]`` and ``[network]``."""

    k_i: float = 20.0  # [1/s] force integral gain
    integral_max: float = 0.05  # [multiplier units] bound on the force integral (anti-windup)
    lambda_min: float = 2e-3  # [multiplier units] push floor held from the first sample
    k_n: float = 100.0  # [multiplier units / unit of phi] extra push when off the surface
    d_n: float = 10.0  # [multiplier units s / unit of phi] damping of the normal motion
    mu0: float = 0.0  # initial friction estimate mu_hat
    gamma_mu: float = 2.0e4  # adaptation rate of mu_hat (0: fixed at mu0)
    mu_max: float = 1.5  # bound of mu_hat
    slip_speed: float = 2e-3  # [m/s] smoothing speed of the sliding direction
    coupled: bool = True  # input map J~ and nominal model term (false: the paper's J_bar_aa)
    consistent: bool = True  # tangential terms through M~ L (L^T M~ L)^-1 (false: T s~2)
    com: bool = True  # predict the centre of mass's motion from the measured lambda
    network: bool = True  # the paper's network and adaptive law on top of the model term

    def validate(self, key: str) -> None:
        for name in ("k_i", "integral_max", "lambda_min", "k_n", "d_n", "mu0", "gamma_mu",
                     "mu_max"):
            if getattr(self, name) < 0:
                raise ScenarioError(f"{key}.{name}", "must be >= 0")
        positive(f"{key}.slip_speed", self.slip_speed)
        if self.mu0 > self.mu_max:
            raise ScenarioError(f"{key}.mu0", f"must be at most mu_max = {self.mu_max}")


@dataclass(frozen=True)
class ControllerConfig:
    """Controller kind and gains (section 4 values by default)."""

    kind: str = "adaptive_hinf"  # adaptive_hinf | hinf_no_nn | model_based | pd_force | contact
    variant: str = "paper"  # paper | coupled (input map, see control docs)
    gamma: float = 2.0  # attenuation level
    p: float = 1.5  # [1/s] error filter, eq. (9)
    k0: float = 55.0  # position gain, eq. (19)
    k_lambda: float = 0.5  # force gain, eq. (20)
    k0_held: tuple[float, ...] = ()  # [N m s/rad] k0 on the held rows, one or one per row
    Z_inv: float = 1.0  # adaptation rate Z^{-1} (Z = I / Z_inv), eq. (22)
    M_theta: float = 50.0  # bound on ||Theta||, eq. (22)
    theta0: float = 0.0  # initial value of every weight
    kp: float = 100.0  # PD baseline stiffness [N/m]
    kd: float = 20.0  # PD baseline damping [N s/m]
    contact: ContactLawConfig = field(default_factory=ContactLawConfig)

    def validate(self, key: str) -> None:
        kinds = ("adaptive_hinf", "hinf_no_nn", "model_based", "pd_force", "contact")
        if self.kind not in kinds:
            raise ScenarioError(f"{key}.kind", f"must be one of {kinds}, got {self.kind!r}")
        if self.variant not in ("paper", "coupled"):
            raise ScenarioError(f"{key}.variant", "must be 'paper' or 'coupled'")
        for name in ("gamma", "p", "k0", "Z_inv", "M_theta"):
            positive(f"{key}.{name}", getattr(self, name))
        if self.k_lambda < 0:
            raise ScenarioError(f"{key}.k_lambda", "must be >= 0")
        if any(not k > 0 for k in self.k0_held):
            raise ScenarioError(f"{key}.k0_held", "must be positive (empty: k0)")


@dataclass(frozen=True)
class NetworkConfig:
    """Fixed hidden layer of every output network, eq. (11) (paper values by default): one
    weight row for every neuron (``input_weights``; empty: the paper's row for n joints, +1 on
    q_m and qdot_m and -1 on the 3 n reference inputs, section 4) or a row per neuron
    (``input_weight_rows``), each times ``input_scale`` entry by entry."""

    biases: tuple[float, ...] = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
    input_weights: tuple[float, ...] = ()
    input_weight_rows: tuple[tuple[float, ...], ...] = ()  # one row of 5 n per neuron
    input_scale: tuple[float, ...] = ()  # 5 n factors on x_e (default: all 1)

    def validate(self, key: str) -> None:
        if not self.biases:
            raise ScenarioError(f"{key}.biases", "need at least one hidden neuron")
        if self.input_weight_rows:
            if len(self.input_weight_rows) != len(self.biases):
                raise ScenarioError(f"{key}.input_weight_rows", f"needs one row per neuron "
                                    f"({len(self.biases)} biases), got "
                                    f"{len(self.input_weight_rows)}")
            if len({len(r) for r in self.input_weight_rows}) != 1:
                raise ScenarioError(f"{key}.input_weight_rows", "rows differ in length")


@dataclass(frozen=True)
class TaskConfig:
    """Task coordinates p = [p_u; p_a] for arms with more than three joints
    (:mod:`pin_dem.task_coords`; empty: the default for the number of joints)."""

    controlled: tuple[str, ...] = ()  # end-effector coordinates of p_a (x y z yaw pitch roll)
    extra: tuple[str, ...] = ()  # active joints completing p_a (n - 6 of them for n >= 7)
