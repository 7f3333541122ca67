"""The README's scenario reference is the one generated from the dataclasses, covers every
key, and its example scenarios are valid (issue 8, section 5)."""

from __future__ import annotations

import dataclasses
import re
import sys
import typing
from pathlib import Path

import pytest

from pin_dem.sim.build import build
from pin_dem.sim.cli import main
from pin_dem.sim.scenario import Scenario, scenario_from_dict
from pin_dem.sim.scenario_doc import keys, readme_block, scenario_reference

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

README = Path(__file__).resolve().parent.parent / "README.md"


def _all_keys(cls: type, prefix: str = "") -> list[str]:
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        if isinstance(hints[f.name], type) and dataclasses.is_dataclass(hints[f.name]):
            out += _all_keys(hints[f.name], key)
        else:
            out.append(key)
    return out


def test_readme_table_is_generated() -> None:
    block = readme_block(README.read_text())
    assert block is not None, "README lacks the scenario-keys markers"
    assert block == scenario_reference(), (
        "README scenario reference is stale: "
        "run python -m pin_dem.sim.scenario_doc --write README.md")


def test_reference_covers_every_key(capsys: pytest.CaptureFixture[str]) -> None:
    rows = keys()
    assert [r["key"] for r in rows] == _all_keys(Scenario)
    assert main(["scenario-keys"]) == 0
    assert capsys.readouterr().out == scenario_reference()
    units = {r["key"]: r["unit"] for r in rows}
    assert units["sim.duration"] == "s" and units["robot.sm_base_mass"] == "kg"


@pytest.mark.parametrize("index", [0, 1, 2])
def test_readme_example_scenarios_build(index: int) -> None:
    blocks = re.findall(r"```toml\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 3
    sc = scenario_from_dict(tomllib.loads(blocks[index]))
    setup = build(sc)
    assert setup.constraint.m == 1
