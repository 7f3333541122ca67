"""A non-editable install works: the wheel ships the robots and scenarios, and a shipped
scenario runs from an empty directory (issue 8, section 1).

The wheel is built from this checkout and installed (``--no-deps``) into a fresh venv whose
dependencies come from the test interpreter's site-packages through a path line (without
that folder's ``.pth`` hooks, so the editable install of this checkout is not visible).
"""

from __future__ import annotations

import json
import os
import site
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                    "--no-build-isolation", str(ROOT), "-w", str(tmp / "dist")],
                   check=True, capture_output=True)
    wheel = next((tmp / "dist").glob("pin_dem-*.whl"))
    env_dir = tmp / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
                    str(wheel)], check=True, capture_output=True)
    target = Path(subprocess.run([str(py), "-c", "import sysconfig; "
                                  "print(sysconfig.get_paths()['purelib'])"],
                                 check=True, capture_output=True, text=True).stdout.strip())
    deps = sysconfig.get_paths()["purelib"]
    lines = [deps, *[p for p in site.getsitepackages() if p != deps]]
    hooks = "import cmeel_pth" if (Path(deps) / "cmeel_pth.py").is_file() else ""
    (target / "zz_test_deps.pth").write_text("\n".join(lines) + "\n" + hooks + "\n")
    return env_dir


def _run(env_dir: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([str(env_dir / "bin" / "pin-dem"), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_wheel_runs_a_shipped_scenario_from_an_empty_directory(fresh_env: Path,
                                                               tmp_path: Path) -> None:
    py = fresh_env / "bin" / "python"
    where = subprocess.run([str(py), "-c", "import pin_dem, pin_dem.sim; "
                            "from pin_dem.examples import urdf_path; print(pin_dem.__file__); "
                            "print(urdf_path('uarm_dem'))"],
                           cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    assert str(fresh_env) in where and str(ROOT) not in where, where  # the wheel, not the tree
    out = _run(fresh_env, tmp_path, "run", "paper_nominal", "--quiet")
    assert out.returncode == 0, out.stderr
    run = tmp_path / "results" / "paper_nominal"
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["status"] == "ok"
    assert (run / "trajectory.png").is_file()
    assert oct((run / "metrics.json").stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    # the installed robots can be checked, but pin-dem urdf will not write into site-packages
    assert _run(fresh_env, tmp_path, "urdf", "--check").returncode == 0
    refused = _run(fresh_env, tmp_path, "urdf")
    assert refused.returncode == 2 and "--dir" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


def test_wheel_installs_one_namespace(fresh_env: Path, tmp_path: Path) -> None:
    """The wheel holds pin_dem/ and its dist-info only (no top-level control/ or sim/), and
    in its venv python-control's ``control`` and pin-dem both work, in either import order."""
    wheel = next(fresh_env.parent.glob("dist/pin_dem-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        tops = {name.split("/", 1)[0] for name in z.namelist()}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"pin_dem"}, tops
    assert len(tops) == 2, tops
    py = fresh_env / "bin" / "python"
    for first, second in (("control", "pin_dem.sim.cli.main"), ("pin_dem.sim.cli.main", "control")):
        code = (f"import {first}, {second}, control, pin_dem.control\n"
                "assert abs(control.dcgain(control.tf([2.0], [1.0, 1.0])) - 2.0) < 1e-12\n"
                "assert pin_dem.control.AdaptiveNNHinfController\n")
        out = subprocess.run([str(py), "-c", code], cwd=tmp_path, capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr
    assert _run(fresh_env, tmp_path, "--version").returncode == 0


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
