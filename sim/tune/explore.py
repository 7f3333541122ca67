"""Sliders over the closed loop: the paper law's gains and a scenario's main knobs, each change
re-simulated and redrawn (the ``[notebook]`` extra, ipywidgets).

:func:`scenario_at` maps knob values onto a scenario (no widgets involved, so it is testable and
scriptable); :class:`Explorer` runs the closed loop at those values against the scenario's own
run and draws both; :meth:`Explorer.widget` puts sliders on :meth:`Explorer.update`::

    from pin_dem.sim.tune.explore import Explorer
    ex = Explorer(load_scenario("paper_disturbed"))
    display(ex.widget())          # in Jupyter; each released slider re-runs the loop

The knobs (:data:`KNOBS`): p (eq. 9), k0 (eq. 19), k_lambda (eq. 20), Z_inv (eq. 22), a factor
on the disturbance amplitude, a factor on the plant's deviation from the model and the run's
duration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt

from pin_dem.errors import PinDemError
from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.loop.run import RunResult, simulate
from pin_dem.sim.reporting.figures import comparison_figure, save
from pin_dem.sim.setup.scenario import Scenario


@dataclass(frozen=True)
class Knob:
    """One slider: the knob's range ``[lo, hi]``, on a log scale when ``log``."""

    name: str
    label: str
    lo: float
    hi: float
    log: bool
    doc: str


#: the sliders, in display order
KNOBS: tuple[Knob, ...] = (
    Knob("p", "p [1/s]", 0.2, 20.0, True, "error filter s2 = e_dot + p e, eq. (9)"),
    Knob("k0", "k0", 5.0, 500.0, True, "position gain, eq. (19)"),
    Knob("k_lambda", "k_lambda", 0.01, 5.0, True, "force gain, eq. (20)"),
    Knob("Z_inv", "Z_inv", 0.01, 100.0, True, "adaptation rate Z^-1, eq. (22)"),
    Knob("disturbance", "disturbance x", 0.0, 5.0, False,
         "factor on disturbance.amplitude (no effect when disturbance.kind = 'none')"),
    Knob("uncertainty", "uncertainty x", 0.0, 2.0, False,
         "factor on the plant's deviation from the model: delta -> 1 + x (delta - 1); "
         "0 = the nominal plant, 1 = the scenario's"),
    Knob("duration", "duration [s]", 0.5, 8.0, False, "sim.duration [s]"),
)
_GAINS = ("p", "k0", "k_lambda", "Z_inv")
_FACTORS = ("mass", "inertia", "length", "com")


def knob_values(sc: Scenario) -> dict[str, float]:
    """The knobs at the scenario's own values (factors 1)."""
    c = sc.controller
    return {"p": c.p, "k0": c.k0, "k_lambda": c.k_lambda, "Z_inv": c.Z_inv,
            "disturbance": 1.0, "uncertainty": 1.0, "duration": sc.sim.duration}


def scenario_at(base: Scenario, **values: float) -> Scenario:
    """``base`` with the knobs of :data:`KNOBS` set to ``values`` (the others as in ``base``).

    An unknown knob, or a value the scenario rejects (e.g. k0 <= 0, a factor that makes a mass
    non-positive), raises :class:`~pin_dem.errors.PinDemError` naming it.
    """
    names = [k.name for k in KNOBS]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise PinDemError(f"unknown knob(s) {unknown}, expected some of {names}")
    sc = base
    gains = {k: float(v) for k, v in values.items() if k in _GAINS}
    if gains:
        sc = sc.replace(controller=gains)
    if "disturbance" in values:
        a = float(values["disturbance"])
        if not (a >= 0 and math.isfinite(a)):
            raise PinDemError(f"knob disturbance: factor must be >= 0, got {a}")
        sc = sc.replace(disturbance={"amplitude": tuple(a * x for x in base.disturbance.amplitude)})
    if "uncertainty" in values:
        s = float(values["uncertainty"])
        u = base.uncertainty
        scaled: dict[str, Any] = {f: 1.0 + s * (getattr(u, f) - 1.0) for f in _FACTORS}
        for f in _FACTORS:
            scaled[f"link_{f}"] = tuple(1.0 + s * (x - 1.0) for x in getattr(u, f"link_{f}"))
        sc = sc.replace(uncertainty=scaled)
    if "duration" in values:
        sc = sc.replace(sim={"duration": float(values["duration"])})
    return sc


class Explorer:
    """The closed loop of ``base`` at knob values, drawn against the run of ``base``'s own gains
    at the same scenario knobs (disturbance, uncertainty, duration), labelled ``label``.

    ``backend`` goes to :func:`~pin_dem.sim.loop.run.simulate` (``"auto"``: the compiled loop where
    the ``[fast]`` extra allows, else the Python loop; a gain change reuses the compiled
    function, its numbers are inputs). With ``out_dir``
    every redraw is also saved there as ``interactive.png`` and ``.svg``.
    """

    def __init__(self, base: Scenario, backend: str = "auto",
                 out_dir: Path | None = None, label: str = "scenario's own gains") -> None:
        self.base = base
        self.backend = backend
        self.out_dir = out_dir
        self.label = label
        self.values = knob_values(base)
        self._baselines: dict[tuple[float, ...], tuple[RunResult, dict[str, Any]]] = {}
        self.baseline = self._baseline(self.values)  # own gains, the latest scenario knobs
        self.last: tuple[RunResult, dict[str, Any]] | None = None  # the latest slider run
        self.figure: plt.Figure | None = None  # the latest redraw (closed, kept for display)
        self.error: str | None = None  # why the latest values were rejected, if they were

    def _run(self, sc: Scenario) -> tuple[RunResult, dict[str, Any]]:
        res = simulate(sc, backend=self.backend)
        return res, compute_metrics(res)

    def _baseline(self, values: dict[str, float]) -> tuple[RunResult, dict[str, Any]]:
        knobs = {k: v for k, v in values.items() if k not in _GAINS}
        key = tuple(knobs.values())
        if key not in self._baselines:
            self._baselines[key] = self._run(scenario_at(self.base, **knobs))
        return self._baselines[key]

    def run(self, **values: float) -> tuple[RunResult, dict[str, Any]]:
        """Simulate at ``values`` (unchanged knobs keep their last values): result, metrics.
        The own gains' run at the same scenario knobs is :attr:`baseline` (run once per set)."""
        merged = {**self.values, **values}
        sc = scenario_at(self.base, **merged)
        self.baseline = self._baseline(merged)
        self.values = merged
        self.last = self._run(sc)
        return self.last

    def draw(self) -> plt.Figure:
        """Tracking and force errors of the latest run against :attr:`baseline`."""
        if self.last is None:
            self.run()
        assert self.last is not None
        (res0, m0), (res, m) = self.baseline, self.last
        shown = ", ".join(f"{k}={v:.3g}" for k, v in self.values.items())
        fig = comparison_figure([(self.label, res0), ("sliders", res)],
                                f"{self.base.name}: {shown}\nrms e: {self.label} "
                                f"{1e3 * m0['rms_tracking_error_m']:.4f} mm, sliders "
                                f"{1e3 * m['rms_tracking_error_m']:.4f} mm")
        if self.out_dir is not None:
            save(fig, self.out_dir / "interactive")  # also closes it
        else:
            plt.close(fig)
        self.figure = fig
        return fig

    def update(self, **values: float) -> None:
        """The sliders' callback: re-simulate, print one line of metrics, redraw."""
        from IPython.display import display

        try:
            _, m = self.run(**values)
        except PinDemError as exc:  # a value the scenario or the gain design rejects
            self.error = str(exc)
            print(f"rejected: {exc}")
            return
        self.error = None
        print(f"status {m['status']}: rms e {1e3 * m['rms_tracking_error_m']:.4f} mm, rms "
              f"lambda err {m['rms_force_error']:.3e}, max|tau| {m['max_torque_nm']:.4f} N m")
        display(self.draw())

    def sliders(self, continuous_update: bool = False) -> dict[str, Any]:
        """One ipywidgets slider per knob, at the current values."""
        try:
            import ipywidgets as w
        except ImportError as exc:
            from pin_dem.install import install_hint
            raise PinDemError(f"the sliders need ipywidgets ({install_hint('notebook')})") \
                from exc
        out: dict[str, Any] = {}
        style = {"description_width": "initial"}
        for k in KNOBS:
            v = min(max(self.values[k.name], k.lo), k.hi)
            common = {"value": v, "description": k.label, "tooltip": k.doc,
                      "continuous_update": continuous_update, "style": style}
            if k.log:
                out[k.name] = w.FloatLogSlider(base=10.0, min=math.log10(k.lo),
                                               max=math.log10(k.hi), step=0.02,
                                               readout_format=".3g", **common)
            else:
                out[k.name] = w.FloatSlider(min=k.lo, max=k.hi, step=(k.hi - k.lo) / 100,
                                            readout_format=".3g", **common)
        return out

    def widget(self, continuous_update: bool = False) -> Any:
        """The sliders on :meth:`update` (``ipywidgets.interactive``; it runs once at once).
        ``continuous_update=False``: a run per released slider, not per pixel dragged."""
        import ipywidgets as w

        return w.interactive(self.update, **self.sliders(continuous_update))
