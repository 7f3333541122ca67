"""Static type check run with the tests: mypy on every package (config in pyproject.toml).

mypy keeps its cache in ``.mypy_cache`` (git-ignored): a cold run takes ~10 s, a warm one
under a second.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None,
                    reason="mypy not installed (pip install .[test])")
def test_mypy_clean():
    out = subprocess.run([sys.executable, "-m", "mypy", "-p", "pin_dem"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
