"""The scenario reference page (docs/reference/scenario-keys.md) is the one generated from the
dataclasses and covers every key, and every example scenario of the docs is valid."""

from __future__ import annotations

import dataclasses
import re
import sys
import typing
from pathlib import Path

import pytest

from pin_dem.sim.cli.main import main
from pin_dem.sim.docgen.scenario_keys import PAGE, keys, page_block, scenario_reference
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import Scenario, scenario_from_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
#: pages whose scenarios need files an earlier command of the page writes (a mounted URDF):
#: their own test runs the page's commands in order
RUN_BY_OWN_TEST = {"docs/tutorials/arm-on-a-spacecraft.md": "tests/test_tutorial_arm.py"}
#: every full example scenario (a TOML block with a name) of the README and the pages
EXAMPLES = [(str(p.relative_to(ROOT)), i)
            for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
            if str(p.relative_to(ROOT)) not in RUN_BY_OWN_TEST
            for i, block in enumerate(re.findall(r"```toml\n(.*?)```", p.read_text(), flags=re.S))
            if re.search(r"^name = ", block, flags=re.M)]


@pytest.mark.parametrize(("page", "test"), RUN_BY_OWN_TEST.items())
def test_pages_left_out_are_run_by_their_own_test(page: str, test: str) -> None:
    assert re.search(r"^name = ", (ROOT / page).read_text(), flags=re.M), page
    assert page in (ROOT / test).read_text(), f"{test} does not run {page}"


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


def test_page_table_is_generated() -> None:
    block = page_block((ROOT / PAGE).read_text())
    assert block is not None, f"{PAGE} lacks the scenario-keys markers"
    assert block == scenario_reference(), (
        "the scenario reference is stale: run "
        f"python -m pin_dem.sim.docgen.scenario_keys --write {PAGE}")


def test_write_refuses_a_file_without_markers_and_names_the_page(tmp_path: Path) -> None:
    from pin_dem.sim.docgen.scenario_keys import main as doc_main

    readme = tmp_path / "README.md"
    readme.write_text("# no table here\n")
    with pytest.raises(SystemExit, match="docs/reference/scenario-keys.md"):
        doc_main(["--write", str(readme)])
    page = tmp_path / "keys.md"
    page.write_text((ROOT / PAGE).read_text())
    assert doc_main(["--write", str(page)]) == 0  # the suggestion works
    assert page_block(page.read_text()) == scenario_reference()


def test_reference_covers_every_key(capsys: pytest.CaptureFixture[str]) -> None:
    rows = keys()
    assert [r["key"] for r in rows] == _all_keys(Scenario)
    assert main(["scenario-keys"]) == 0
    assert capsys.readouterr().out == scenario_reference()
    units = {r["key"]: r["unit"] for r in rows}
    assert units["sim.duration"] == "s" and units["robot.sm_base_mass"] == "kg"


def test_the_docs_have_example_scenarios() -> None:
    pages = {p for p, _ in EXAMPLES}
    assert {"docs/how-to/write-a-scenario.md", "docs/how-to/six-and-seven-joints.md"} <= pages


@pytest.mark.parametrize(("page", "index"), EXAMPLES)
def test_example_scenarios_build(page: str, index: int) -> None:
    blocks = re.findall(r"```toml\n(.*?)```", (ROOT / page).read_text(), flags=re.S)
    sc = scenario_from_dict(tomllib.loads(blocks[index]))
    setup = build(sc)
    assert setup.constraint.m == 1
