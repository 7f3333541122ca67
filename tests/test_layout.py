"""The folder tree of ``pin_dem.sim`` is its architecture (docs/design.md, "Where things go"):
every import goes one way along the roles, only ``cli/`` parses arguments, and no module
outgrows its role. The check reads the sources (every ``import`` of ``pin_dem.sim.*``, at
module level or inside a function), so a new back edge fails here, naming the file."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SIM = REPO / "sim"

#: the roles in import order: a module may import its own rank or a lower one
RANK = {"plants": 0, "setup": 1, "loop.runlog": 2, "evaluation": 3, "loop": 4, "reporting": 5,
        "studies": 6, "campaign": 6, "tune": 6, "viz": 6, "bench": 6, "docgen": 6, "cli": 7}
#: the documented exceptions (importer role, imported module)
ALLOWED = {("plants", "pin_dem.sim.evaluation.contact_events"),
           ("docgen", "pin_dem.sim.cli.main")}


def _role(module: str) -> str:
    parts = module.split(".")[2:]  # drop pin_dem.sim
    if parts[:2] == ["loop", "runlog"]:
        return "loop.runlog"
    return parts[0]


def _module_of(path: Path) -> str:
    rel = path.relative_to(SIM).with_suffix("")
    parts = [p for p in rel.parts if p != "__init__"]
    return ".".join(["pin_dem", "sim", *parts])


def _imports(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
        elif isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
    return [m for m in out if m.startswith("pin_dem.sim.")]


def _sources() -> list[Path]:
    return [p for p in SIM.rglob("*.py") if p.parent != SIM]


def test_every_module_sits_in_a_role_folder() -> None:
    top = sorted(p.name for p in SIM.glob("*.py") if p.name != "__init__.py")
    assert top == [], f"modules flat at the top of sim/ (give each a role folder): {top}"
    roles = {p.relative_to(SIM).parts[0] for p in _sources()}
    assert roles <= {r.split(".")[0] for r in RANK}, f"a folder with no rank: {roles - set(RANK)}"


def test_imports_go_one_way() -> None:
    back = []
    for path in _sources():
        mine = _module_of(path)
        for mod in _imports(path):
            if (_role(mine), mod) in ALLOWED or _role(mod) not in RANK:
                continue
            if RANK[_role(mod)] > RANK[_role(mine)]:
                back.append(f"{path.relative_to(REPO)} imports {mod}")
    assert back == [], "imports against the roles' order:\n" + "\n".join(back)


def test_only_cli_defines_commands() -> None:
    """Every ``pin-dem`` subcommand is defined in ``sim/cli/`` (``python -m`` tools such as the
    docs generators keep their own small parsers)."""
    where = [str(p.relative_to(REPO)) for p in _sources()
             if ".add_parser(" in p.read_text() and _role(_module_of(p)) != "cli"]
    assert where == [], f"pin-dem subcommands defined outside sim/cli/: {where}"


def test_the_check_sees_a_back_edge(tmp_path: Path) -> None:
    """The import reader finds imports inside functions (so the checks above can fail)."""
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from pin_dem.sim.cli.main import main\n    return main\n")
    assert _imports(f) == ["pin_dem.sim.cli.main"]


def test_the_package_exports_load_lazily() -> None:
    """``from pin_dem.sim import simulate, ...`` works, each name is the defining module's own,
    and importing the package alone imports no backend (checked in a fresh interpreter)."""
    import subprocess
    import sys

    import pin_dem.sim as sim

    assert sorted(sim.__all__) == sorted(sim._EXPORTS)
    for name, module in sim._EXPORTS.items():
        assert getattr(sim, name) is getattr(__import__(module, fromlist=[name]), name)
    code = ("import sys, pin_dem.sim\n"
            "assert not [m for m in sys.modules if m.startswith('pin_dem.sim.')], "
            "[m for m in sys.modules if m.startswith('pin_dem.sim.')]\n")
    subprocess.run([sys.executable, "-c", code], check=True)
