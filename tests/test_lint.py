"""Static checks run with the tests: ruff (style, docstrings, bugbear) on every package."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


#: ruff of this interpreter's environment (a venv run without activating it), else the PATH's
RUFF = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")


@pytest.mark.skipif(RUFF is None, reason="ruff not installed (pip install .[test])")
def test_ruff_clean():
    assert RUFF is not None
    out = subprocess.run([RUFF, "check", "pin_dem", "control", "sim", "tests", "benchmarks"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
