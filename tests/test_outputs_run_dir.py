"""A run directory is always one whole run: written beside its place and moved in, an earlier
run replaced as a whole, a stopped rerun leaving the earlier run as it was; Ctrl-C exits 130
wherever it falls, and a study stops on it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pin_dem.sim.cli.main import main

SCENARIOS = Path(__file__).resolve().parent.parent / "sim" / "scenarios"


def _short(tmp: Path, base: str = "paper_nominal", name: str = "short", **sim: float) -> Path:
    """A copy of a shipped scenario, 0.05 s long, with its name set."""
    text = (SCENARIOS / f"{base}.toml").read_text()
    text = text.replace(f'name = "{base}"', f'name = "{name}"', 1)
    lines = "".join(f"{k} = {v!r}\n" for k, v in {"duration": 0.05, **sim}.items())
    for key in {"duration": 0, **sim}:
        text = "\n".join(ln for ln in text.splitlines() if not ln.startswith(f"{key} ="))
    path = tmp / f"{name}.toml"
    path.write_text(text.replace("[sim]\n", f"[sim]\n{lines}", 1))
    return path


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _siblings(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.parent.iterdir() if p.name != folder.name)


def test_a_rerun_replaces_the_earlier_run_as_a_whole(tmp_path: Path) -> None:
    """Defect: files of an earlier run that the new one does not write stayed (the event list
    of a MuJoCo run after a DEM run into the same folder)."""
    out = tmp_path / "run"
    sc = _short(tmp_path)
    assert main(["run", str(sc), "--out", str(out), "--quiet"]) == 0
    (out / "contact_events.json").write_text('{"events": []}')  # as a MuJoCo run leaves it
    assert main(["run", str(sc), "--out", str(out), "--quiet"]) == 0
    assert not (out / "contact_events.json").exists()
    mark = json.loads((out / "run.json").read_text())
    assert sorted(mark["files"]) == sorted(p.name for p in out.iterdir() if p.name != "run.json")
    assert mark["status"] == "ok" and _siblings(out) == ["short.toml"]  # nothing left beside


def test_ctrl_c_while_writing_keeps_the_earlier_run(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Defect: an interrupted rerun left config/URDFs/trajectory of the new run beside the
    metrics and figures of the old one (and exited 130 only here, 1 mid-simulation)."""
    import pin_dem.sim.reporting.outputs as outputs

    out = tmp_path / "run"
    sc = _short(tmp_path)
    assert main(["run", str(sc), "--out", str(out), "--quiet"]) == 0
    before = _snapshot(out)

    def interrupted(*_: object, **__: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "save", interrupted)  # Ctrl-C among the figures
    sc2 = _short(tmp_path, duration=0.03)  # a different run: its files differ
    assert main(["run", str(sc2), "--out", str(out), "--quiet"]) == 130
    assert "pin-dem: interrupted" in capsys.readouterr().err
    assert _snapshot(out) == before
    assert _siblings(out) == ["short.toml"]  # the staging folder is gone


def test_ctrl_c_during_the_simulation_exits_130(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """The samples taken are written as one whole run with status interrupted; exit 130."""
    from pin_dem import linalg

    real, calls = linalg.hadamard_ratio_fast, [0]

    def ratio(J: object) -> object:
        calls[0] += 1
        if calls[0] == 10:
            raise KeyboardInterrupt
        return real(J)

    monkeypatch.setattr(linalg, "hadamard_ratio_fast", ratio)
    out = tmp_path / "run"
    # the Python loop (the interruption is raised inside it; the default may compile)
    assert main(["run", str(_short(tmp_path)), "--out", str(out), "--quiet",
                 "--backend", "python"]) == 130
    assert "pin-dem: interrupted" in capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["samples"] == 9
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"


def test_out_holding_other_files_is_refused_before_the_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A run replaces its folder as a whole: `--out .` or `--out results` must not be it."""
    import pin_dem.sim.loop.run as run

    monkeypatch.setattr(run, "simulate", lambda *a, **k: pytest.fail("simulated"))
    (tmp_path / "notes.txt").write_text("keep me")
    assert main(["run", str(_short(tmp_path)), "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pin-dem: error:") and "holds no run" in err and "\n" not in err
    assert (tmp_path / "notes.txt").read_text() == "keep me"
    # an empty folder is fine (checked only, the run is patched out)
    from pin_dem.sim.reporting.io import check_run_dir

    (tmp_path / "empty").mkdir()
    check_run_dir(tmp_path / "empty")


def test_empty_out_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Defect: `--out ""` fell back to the default folder (run) or wrote into `.`."""
    for argv in (["run", str(_short(tmp_path)), "--out", "", "--quiet"],
                 ["paper", "--case", "nominal", "--out", ""],
                 ["study", "pressing", "--out", ""],
                 ["mujoco", "--out", ""],
                 ["dem", str(SCENARIOS.parent.parent / "urdf" / "uarm_sm.urdf"), "-o", ""]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err == "pin-dem: error: output '': is empty; give a " + (
            "file name" if argv[0] == "dem" else "folder"), (argv, err)


def test_viz_refuses_or_flags_an_incomplete_folder(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("meshcat")
    out = tmp_path / "run"
    assert main(["run", str(_short(tmp_path)), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    (out / "metrics.json").unlink()  # what an interrupted writer of an older version left
    assert main(["viz", str(out), "-o", str(tmp_path / "a.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pin-dem: error:") and "metrics.json missing" in err, err
    (out / "run.json").unlink()  # no list of files: replayed, with a warning
    assert main(["viz", str(out), "-o", str(tmp_path / "a.html")]) == 0
    err = capsys.readouterr().err
    assert "viz: warning:" in err and "may be incomplete" in err
    assert (tmp_path / "a.html").is_file()


def test_study_stops_on_ctrl_c(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    """Defect: the study marked the run interrupted, went on with the next and exited 0."""
    import pin_dem.sim.studies.common as common
    from pin_dem.sim.loop.run import RunResult

    calls, real = [], common._simulate

    def stopped(sc: object, **_: object) -> RunResult:
        calls.append(sc)
        res = real(sc.replace(sim={"duration": 0.01}))  # type: ignore[attr-defined]
        res.status, res.reason = "interrupted", "KeyboardInterrupt"
        return res

    monkeypatch.setattr(common, "_simulate", stopped)
    out = tmp_path / "study"
    assert main(["study", "constraint", "--quick", "--quiet", "--duration", "0.05",
                 "--out", str(out)]) == 130
    assert len(calls) == 1 and not out.exists()
    assert "pin-dem: interrupted" in capsys.readouterr().err


def test_study_checks_out_before_its_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """Defect: `study --out FILE` ran every simulation, then refused the file."""
    import pin_dem.sim.studies.common as common

    monkeypatch.setattr(common, "_simulate", lambda *a, **k: pytest.fail("simulated"))
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    assert main(["study", "pressing", "--quick", "--out", str(afile)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pin-dem: error:") and "is a file" in err and "\n" not in err
    assert afile.read_text() == "keep me"


def test_exit_statuses_are_documented() -> None:
    page = (SCENARIOS.parent.parent / "docs" / "reference" / "cli.md").read_text()
    text = " ".join(page.split())
    assert "Exit status of every command: 0 done; 1 `pin-dem run` whose run is not `ok`" in text
    assert "130 Ctrl-C, at any point" in text
