"""The sections of a scenario that set up the world and the run: the robot and the plant,
the plant's uncertainty, the initial state, the contact constraint and how the contact may act,
sensors, the reference, the disturbance and the integration (``[robot]`` ... ``[sim]``).

Frozen dataclasses, one per TOML table; each checks its own values in ``validate(key)`` and
raises :class:`~pin_dem.errors.ScenarioError` naming the key. The controller's sections are in
:mod:`pin_dem.sim.setup.controller_config`, the Monte Carlo draws in
:mod:`pin_dem.sim.setup.montecarlo_config`; :class:`~pin_dem.sim.setup.scenario.Scenario` holds
them all. Every field's trailing comment (unit and meaning) goes into the generated scenario-key
reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pin_dem.errors import ScenarioError
from pin_dem.sim.setup.validate import positive

#: lower bound of the log memory of one controller sample [bytes] (about 64 float64 columns
#: without the network regressor) and the most a run may preallocate [bytes]
LOG_BYTES_PER_SAMPLE = 64 * 8
MAX_LOG_BYTES = 4 * 2**30
#: the most plant steps per control period (sim.substeps)
MAX_SUBSTEPS = 1000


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
        positive(f"{key}.sm_base_mass", self.sm_base_mass)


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
            positive(f"{key}.{name}", getattr(self, name))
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
            positive(f"{key}.{name}", getattr(self, name))
        for name in ("link_mass", "link_inertia", "link_length", "link_com"):
            for i, v in enumerate(getattr(self, name)):
                positive(f"{key}.{name}[{i}]", v)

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
    ``plant_tilt_rad`` about the start point (a line in its plane; a plane about the axis in
    it perpendicular to its first ``x1_index`` coordinate, so that it rises or falls along that
    coordinate) and shifted by ``plant_offset_m``
    along the nominal unit normal; the controller's nominal surface passes ``plant_offset_m``
    behind the start point.
    """

    kind: str = "line"
    normal: tuple[float, ...] = (-1.0, -1.0)
    point: tuple[float, ...] = ()  # [m] a point of the line/plane; default: the initial EE
    x1_index: tuple[int, ...] = (0,)
    radius: float = 0.0  # [m], circle only
    plant_tilt_rad: float = 0.0  # [rad] real line or plane turned about the start point
    plant_offset_m: float = 0.0  # [m] real surface shifted along +unit normal (line, plane)

    def validate(self, key: str) -> None:
        if self.kind not in ("line", "plane", "circle"):
            raise ScenarioError(f"{key}.kind", f"unknown constraint kind {self.kind!r}")
        if self.kind == "circle":
            positive(f"{key}.radius", self.radius)
        if self.plant_tilt_rad != 0.0 and self.kind == "circle":
            raise ScenarioError(f"{key}.plant_tilt_rad", "not defined for a circle")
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
            positive(f"{key}.torque_limit[{i}]", v)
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
        positive(f"{key}.t_f", self.t_f)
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
            positive(f"{key}.{name}", getattr(self, name))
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
