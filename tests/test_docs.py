"""The documentation site: its generated pages are current, it speaks to users (no word of the
project's own process), the output files it lists are the ones a run writes, its tutorials
run, and ``mkdocs build --strict`` passes (broken links and references fail)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pin_dem.sim.docgen import cli as cli_doc
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.reporting.outputs import write_run
from pin_dem.sim.setup.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def _user_texts() -> dict[str, str]:
    """Every text a user reads: README, the pages, the notebooks' markdown and comments."""
    out = {"README.md": (ROOT / "README.md").read_text()}
    for p in sorted(DOCS.rglob("*.md")):
        if p.name != "design.md" and "notebooks" not in p.relative_to(DOCS).parts:
            out[str(p.relative_to(ROOT))] = p.read_text()
    for p in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(p.read_text())["cells"]
        out[str(p.relative_to(ROOT))] = "\n".join("".join(c["source"]) for c in cells)
    for p in sorted((ROOT / "sim" / "scenarios").glob("*.toml")):
        out[str(p.relative_to(ROOT))] = p.read_text()
    return out


#: the project's own process, never in user-facing text
PROCESS = [r"\bissues? #?\d", r"(?<![\w/&])#\d+\b", r"\bthis machine\b", r"\.\./shared",
           r"/work/", r"\bshared/(reference|notes)", r"\bpre-issue", r"\bhelpers?\b",
           r"\bcoordinator\b", r"\b\d-core machine\b", r"\bREADME\b(?!\.md)"]


@pytest.mark.parametrize("name", sorted(_user_texts()))
def test_no_process_talk(name: str) -> None:
    text = _user_texts()[name]
    for pat in PROCESS:
        if name == "README.md" and pat == PROCESS[-1]:
            continue
        m = re.search(pat, text, flags=re.I)
        assert m is None, f"{name}: {m.group(0)!r} in {text[max(0, m.start() - 60):m.end() + 60]!r}"


def test_process_check_can_fail() -> None:
    for bad in ("as in issue 11", "on this machine", "see ../shared/x", "fixed in #12"):
        assert any(re.search(p, bad, flags=re.I) for p in PROCESS), bad


def test_cli_page_is_generated() -> None:
    block = cli_doc.page_block((DOCS / "reference" / "cli.md").read_text())
    assert block is not None, "docs/reference/cli.md lacks the cli-reference markers"
    assert block == cli_doc.cli_reference(), (
        "the CLI reference is stale: run python -m pin_dem.sim.docgen.cli --write "
        "docs/reference/cli.md")


def test_cli_page_covers_every_option() -> None:
    from pin_dem.sim.cli.main import build_parser

    text = cli_doc.cli_reference()
    for name, _, sub in cli_doc._subcommands(build_parser()):
        assert f"### `pin-dem {name}`" in text
        for action in sub._actions:
            for opt in action.option_strings:
                if opt not in ("-h", "--help"):
                    assert f"`{opt}`" in text, (name, opt)


def _documented(page: str) -> set[str]:
    """The names in backticks of the first column of every table of a page."""
    names: set[str] = set()
    for line in page.splitlines():
        if line.startswith("| `"):
            names.update(re.findall(r"`([^`]+)`", line.split("|")[1]))
    return names


def test_output_page_lists_what_a_run_writes(tmp_path: Path) -> None:
    """Every file, trajectory.csv column (family) and metrics.json key of a real run is on
    docs/reference/outputs.md, and every column family there is one a run writes."""
    page = (DOCS / "reference" / "outputs.md").read_text()
    names = _documented(page)
    res = simulate(load_scenario("paper_nominal").replace(sim={"duration": 0.02}))
    write_run(res, tmp_path / "run")
    files = sorted(p.name for p in (tmp_path / "run").iterdir())
    for f in files:
        stem = f.rsplit(".", 1)[0]
        assert f in names or f"{stem}.png" in names, f
    header = (tmp_path / "run" / "trajectory.csv").read_text().splitlines()[0].split(",")
    families = {re.sub(r"\d+$", "<i>", c) for c in header}
    table = page.split("### Columns of `trajectory.csv`")[1].split("###")[0]
    documented = _documented(table)
    assert families <= documented, families - documented
    assert documented <= families, documented - families  # nothing listed that is not written
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    patterns = [re.escape(n).replace(r"\*", r"\w+").replace("<kind>", r"\w+") for n in names]
    for key in metrics:
        assert any(re.fullmatch(p, key) for p in patterns), f"metrics.json key {key} undocumented"


def _nav_files(nav: object) -> list[str]:
    if isinstance(nav, str):
        return [nav]
    if isinstance(nav, dict):
        return [f for v in nav.values() for f in _nav_files(v)]
    if isinstance(nav, list):
        return [f for v in nav for f in _nav_files(v)]
    return []


def test_every_page_is_in_the_nav_and_exists() -> None:
    yaml = pytest.importorskip("yaml", reason="PyYAML (the docs extra) not installed")

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_constructor("!ENV", lambda loader, node: None)
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=Loader)
    nav = _nav_files(config["nav"])
    for f in nav:
        assert (DOCS / f).exists(), f"mkdocs.yml names a missing page {f}"
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")} - {"design.md"}
    pages |= {f"notebooks/{p.name}" for p in (ROOT / "notebooks").glob("*.ipynb")}
    assert pages <= set(nav), pages - set(nav)


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path: Path) -> None:
    """The whole site, API pages included, without executing the notebooks (.ci/run builds it
    with them executed)."""
    pytest.importorskip("mkdocs", reason="docs extra not installed")
    pytest.importorskip("mkdocstrings", reason="docs extra not installed")
    pytest.importorskip("mkdocs_jupyter", reason="docs extra not installed")
    env = dict(os.environ, PIN_DEM_DOCS_EXECUTE="false", NO_MKDOCS_2_WARNING="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q",
                           "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path / "site")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    site = tmp_path / "site"
    assert "DEMModel" in (site / "reference" / "api" / "pin_dem" / "index.html").read_text()
    assert "pin-dem montecarlo" in (site / "reference" / "cli" / "index.html").read_text()


#: tutorials whose code blocks run as written, in order, in an empty folder
TUTORIALS = ["dynamics-queries", "bring-your-own-robot", "the-controller",
             "pressing-on-a-surface"]


def _blocks(page: str) -> list[tuple[str, str]]:
    return re.findall(r"```(python|bash)\n(.*?)```", page, flags=re.S)


_DRIVER = """
import json, subprocess, sys
blocks = json.load(open(sys.argv[1]))
ns = {"__name__": "__main__"}
for i, (lang, code) in enumerate(blocks):
    if lang == "bash":
        subprocess.run(["bash", "-euo", "pipefail", "-c", code], check=True)
    else:
        exec(compile(code, f"<block {i}>", "exec"), ns)
"""


@pytest.mark.slow
@pytest.mark.parametrize("name", TUTORIALS)
def test_tutorial_runs(name: str, tmp_path: Path) -> None:
    """The tutorial's bash and python blocks in order, in an empty folder, the python blocks in
    one session; ``pin-dem`` is run as this interpreter's ``python -m pin_dem.sim.cli`` (so that
    the checkout under test is the one run)."""
    blocks = _blocks((DOCS / "tutorials" / f"{name}.md").read_text())
    assert blocks
    pin_dem = f"{sys.executable} -m pin_dem.sim.cli"
    fixed = []
    for lang, code in blocks:
        if lang == "bash":
            code = re.sub(r"^pin-dem\b", pin_dem, code, flags=re.M)
            code = code.replace("$(python ", f"$({sys.executable} ")
        fixed.append((lang, code))
    (tmp_path / "blocks.json").write_text(json.dumps(fixed))
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run([sys.executable, "-c", _DRIVER, str(tmp_path / "blocks.json")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{name}:\n{proc.stderr[-3000:]}"
