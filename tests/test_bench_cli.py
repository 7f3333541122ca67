"""``pin-dem bench --quick`` runs every section and writes the report it promises (a smoke
test: benchmarks are never timed or asserted here). MuJoCo and roboticstoolbox-python are
optional ([bench] extra): without them their section says so instead of failing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pin_dem.sim import bench
from pin_dem.sim.bench import closed_loop, queries
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario


def test_bench_quick_writes_every_section(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "pin_dem.sim.cli", "bench", "--quick", "--json", str(out), "--out",
         str(tmp_path / "fig")], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["meta"]["quick"] is True
    assert {"queries", "closed_loop", "floor", "external", "scaling", "trials"} <= set(report)
    loops = {r["loop"] for r in report["closed_loop"]}
    assert {"python", "python_reference"} <= loops
    shipped = {p.stem for p in bench.SCENARIO_DIR.glob("*.toml")}
    assert {r["scenario"] for r in report["closed_loop"] if r["loop"] == "python"} == shipped
    assert all(r["us_per_period"] > 0 for r in report["closed_loop"])
    assert report["floor"]["period_us"] > 0
    for key in ("mujoco", "rtb"):
        ext = report["external"][key]
        assert ext["available"] or "not installed" in ext["reason"]
    assert [r["processes"] for r in report["trials"]] == [1, 2]
    assert (tmp_path / "fig" / "scaling.png").is_file()
    assert (tmp_path / "fig" / "scaling.svg").is_file()
    assert json.loads((tmp_path / "fig" / "scaling.json").read_text()) == report["scaling"]
    assert "speed" not in report  # minutes: on request only (tests/test_bench_speed.py)
    assert "floor" in proc.stdout


def test_register_loop_adds_an_entry() -> None:
    """A backend (e.g. a compiled one) joins the closed-loop table through the registry."""
    calls = []

    def run(setup):  # noqa: ANN001, ANN202
        calls.append(setup.scenario.name)
        return simulate(setup, backend="python")

    bench.register_loop("test_backend", run, "a test entry")
    try:
        rows = bench.bench_closed_loop(0.01, 1, loops=["python", "test_backend"])
    finally:
        del bench.LOOPS["test_backend"]
    assert {r["loop"] for r in rows} == {"python", "test_backend"}
    assert len(calls) == len({p.stem for p in bench.SCENARIO_DIR.glob("*.toml")})


def test_mjcf_and_dh_models_agree_with_pinocchio() -> None:
    """The converted models the comparison times are the same robots (else the ratios would
    compare different work)."""
    import pytest

    pytest.importorskip("mujoco")
    ext = bench.bench_mujoco(1, 1e-4)
    assert ext["agreement"]["arm_mass_matrix_rel"] < 1e-10
    assert ext["agreement"]["arm_accel_at_rest_rel"] < 1e-8  # 1e-12 inertia regularisation
    pytest.importorskip("roboticstoolbox")
    rtb = bench.bench_rtb(1, 1e-4)
    assert max(rtb["agreement"].values()) < 1e-12
    assert np.isfinite([r["rtb_us"] for r in rtb["results"]]).all()


def test_closed_loop_times_a_run_whose_real_contact_separates() -> None:
    """A MuJoCo run that loses its contact (an outcome of the physics, at 0.29 s for
    paper_disturbed_mujoco) is still a timed run: ``pin-dem bench`` crashed on it with the
    full 1 s duration, which the quick runs (0.05 s) never reached."""
    import pytest

    pytest.importorskip("mujoco")
    sc = load_scenario("paper_disturbed_mujoco").replace(sim={"duration": 0.35})
    us = closed_loop._per_period(bench.LOOPS["python"], sc)
    assert np.isfinite(us) and us > 0


@pytest.mark.parametrize("urdf", ["uarm_dem", "spatial3_dem"])
def test_inline_comparators_compute_what_the_queries_return(urdf: str) -> None:
    """The 'inline' column times the same math written in plain numpy: it must give the
    queries' results (else the ratio would compare different work)."""
    from pin_dem import DEMModel
    from pin_dem.examples import urdf_path

    dem = DEMModel.from_urdf(urdf_path(urdf))
    q, v, *_ = queries._state(dem)
    inline = bench.inline_calls(dem)

    def close(a: np.ndarray, b: np.ndarray) -> None:
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))

    close(inline["task_vector"](), dem.task_vector(q))
    close(inline["task_jacobian"](), dem.task_jacobian(q))
    close(inline["task_jacobian_dot"](), dem.task_jacobian_dot(q, v))
    tm, td = dem.task_mass(q), dem.task_dynamics(q, v)
    for a, b in zip(inline["task_mass"](), (tm.p, tm.J, tm.J_inv, tm.M_ef), strict=True):
        close(a, b)
    for a, b in zip(inline["task_dynamics"](), (td.p, td.J, td.J_inv, td.M_ef, td.Jdot, td.C_ef),
                    strict=True):
        close(a, b)


def test_each_loop_entry_runs_the_loop_it_names() -> None:
    """Defect: the 'python' entry called ``simulate(setup)``, whose default backend (auto)
    runs generated C, so the closed-loop table timed the compiled path under the Python
    loop's name."""
    from pin_dem.sim.setup.build import build

    sc = load_scenario("paper_disturbed").replace(sim={"duration": 0.01})
    assert bench.LOOPS["python"].run(build(sc)).backend == "python"
    assert bench.LOOPS["python_reference"].run(build(sc)).backend == "reference"
