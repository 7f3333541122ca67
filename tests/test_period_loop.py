"""The compiled runs' period loop (``sim.loop.compiled.native.PeriodLoop``): the generated
period with a plain C loop around it gives the same bits as CasADi's ``mapaccum`` chunk of
the same period (the reference it replaced), for full chunks and remainders, with and without
sensor noise, on the DEM and the SM plant; bad arrays are refused before any C runs."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from pin_dem.sim.loop.compiled import native  # noqa: E402
from pin_dem.sim.loop.compiled.loop import CompiledLoop, _chunk_of  # noqa: E402
from pin_dem.sim.setup.build import build  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.skipif(native.shutil.which("gcc") is None
                                and native.shutil.which("cc") is None, reason="no C compiler")


def _loop(name: str, **replace) -> CompiledLoop:
    sc = load_scenario(name)
    if replace:
        sc = sc.replace(**replace)
    return CompiledLoop.build(build(sc), codegen=True, verbose=False)


def _mapaccum_rows(loop: CompiledLoop, x0, s, w, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The reference: CasADi's mapaccum chunk of ``n`` periods, in its virtual machine."""
    ev = native.Evaluator(_chunk_of(loop.period, n, "chunk"), loop.layout.nx, loop.layout.ny,
                          n, 1)
    X, Y = ev(x0, s, w, loop.theta)
    return X.T.copy(), Y.T.copy()


@pytest.mark.parametrize("name,n,noise", [
    ("paper_disturbed", 500, False),   # a full chunk
    ("paper_disturbed", 37, False),    # a remainder
    ("paper_disturbed", 120, True),    # sensor noise in w
    ("paper_disturbed_sm", 90, True),  # the free-floating SM plant
])
def test_period_loop_gives_the_mapaccum_chunks_bits(name: str, n: int, noise: bool) -> None:
    loop = _loop(name)
    ev = loop._one_trial(n)
    assert isinstance(ev, native.LoopEvaluator)
    rng = np.random.default_rng(3)
    x0 = loop.x0()
    s = np.arange(n, dtype=float) * loop.setup.scenario.sim.substeps
    w = rng.normal(0.0, 1e-4, (n, loop.period.size1_in(2))) if noise else None
    Y = np.empty((n, loop.layout.ny))
    x_end = ev.into(x0, s, Y, w, loop.theta).copy()
    X_ref, Y_ref = _mapaccum_rows(loop, x0, s, np.zeros((n, loop.period.size1_in(2))) if w is None
                                  else w, n)
    assert np.isfinite(Y).all() and np.abs(Y).max() > 0
    assert np.array_equal(Y, Y_ref)
    assert np.array_equal(x_end, X_ref[-1])
    assert np.array_equal(ev.state(n // 2), X_ref[n // 2 - 1])
    if noise:  # the noise reaches the period: without it the rows differ
        Y0 = np.empty_like(Y)
        ev.into(x0, s, Y0, None, loop.theta)
        assert not np.array_equal(Y0, Y)


def test_period_loop_refuses_bad_arrays_before_running() -> None:
    loop = _loop("paper_disturbed")
    ev = loop._one_trial(10)
    x0, s, Y = loop.x0(), np.arange(10.0), np.empty((10, loop.layout.ny))
    with pytest.raises(ValueError, match="shape"):
        ev.into(x0[:-1], s, Y, None, loop.theta)
    with pytest.raises(ValueError, match="C-contiguous"):
        ev.into(x0, s, np.empty((loop.layout.ny, 10)).T, None, loop.theta)
    with pytest.raises(ValueError, match="rows"):
        ev.into(x0, s, np.empty((11, loop.layout.ny)), None, loop.theta)
    with pytest.raises(ValueError, match="exceed"):
        big = loop.chunk + 1
        ev.into(x0, np.arange(float(big)), np.empty((big, loop.layout.ny)), None, loop.theta)
    with pytest.raises(ValueError, match="theta"):
        ev.into(x0, s, Y, None, None)


def test_a_compiled_run_with_a_remainder_equals_its_reference_twin() -> None:
    """A run whose sample count is no multiple of the chunk (the remainder runs in the loop
    too) equals the Python loop's reference twin to 1e-10."""
    from compiled_helpers import max_log_difference

    from pin_dem.sim.loop.run import simulate

    sc = load_scenario("paper_disturbed").replace(sim={"duration": 0.733})
    c = simulate(sc, backend="compiled-c")
    r = simulate(sc, backend="reference")
    assert c.backend == "compiled-c" and c.status == r.status == "ok"
    assert len(c.log.trimmed()["t"]) == len(r.log.trimmed()["t"]) == 734
    name, d = max_log_difference(c, r)
    assert d < 1e-10, (name, d)


@pytest.mark.parametrize("backend", ["compiled-c", "compiled"])
def test_runs_of_one_structure_in_threads_share_no_state(backend: str) -> None:
    """Compiled runs of one structure in two threads at once (a threaded dask worker; the C
    runs without the GIL) give each the bits of the same run alone: every thread has its own
    callers' buffers."""
    import threading

    from pin_dem.sim.loop.run import simulate

    base = load_scenario("paper_disturbed").replace(sim={"duration": 1.0})
    gains = [40.0 + 1.5 * i for i in range(12)]
    alone = {k: simulate(base.replace(controller={"k0": k}), backend=backend) for k in gains}
    got: dict[float, object] = {}

    def worker(ks) -> None:
        for k in ks:
            got[k] = simulate(base.replace(controller={"k0": k}), backend=backend)

    threads = [threading.Thread(target=worker, args=(gains[i::2],)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in gains:
        a, b = alone[k].log.trimmed(), got[k].log.trimmed()  # type: ignore[attr-defined]
        assert got[k].backend == backend  # type: ignore[attr-defined]
        assert all(np.array_equal(a[c], b[c]) for c in a), k


def test_the_period_loops_file_is_one_whose_lines_cflags_counts(tmp_path, monkeypatch) -> None:
    """The loop is compiled from one file holding the period's code and the loop, so a large
    period (the arms') gets cflags' -O1 (a file that only included it would count a few
    lines and get -O3, three times slower to build)."""
    monkeypatch.setenv("PIN_DEM_CACHE", str(tmp_path))  # nothing cached: it compiles
    monkeypatch.setattr(native, "LARGE_LINES", 200)
    seen: list[tuple[str, tuple[str, ...]]] = []
    cflags = native.cflags

    def spy(src):
        got = cflags(src)
        seen.append((src.read_text(), got))
        return got

    monkeypatch.setattr(native, "cflags", spy)
    loop = _loop("paper_disturbed")
    native.PeriodLoop(loop.period, "linecount", verbose=False)
    [(text, flags)] = seen
    assert "pin_dem_period_loop" in text and "casadi_real" in text.split("pin_dem_period_loop")[0]
    assert text.count("\n") > 200 and "-O1" in flags and "-O3" not in flags
