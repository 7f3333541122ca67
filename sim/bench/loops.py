"""The loop registry of the ``closed_loop`` section: every way to run a built setup's closed
loop (a ``simulate`` backend), timed side by side (:func:`register_loop`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pin_dem.sim.bench.timing import baseline_loop
from pin_dem.sim.loop.run import RunResult, simulate
from pin_dem.sim.setup.build import Setup


@dataclass(frozen=True)
class LoopEntry:
    """A way to run a built setup's closed loop (a ``simulate`` backend)."""

    name: str
    run: Callable[[Setup], RunResult]
    description: str
    #: untimed preparation (e.g. building a compiled period); returns the timed run
    prepare: Callable[[Setup], Callable[[], RunResult]] | None = None


LOOPS: dict[str, LoopEntry] = {}


def register_loop(name: str, run: Callable[[Setup], RunResult], description: str,
                  prepare: Callable[[Setup], Callable[[], RunResult]] | None = None) -> None:
    """Add a closed-loop entry to the benchmark (e.g. a compiled backend:
    ``register_loop("compiled", lambda s: simulate(s, backend="compiled"), "...")``);
    ``prepare(setup)``, when given, does the untimed work and returns the timed run."""
    LOOPS[name] = LoopEntry(name, run, description, prepare)


# the Python loop named: simulate's default backend (auto) would run generated C
register_loop("python", lambda s: simulate(s, backend="python"),
              "pin_dem.sim.loop.run.simulate(backend='python') (the fast Python path)")
register_loop("python_reference", lambda s: simulate(s, reference=True),
              "simulate(reference=True), the slow clear twin")


def _register_baseline() -> None:
    """The frozen pre-optimisation loop (``benchmarks/baseline_loop.py``), from a source
    checkout only (absent from an installed wheel, see ``timing.BASELINE_ABSENT``)."""
    run = baseline_loop()
    if run is not None:
        register_loop("baseline", run,
                      "frozen copy of the loop before issue 11 (benchmarks/baseline_loop.py)")


_register_baseline()


def _register_compiled() -> None:
    """The compiled batch path (``[fast]`` extra), in CasADi's virtual machine and as
    generated C; absent when casadi is not installed (no Python fallback is timed under a
    compiled name)."""
    from pin_dem.sim.loop.compiled import available

    if available() is not None:
        return
    from pin_dem.sim.loop.compiled.loop import CompiledLoop, simulate_compiled

    def prepared(codegen: bool) -> Callable[[Setup], Callable[[], RunResult]]:
        def prepare(setup: Setup) -> Callable[[], RunResult]:
            # build the chunk functions (and generate and compile the C, cached) outside the
            # timing, for both: building a 1000-period mapaccum is ~30 ms of CasADi work
            loop = CompiledLoop.build(setup, codegen=codegen).prepare()
            return loop.run
        return prepare

    register_loop("compiled", lambda s: simulate_compiled(s),
                  "simulate(backend='compiled'): CasADi VM over mapaccum chunks "
                  "(period built before timing)", prepared(False))
    register_loop("compiled-c", lambda s: simulate_compiled(s, codegen=True),
                  "simulate(backend='compiled-c'): generated C, gcc -O3 (compiled before "
                  "timing)", prepared(True))


_register_compiled()
