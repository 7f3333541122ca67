"""docs/tutorials/arm-on-a-spacecraft.md runs as written: its shell blocks are executed in an
empty directory (``pin-dem`` and ``python`` resolved to this interpreter), its TOML block is
the scenario (the run shortened to 0.3 s), and what the page says the commands print is
what they print."""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("meshcat")

PAGE = Path(__file__).resolve().parent.parent / "docs" / "tutorials" / "arm-on-a-spacecraft.md"


def _blocks(lang: str) -> list[str]:
    """The page's fenced blocks of language ``lang`` ("" for plain ones), in order."""
    out, current, body = [], None, []
    for line in PAGE.read_text().splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, body = line[3:].strip(), []
            else:
                if current == lang:
                    out.append("".join(body))
                current = None
        elif current is not None:
            body.append(line)
    return out


def _shims(folder: Path) -> dict[str, str]:
    """``pin-dem`` and ``python`` on PATH: this interpreter with this checkout first."""
    folder.mkdir()
    for name, cmd in (("pin-dem", f'"{sys.executable}" -m pin_dem.sim.cli'),
                      ("python", f'"{sys.executable}"')):
        f = folder / name
        f.write_text(f'#!/bin/sh\nexec {cmd} "$@"\n')
        f.chmod(f.stat().st_mode | stat.S_IEXEC)
    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ, PATH=f"{folder}{os.pathsep}{os.environ['PATH']}",
               PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    return env


@pytest.mark.slow
def test_the_walk_runs_as_written(tmp_path: Path) -> None:
    from pin_dem.sim.viz.chromium import find_chromium

    env = _shims(tmp_path / "bin")
    work = tmp_path / "walk"
    work.mkdir()
    sh = _blocks("sh")
    assert len(sh) == 4, "mount, dem, run, viz"
    toml = _blocks("toml")
    assert len(toml) == 1
    assert "duration = 5.0" in toml[0]
    (work / "press.toml").write_text(toml[0].replace("duration = 5.0", "duration = 0.3"))

    def run(script: str) -> subprocess.CompletedProcess[str]:
        if find_chromium() is None:  # the PNG needs a browser; the page's HTML does not
            script = re.sub(r" --screenshot \S+ --at \S+", "", script)
        out = subprocess.run(["sh", "-e", "-c", script], cwd=work, env=env, text=True,
                             capture_output=True, timeout=300)
        assert out.returncode == 0, out.stderr
        return out

    run(sh[0])
    assert "<mesh" in (work / "my_ur5_sm.urdf").read_text()  # the visuals were kept
    dem = run(sh[1])
    printed = _blocks("")[0].strip().splitlines()  # the page's "prints" block after step 2
    for line in printed:
        assert line in dem.stderr, (line, dem.stderr)
    ran = run(sh[2])
    assert "| my_ur5_press | ok |" in ran.stdout, ran.stdout
    viz = run(sh[3])
    assert "viz:" not in viz.stderr, viz.stderr  # no fallback note: the meshes were found
    html = (work / "press.html").read_text()
    assert html.count("_meshfile") >= 6  # the UR5's meshes are in the page
