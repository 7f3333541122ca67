"""pin-dem installs one namespace: ``pin_dem.control`` is this repository's controller library,
and ``import control`` (python-control, a test extra) is left to python-control."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pin_dem.control

ROOT = Path(__file__).resolve().parents[1]


def test_pin_dem_control_is_ours() -> None:
    path = Path(pin_dem.control.__file__).resolve()
    assert path == ROOT / "control" / "__init__.py"
    assert hasattr(pin_dem.control, "AdaptiveNNHinfController")


def test_python_control_coexists(tmp_path: Path) -> None:
    """From a directory outside the checkout, ``control`` is python-control and still works
    next to pin-dem's controller library and CLI (both installed in this interpreter)."""
    code = ("import control, pin_dem.control, pin_dem.sim.cli.main\n"
            "g = control.tf([1.0], [1.0, 1.0])\n"
            "assert abs(control.dcgain(g) - 1.0) < 1e-12\n"
            "assert not hasattr(control, 'AdaptiveNNHinfController')\n"
            "assert hasattr(pin_dem.control, 'AdaptiveNNHinfController')\n"
            "print(control.__file__)\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).resolve() != ROOT / "control" / "__init__.py", out.stdout


def test_the_compiled_loop_does_not_import_the_dispatcher() -> None:
    """The backends sit below ``simulate``: the compiled loop shares the run log and result
    (``pin_dem.sim.loop.runlog``) with the Python loop and never imports
    ``pin_dem.sim.loop.run``."""
    code = ("import sys, importlib.util\n"
            "if importlib.util.find_spec('casadi') is None: print('no casadi'); sys.exit(0)\n"
            "import pin_dem.sim.loop.compiled.loop\n"
            "assert 'pin_dem.sim.loop.run' not in sys.modules, "
            "'the compiled loop imports sim.loop.run'\n"
            "assert 'pin_dem.sim.loop.runlog' in sys.modules\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
