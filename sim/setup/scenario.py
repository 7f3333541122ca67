"""Scenarios as data: a TOML file loaded into frozen, validated dataclasses.

Unknown keys, wrong types and impossible values raise :class:`ScenarioError` naming the key
(``section.key``). Every field has an SI unit in its comment. See ``sim/scenarios/*.toml``.

This module is the public face: :class:`Scenario`, :func:`load_scenario` (a file or a shipped
scenario's name), :func:`scenario_from_dict` and :func:`scenario_to_toml`. The sections live by
role in :mod:`pin_dem.sim.setup.sections` (robot, plant, constraint, sensors, reference,
disturbance, integration), :mod:`pin_dem.sim.setup.controller_config`,
:mod:`pin_dem.sim.setup.montecarlo_config`, :mod:`pin_dem.sim.setup.tolerances` and
:mod:`pin_dem.sim.setup.tune_config`; the typed reading of plain data in
:mod:`pin_dem.sim.setup.validate`. Every section class is importable from here too.
"""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pin_dem.errors import ScenarioError, ScenarioFileError
from pin_dem.sim.setup.controller_config import ContactLawConfig as ContactLawConfig
from pin_dem.sim.setup.controller_config import ControllerConfig as ControllerConfig
from pin_dem.sim.setup.controller_config import NetworkConfig as NetworkConfig
from pin_dem.sim.setup.controller_config import TaskConfig as TaskConfig
from pin_dem.sim.setup.montecarlo_config import MonteCarloConfig as MonteCarloConfig
from pin_dem.sim.setup.sections import LOG_BYTES_PER_SAMPLE as LOG_BYTES_PER_SAMPLE
from pin_dem.sim.setup.sections import MAX_LOG_BYTES as MAX_LOG_BYTES
from pin_dem.sim.setup.sections import MAX_SUBSTEPS as MAX_SUBSTEPS
from pin_dem.sim.setup.sections import PLANT_KINDS as PLANT_KINDS
from pin_dem.sim.setup.sections import ConstraintConfig as ConstraintConfig
from pin_dem.sim.setup.sections import ContactConfig as ContactConfig
from pin_dem.sim.setup.sections import DisturbanceConfig as DisturbanceConfig
from pin_dem.sim.setup.sections import InitialConfig as InitialConfig
from pin_dem.sim.setup.sections import MuJoCoConfig as MuJoCoConfig
from pin_dem.sim.setup.sections import PlantConfig as PlantConfig
from pin_dem.sim.setup.sections import ReferenceConfig as ReferenceConfig
from pin_dem.sim.setup.sections import RobotConfig as RobotConfig
from pin_dem.sim.setup.sections import SensorConfig as SensorConfig
from pin_dem.sim.setup.sections import SimConfig as SimConfig
from pin_dem.sim.setup.sections import UncertaintyConfig as UncertaintyConfig
from pin_dem.sim.setup.tolerances import TolerancesConfig as TolerancesConfig
from pin_dem.sim.setup.tune_config import TuneConfig as TuneConfig
from pin_dem.sim.setup.validate import build_section, updated_section

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
#: a scenario name: also the name of its results folder
_NAME = re.compile(r"\w[\w.+-]*")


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
                value = updated_section(current, value, key)
            updates[key] = value
        return dataclasses.replace(self, **updates)



def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Build and validate a :class:`Scenario` from plain data."""
    if "name" not in data:
        raise ScenarioError("name", "every scenario needs a name")
    return build_section(Scenario, data, "")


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

