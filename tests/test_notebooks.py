"""The notebooks in notebooks/: committed without outputs, and each runs unattended (quick mode,
PIN_DEM_QUICK=1) in under a minute, writing its figures under PIN_DEM_RESULTS only."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="test extra not installed (nbformat)")
nbclient = pytest.importorskip("nbclient", reason="test extra not installed (nbclient)")
pytest.importorskip("ipykernel", reason="test extra not installed (ipykernel)")

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = ("01_dynamics_queries", "02_controller_tuning", "03_reproduce_paper")
FIGURES = {  # at least these files, per notebook
    "01_dynamics_queries": ["equivalence.png"],
    "02_controller_tuning": ["sweeps.png", "comparison.png", "closed_loop_tuned.png",
                             "interactive.png"],
    "03_reproduce_paper": ["figures_2_and_3.png", "nominal_vs_disturbed.png"],
}


def test_every_notebook_is_listed():
    assert sorted(p.stem for p in NB_DIR.glob("*.ipynb")) == sorted(NOTEBOOKS)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_without_outputs(name):
    nb = nbformat.read(NB_DIR / f"{name}.ipynb", as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code
    for cell in code:
        assert cell.outputs == [], f"{name}: a cell has outputs (strip them)"
        assert cell.execution_count is None, f"{name}: a cell has an execution count"
    assert "widgets" not in nb.metadata


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs(name, tmp_path, monkeypatch):
    monkeypatch.setenv("PIN_DEM_QUICK", "1")
    monkeypatch.setenv("PIN_DEM_RESULTS", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NB_DIR / f"{name}.ipynb", as_version=4)
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(NB_DIR)}})
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError on the first failing cell
    elapsed = time.perf_counter() - t0
    assert elapsed < 60, f"{name} took {elapsed:.1f} s"
    out = tmp_path / "notebooks" / name
    for fig in FIGURES[name]:
        assert (out / fig).stat().st_size > 5_000, fig
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.outputs)
    assert "quick mode" in text
    assert "Traceback" not in text
    if name == "02_controller_tuning":  # the k0 slider moved from code re-ran the loop
        moved = re.search(r"k0 = 55 -> 200: rms tracking error (\S+) -> (\S+) mm", text)
        assert moved and float(moved[1]) != float(moved[2]), text[-2000:]
