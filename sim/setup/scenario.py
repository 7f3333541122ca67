"""Scenarios as data: a TOML file loaded into frozen, validated dataclasses.

Unknown keys, wrong types and impossible values raise :class:`ScenarioError` naming the key
(``section.key``). Every field has an SI unit in its comment. See ``sim/scenarios/*.toml``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pin_dem.errors import ScenarioError, ScenarioFileError
from pin_dem.sim.setup.tolerances import TolerancesConfig
from pin_dem.sim.setup.tune_config import TuneConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"


#: lower bound of the log memory of one controller sample [bytes] (about 64 float64 columns
#: without the network regressor) and the most a run may preallocate [bytes]
LOG_BYTES_PER_SAMPLE = 64 * 8
MAX_LOG_BYTES = 4 * 2**30
#: the most plant steps per control period (sim.substeps)
MAX_SUBSTEPS = 1000


def _positive(key: str, value: float) -> None:
    if not value > 0:
        raise ScenarioError(key, f"must be positive, got {value!r}")


@dataclass(frozen=True)
class RobotConfig:
    """Which robot: a committed DEM URDF (name in ``urdf/`` or a path) and the plant kind."""

    dem: str = "uarm_dem"
    plant: str = "dem"  # "dem" (constrained DEM) or "sm" (free-floating SM)
    sm_base_mass: float = 5.0  # [kg] base mass of the SM the DEM stands for (plant = "sm")

    def validate(self, key: str) -> None:
        if self.plant not in PLANT_KINDS:
            raise ScenarioError(f"{key}.plant", f"must be one of {PLANT_KINDS}, got "
                                f"{self.plant!r}")
        _positive(f"{key}.sm_base_mass", self.sm_base_mass)


#: the plant kinds: constrained DEM, constrained free-floating SM, MuJoCo SM on a surface
PLANT_KINDS = ("dem", "sm", "mujoco")


@dataclass(frozen=True)
class MuJoCoConfig:
    """The MuJoCo plant (``[plant] kind = "mujoco"``): the SM on a one-sided, frictional,
    compliant surface. Defaults are MuJoCo's own where MuJoCo has one.

    ``solref = (timeconst [s], dampratio)`` and ``solimp = (d0, dwidth, width [m], midpoint,
    power)`` are MuJoCo's soft-contact parameters (the contact behaves as a mass-normalised
    spring-damper with time constant ``timeconst``); a smaller ``timeconst`` is a stiffer
    surface and needs ``timestep <= timeconst / 2``.
    """

    timestep: float = 1e-3  # [s] MuJoCo step, at most and dividing sim.dt_control
    integrator: str = "RK4"  # "RK4" or "implicitfast"
    ee_radius: float = 0.005  # [m] collision sphere on the end-effector
    friction: float = 0.0  # Coulomb coefficient (tangential), surface and sphere alike
    solref: tuple[float, ...] = (0.02, 1.0)  # (timeconst [s], dampratio)
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)  # MuJoCo default
    cone: str = "pyramidal"  # "pyramidal" or "elliptic" friction cone
    damping: float = 0.0  # [N m s/rad] joint damping of the active joints
    armature: float = 0.0  # [kg m^2] rotor inertia added to the active joints
    separation_tolerance: float = 2e-4  # [m] gap beyond which the run ends as contact lost
    slip_tolerance: float = 1e-4  # [m/s] tangential speed above which the contact slides
    arm_contacts: bool = False  # whether the links' own geometry may touch the surface

    def validate(self, key: str) -> None:
        for name in ("timestep", "ee_radius", "separation_tolerance", "slip_tolerance"):
            _positive(f"{key}.{name}", getattr(self, name))
        if self.integrator not in ("RK4", "implicitfast"):
            raise ScenarioError(f"{key}.integrator", "must be 'RK4' or 'implicitfast'")
        if self.cone not in ("pyramidal", "elliptic"):
            raise ScenarioError(f"{key}.cone", "must be 'pyramidal' or 'elliptic'")
        if self.friction < 0:
            raise ScenarioError(f"{key}.friction", "must be >= 0")
        if len(self.solref) != 2 or self.solref[0] <= 0 or self.solref[1] <= 0:
            raise ScenarioError(f"{key}.solref", "needs (timeconst > 0 [s], dampratio > 0)")
        if len(self.solimp) != 5 or not 0 < self.solimp[0] <= self.solimp[1] < 1:
            raise ScenarioError(f"{key}.solimp", "needs 5 entries (d0, dwidth, width, "
                                "midpoint, power) with 0 < d0 <= dwidth < 1")
        for name in ("damping", "armature"):
            if getattr(self, name) < 0:
                raise ScenarioError(f"{key}.{name}", "must be >= 0")


@dataclass(frozen=True)
class PlantConfig:
    """Which plant simulates the truth. ``kind = ""`` defers to ``robot.plant`` (the older
    key, kept working); when both are given they must agree.

    ``com_translation`` (DEM plant only): the DEM plant also carries the translation of the
    system's centre of mass, driven by the contact force (``m c'' = J_c^T lambda``, m the SM's
    total mass from :func:`pin_dem.dem_to_sm` with ``robot.sm_base_mass``), with the
    constraint on the inertial end-effector; it is then the free-floating SM exactly under
    contact. Off (default): the CoM is pinned at the origin (the motion relative to the CoM is
    still exact; the inertial end-effector misses the CoM's drift)."""

    kind: str = ""  # "dem" | "sm" | "mujoco"; "" = robot.plant
    com_translation: bool = False  # DEM plant: carry the CoM translation (m c'' = J_c^T lambda)
    mujoco: MuJoCoConfig = field(default_factory=MuJoCoConfig)

    def validate(self, key: str) -> None:
        if self.kind and self.kind not in PLANT_KINDS:
            raise ScenarioError(f"{key}.kind", f"must be one of {PLANT_KINDS}, got "
                                f"{self.kind!r}")
        if not isinstance(self.com_translation, bool):
            raise ScenarioError(f"{key}.com_translation", f"expected true or false, got "
                                f"{self.com_translation!r}")


@dataclass(frozen=True)
class UncertaintyConfig:
    """Multiplicative factors applied to the plant only (the paper's delta).

    ``mass``, ``inertia``, ``length`` and ``com`` act on every link; the optional per-link
    tuples ``link_*`` (one entry per body of the DEM chain, base body first; empty = all 1)
    multiply them link by link. ``link_length[i]`` scales the link vector leaving body i (the
    translation of joint i, or of the end-effector for the last body).
    """

    mass: float = 1.0
    inertia: float = 1.0
    length: float = 1.0
    com: float = 1.0
    link_mass: tuple[float, ...] = ()  # per-link factors on mass (one per DEM body, base first)
    link_inertia: tuple[float, ...] = ()  # per-link factors on inertia (one per DEM body)
    link_length: tuple[float, ...] = ()  # per-link factors on the link vector leaving each body
    link_com: tuple[float, ...] = ()  # per-link factors on com (one per DEM body)

    def validate(self, key: str) -> None:
        for name in ("mass", "inertia", "length", "com"):
            _positive(f"{key}.{name}", getattr(self, name))
        for name in ("link_mass", "link_inertia", "link_length", "link_com"):
            for i, v in enumerate(getattr(self, name)):
                _positive(f"{key}.{name}[{i}]", v)

    @property
    def nominal(self) -> bool:
        links = (self.link_mass, self.link_inertia, self.link_length, self.link_com)
        return (self.mass, self.inertia, self.length, self.com) == (1.0, 1.0, 1.0, 1.0) \
            and all(v == 1.0 for t in links for v in t)


@dataclass(frozen=True)
class InitialConfig:
    """Initial DEM state: ``q = [q_b, q_m]`` [rad], v [rad/s] (default at rest)."""

    q: tuple[float, ...] = ()
    v: tuple[float, ...] = ()

    def validate(self, key: str) -> None:
        if not self.q:
            raise ScenarioError(f"{key}.q", "initial configuration is required")


@dataclass(frozen=True)
class ConstraintConfig:
    """The contact constraint, through the initial end-effector position (or ``point``).

    kind = "line" (planar; ``normal`` of the line, paper: [-1, -1]), "plane" (spatial;
    ``normal``), "circle" (planar; ``radius`` [m], centre at the initial EE position minus
    ``radius`` times the unit ``normal``).

    Constraint uncertainty (the paper's Delta phi, Delta J_c): the real surface the plant
    holds differs from the nominal one the controller knows (J_c, L, sigma). The robot starts
    in contact with the real surface (Assumption 3), which is the nominal one turned by
    ``plant_tilt_rad`` about the start point (line only) and shifted by ``plant_offset_m``
    along the nominal unit normal; the controller's nominal surface passes ``plant_offset_m``
    behind the start point.
    """

    kind: str = "line"
    normal: tuple[float, ...] = (-1.0, -1.0)
    point: tuple[float, ...] = ()  # [m] a point of the line/plane; default: the initial EE
    x1_index: tuple[int, ...] = (0,)
    radius: float = 0.0  # [m], circle only
    plant_tilt_rad: float = 0.0  # [rad] real line turned about the start point (line only)
    plant_offset_m: float = 0.0  # [m] real surface shifted along +unit normal (line, plane)

    def validate(self, key: str) -> None:
        if self.kind not in ("line", "plane", "circle"):
            raise ScenarioError(f"{key}.kind", f"unknown constraint kind {self.kind!r}")
        if self.kind == "circle":
            _positive(f"{key}.radius", self.radius)
        if self.plant_tilt_rad != 0.0 and self.kind != "line":
            raise ScenarioError(f"{key}.plant_tilt_rad", "only a line can be tilted")
        if self.plant_offset_m != 0.0 and self.kind == "circle":
            raise ScenarioError(f"{key}.plant_offset_m", "not defined for a circle")
        if abs(self.plant_tilt_rad) >= 0.5 * math.pi:
            raise ScenarioError(f"{key}.plant_tilt_rad", "must be below pi/2 in size")


@dataclass(frozen=True)
class ContactConfig:
    """How the contact may act (Assumption 3 of the paper: the contact is maintained).

    The plants hold phi = 0 as an equality (a bilateral guide). ``unilateral = true`` makes a
    pulling contact a run outcome: the run stops with status ``contact_lost`` at the first
    sample where the multiplier ``lambda`` (positive = the surface pushes) falls below
    ``-pull_tolerance`` (multiplier units of phi; for the paper's ``J_c = [-1 -1]`` the contact
    force is ``sqrt(2) lambda`` [N]).
    """

    unilateral: bool = False  # a pulling multiplier ends the run (contact_lost)
    pull_tolerance: float = 0.0  # [multiplier units] lambda >= -pull_tolerance

    def validate(self, key: str) -> None:
        if self.pull_tolerance < 0:
            raise ScenarioError(f"{key}.pull_tolerance", "must be >= 0")


@dataclass(frozen=True)
class SensorConfig:
    """Sensor and actuator realism, off by default (:mod:`sim.setup.sensors`).

    Gaussian noise (standard deviations) on the measured joint angles q (every DEM coordinate,
    base attitude included) [rad], the active joint rates [rad/s] and the multiplier
    (multiplier units); the end-effector pose and rate (an external camera) stay exact. A torque
    limit per active joint [N m] saturates the applied torque (empty: none). A delay of
    ``delay_periods`` control periods on every measurement.
    """

    noise_q: float = 0.0  # [rad]
    noise_qdot: float = 0.0  # [rad/s]
    noise_lambda: float = 0.0  # [multiplier units]
    torque_limit: tuple[float, ...] = ()  # [N m] per active joint
    delay_periods: int = 0  # [control periods] shorter than the run

    def validate(self, key: str) -> None:
        for name in ("noise_q", "noise_qdot", "noise_lambda"):
            if getattr(self, name) < 0:
                raise ScenarioError(f"{key}.{name}", "must be >= 0")
        for i, v in enumerate(self.torque_limit):
            _positive(f"{key}.torque_limit[{i}]", v)
        if self.delay_periods < 0:
            raise ScenarioError(f"{key}.delay_periods", "must be >= 0")

    @property
    def active(self) -> bool:
        return bool(self.noise_q or self.noise_qdot or self.noise_lambda or self.torque_limit
                    or self.delay_periods)


@dataclass(frozen=True)
class ReferenceConfig:
    """x1^d(t): fifth-degree polynomial from x1(0) to x1(0) + distance over t_f, then held;
    lambda^d(t) = lambda_d, optionally ramped in over lambda_ramp [s]."""

    distance: tuple[float, ...] = (0.1,)  # [m] along each x1 coordinate
    t_f: float = 3.0  # [s]
    lambda_d: tuple[float, ...] = (0.0,)  # [N] (multiplier units of phi)
    lambda_ramp: float = 0.0  # [s]

    def validate(self, key: str) -> None:
        _positive(f"{key}.t_f", self.t_f)
        if self.lambda_ramp < 0:
            raise ScenarioError(f"{key}.lambda_ramp", "must be >= 0")


@dataclass(frozen=True)
class DisturbanceConfig:
    """tau_d(t) = amplitude e^{-decay t} sin(2 pi frequency t + phase) for t >= t_on [N m].

    ``time_origin = "absolute"`` is the paper as written (t is absolute time);
    ``"onset"`` uses t - t_on in the envelope and the sine.
    """

    kind: str = "none"  # "none" or "paper"
    t_on: float = 1.0  # [s]
    amplitude: tuple[float, ...] = (0.02, 0.01)  # [N m]
    decay: float = 2.0  # [1/s]
    frequency: float = 1.0  # [Hz]
    phase: float = 0.0  # [rad] phase of the sine (the paper: 0)
    time_origin: str = "absolute"

    def validate(self, key: str) -> None:
        if self.kind not in ("none", "paper"):
            raise ScenarioError(f"{key}.kind", f"must be 'none' or 'paper', got {self.kind!r}")
        if self.time_origin not in ("absolute", "onset"):
            raise ScenarioError(f"{key}.time_origin", "must be 'absolute' or 'onset'")
        for name in ("decay", "frequency", "t_on"):
            if getattr(self, name) < 0:
                raise ScenarioError(f"{key}.{name}", "must be >= 0")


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
        _positive(f"{key}.slip_speed", self.slip_speed)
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
            _positive(f"{key}.{name}", getattr(self, name))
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


@dataclass(frozen=True)
class SimConfig:
    """Integration and safety settings."""

    duration: float = 4.0  # [s]
    dt_control: float = 1e-3  # [s] controller period (zero-order hold), dividing duration
    substeps: int = 1  # RK4 steps per control period (1 to 1000)
    baumgarte: float = 50.0  # [1/s]
    max_constraint_violation: float = 1e-3  # [m] divergence threshold on |phi|
    min_hadamard: float = 1e-3  # stop when J's Hadamard ratio (in [0, 1]) falls below

    def validate(self, key: str) -> None:
        for name in ("duration", "dt_control", "baumgarte", "max_constraint_violation",
                     "min_hadamard"):
            _positive(f"{key}.{name}", getattr(self, name))
        if self.dt_control / max(self.substeps, 1) > 1e-3 + 1e-15:
            raise ScenarioError(f"{key}.dt_control", "plant step dt_control/substeps must be "
                                "<= 1 ms")
        if not 1 <= self.substeps <= MAX_SUBSTEPS:
            raise ScenarioError(f"{key}.substeps", f"must be in [1, {MAX_SUBSTEPS}], got "
                                f"{self.substeps}")
        if not self.min_hadamard < 1:  # the ratio |det J| / prod(row norms) is in [0, 1]
            raise ScenarioError(f"{key}.min_hadamard", "must be below 1 (the Hadamard ratio "
                                f"of J is in [0, 1]), got {self.min_hadamard!r}")
        periods = self.duration / self.dt_control
        if abs(periods - round(periods)) > 1e-6 * max(periods, 1.0):
            raise ScenarioError(f"{key}.dt_control", f"{self.dt_control:g} s must divide "
                                f"sim.duration = {self.duration:g} s (the run would end at "
                                f"{round(periods) * self.dt_control:g} s)")
        samples = self.duration / self.dt_control + 1
        need = samples * LOG_BYTES_PER_SAMPLE
        if need > MAX_LOG_BYTES:  # the run preallocates its logs: refuse before allocating
            raise ScenarioError(
                f"{key}.duration", f"duration / dt_control = {samples:.3g} samples need about "
                f"{need / 2**30:.3g} GiB of logs, over the limit of {MAX_LOG_BYTES / 2**30:g} "
                "GiB: shorten sim.duration or lengthen sim.dt_control")


_Range = tuple[float, ...]
#: a scenario name: also the name of its results folder
_NAME = re.compile(r"\w[\w.+-]*")


@dataclass(frozen=True)
class MonteCarloConfig:
    """Distributions of a Monte Carlo campaign (``pin-dem montecarlo``).

    Every entry is a uniform range ``[low, high]`` (``low == high`` fixes the value). The
    defaults sit around the paper's section 4 delta = [0.7 m, 1.2 I, 1.1 W, 0.8 l_c] and its
    disturbance. One trial draws, in this order: a mass, inertia, length and centre-of-mass
    factor per link of the DEM chain (absolute factors: they replace the scenario's
    ``[uncertainty]``), a factor on ``disturbance.amplitude``, the disturbance frequency and
    phase, an offset of every ``initial.q`` entry, the surface tilt and offset, the sensor
    noise standard deviations on q, qdot and lambda, the seed of the run; then (keys added
    later, drawn after the others so that the earlier draws stay as they were) a factor on the
    travel ``reference.distance``, whether the trial travels the other way (probability
    ``reverse``), and the MuJoCo plant's friction coefficient (``friction``, a range; empty
    keeps ``plant.mujoco.friction``).
    """

    mass: _Range = (0.6, 0.8)  # per-link mass factor (paper 0.7)
    inertia: _Range = (1.1, 1.3)  # per-link inertia factor (paper 1.2)
    length: _Range = (1.05, 1.15)  # per-link length factor (paper 1.1)
    com: _Range = (0.7, 0.9)  # per-link centre-of-mass factor (paper 0.8)
    disturbance_amplitude: _Range = (0.5, 1.5)  # factor on disturbance.amplitude
    disturbance_frequency: _Range = (0.5, 2.0)  # [Hz] disturbance frequency (paper 1)
    disturbance_phase: _Range = (0.0, 2.0 * math.pi)  # [rad] disturbance phase (paper 0)
    start_q: _Range = (-0.05, 0.05)  # [rad] offset added to each initial.q entry
    surface_tilt: _Range = (-0.02, 0.02)  # [rad] real surface vs the controller's
    surface_offset: _Range = (-0.002, 0.002)  # [m] real surface vs the controller's
    noise_q: _Range = (0.0, 1e-4)  # [rad] standard deviation
    noise_qdot: _Range = (0.0, 1e-3)  # [rad/s] standard deviation
    noise_lambda: _Range = (0.0, 1e-3)  # [N] standard deviation
    travel: _Range = (1.0, 1.0)  # factor on the magnitude of reference.distance
    reverse: float = 0.0  # probability that a trial travels the other way (distance negated)
    friction: _Range = ()  # MuJoCo plant's Coulomb coefficient; empty: plant.mujoco.friction

    def validate(self, key: str) -> None:
        if not 0.0 <= self.reverse <= 1.0:
            raise ScenarioError(f"{key}.reverse", f"a probability in [0, 1], got {self.reverse!r}")
        for f in dataclasses.fields(self):
            lo_hi = getattr(self, f.name)
            k = f"{key}.{f.name}"
            if f.name == "reverse" or (f.name == "friction" and not lo_hi):
                continue
            if len(lo_hi) != 2:
                raise ScenarioError(k, f"needs [low, high], got {list(lo_hi)}")
            if lo_hi[0] > lo_hi[1]:
                raise ScenarioError(k, f"low {lo_hi[0]!r} above high {lo_hi[1]!r}")
            if f.name in ("mass", "inertia", "length", "com", "disturbance_amplitude", "travel"):
                _positive(f"{k}[0]", lo_hi[0])
            if f.name.startswith("noise_") or f.name in ("disturbance_frequency", "friction"):
                if lo_hi[0] < 0:
                    raise ScenarioError(k, "must be >= 0")


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario."""

    name: str
    description: str = ""
    seed: int = 0
    robot: RobotConfig = field(default_factory=RobotConfig)
    uncertainty: UncertaintyConfig = field(default_factory=UncertaintyConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    constraint: ConstraintConfig = field(default_factory=ConstraintConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    tolerances: TolerancesConfig = field(default_factory=TolerancesConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    montecarlo: MonteCarloConfig = field(default_factory=MonteCarloConfig)
    tune: TuneConfig = field(default_factory=TuneConfig)

    def __post_init__(self) -> None:
        if not _NAME.fullmatch(self.name) or ".." in self.name:
            raise ScenarioError("name", "must be an identifier (letters, digits, _ - . +; "
                                f"no path separators, no '..'), got {self.name!r}")
        if self.seed < 0:
            raise ScenarioError("seed", f"must be >= 0, got {self.seed}")
        periods = self.sim.duration / self.sim.dt_control
        if self.sensor.delay_periods >= periods:
            raise ScenarioError("sensor.delay_periods", f"{self.sensor.delay_periods} periods "
                                f"is as long as the run ({periods:g} periods of sim.dt_control)")
        h, dt = self.plant.mujoco.timestep, self.sim.dt_control
        if self.plant_kind == "mujoco" and abs(dt / h - round(dt / h)) > 1e-9 * dt / h:
            raise ScenarioError("plant.mujoco.timestep", f"{h:g} s must divide sim.dt_control "
                                f"= {dt:g} s")
        if self.plant.kind and self.robot.plant not in ("dem", self.plant.kind):
            raise ScenarioError("plant.kind", f"{self.plant.kind!r} disagrees with robot.plant "
                                f"= {self.robot.plant!r} (give one of them)")
        if self.plant.com_translation and self.plant_kind != "dem":
            raise ScenarioError("plant.com_translation", f"applies to the DEM plant only (the "
                                f"{self.plant_kind!r} plant moves its CoM by itself)")

    @property
    def plant_kind(self) -> str:
        """The plant kind: ``plant.kind`` when given, else ``robot.plant``."""
        return self.plant.kind or self.robot.plant

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON/TOML-ready)."""
        return dataclasses.asdict(self)

    def replace(self, **sections: Any) -> Scenario:
        """A copy with sections replaced; a dict merges into the existing section, nested
        tables too (``plant={"mujoco": {"friction": 1.0}}`` keeps the other MuJoCo keys)."""
        updates: dict[str, Any] = {}
        for key, value in sections.items():
            current = getattr(self, key)
            if (isinstance(value, dict) and dataclasses.is_dataclass(current)
                    and not isinstance(current, type)):
                value = _build(type(current), _merged(dataclasses.asdict(current), value), key)
            updates[key] = value
        return dataclasses.replace(self, **updates)


def _merged(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated with ``update``, recursing into the tables both have."""
    out = dict(base)
    for k, v in update.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) \
            else v
    return out


def _coerce(key: str, value: Any, hint: Any) -> Any:
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            value = [value] if isinstance(value, (int, float)) and not isinstance(value, bool) \
                else value
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(key, f"expected a list of numbers, got {type(value).__name__}")
        inner = typing.get_args(hint)[0]
        return tuple(_coerce(f"{key}[{i}]", v, inner) for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(key, f"expected true or false, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(key, f"expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ScenarioError(key, f"must be finite, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(key, f"expected an integer, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(key, f"expected a string, got {value!r}")
        return value
    return value


@functools.cache
def _fields_of(cls: type) -> tuple[dict[str, Any], frozenset[str]]:
    """(type hints, field names) of a config class (resolved once: a campaign builds a
    scenario per trial)."""
    return typing.get_type_hints(cls), frozenset(f.name for f in dataclasses.fields(cls))


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ScenarioError(prefix, f"expected a table, got {type(data).__name__}")
    hints, names = _fields_of(cls)
    replaced = getattr(cls, "REPLACED", {})
    for name in sorted(set(data) & set(replaced)):
        raise ScenarioError(f"{prefix}.{name}" if prefix else name, replaced[name])
    unknown = sorted(set(data) - names)
    if unknown:
        raise ScenarioError(f"{prefix}.{unknown[0]}" if prefix else unknown[0],
                            f"unknown key (allowed: {sorted(names)})")
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        hint = hints[name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, key)
        else:
            kwargs[name] = _coerce(key, value, hint)
    obj = cls(**kwargs)
    if hasattr(obj, "validate"):
        obj.validate(prefix)
    return obj


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Build and validate a :class:`Scenario` from plain data."""
    if "name" not in data:
        raise ScenarioError("name", "every scenario needs a name")
    return _build(Scenario, data, "")


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario TOML; a bare name resolves to ``sim/scenarios/<name>.toml``."""
    p = Path(path)
    if not p.suffix and not p.exists():
        p = SCENARIO_DIR / f"{p.name}.toml"
    if not p.is_file():
        raise ScenarioFileError(str(path), "no such file (nor a shipped scenario of that name)")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioFileError(str(path), f"invalid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioFileError(str(path), f"not UTF-8 text: {exc}") from exc
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("dem"), str):
        robot["dem"] = _relative_to(p.parent, robot["dem"])
    return scenario_from_dict(data)


def _relative_to(folder: Path, dem: str) -> str:
    """A URDF path of a scenario file, relative to that file's folder (a shipped robot's bare
    name stays a name)."""
    path = Path(dem).expanduser()
    if dem and not path.is_absolute() and (len(path.parts) > 1 or (folder / path).is_file()):
        return str((folder / path).resolve())
    return dem


def _toml_value(key: str, value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(key, v) for v in value) + "]"
    raise ScenarioError(key, f"cannot write {type(value).__name__} to TOML")


def scenario_to_toml(sc: Scenario, header: str = "") -> str:
    """The TOML text of ``sc``: ``load_scenario`` of it gives back an equal scenario."""
    lines = [f"# {line}" for line in header.splitlines()]

    def table(prefix: str, data: dict[str, Any]) -> None:
        subs = []
        if prefix:
            lines.extend(["", f"[{prefix}]"])
        for k, v in data.items():
            if isinstance(v, dict):
                subs.append((f"{prefix}.{k}" if prefix else k, v))
            else:
                lines.append(f"{k} = {_toml_value(f'{prefix}.{k}' if prefix else k, v)}")
        for name, sub in subs:
            table(name, sub)

    table("", sc.to_dict())
    return "\n".join(lines) + "\n"
