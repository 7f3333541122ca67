"""What a campaign runs (:class:`CampaignSpec`) and what its directory records:
``campaign.json``, ``command.txt`` and ``scenario.toml``, the union of every run in it."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pin_dem.sim.campaign.errors import CampaignError
from pin_dem.sim.campaign.sampling import CONTROLLERS
from pin_dem.sim.reporting.io import atomic_write_json, atomic_write_text
from pin_dem.sim.setup.scenario import MonteCarloConfig, Scenario, scenario_to_toml

BACKENDS = ("auto", "python", "reference", "compiled", "compiled-c")
#: the largest ``--trials``: pairs are generated lazily, but the table, the set of finished
#: pairs read on a rerun and the summary hold one entry per row
MAX_TRIALS = 1_000_000
#: rows per Parquet part by default (``--flush-every``; ``--flush-seconds`` flushes a slower
#: campaign sooner): the client writes a part of 20 campaign rows in about 8 ms (0.40 ms a
#: row), one of 200 rows in about 32 ms (0.16 ms a row), CPU that workers on the same
#: machine lack; 200 rows are about a second of a compiled campaign, and fewer files to read
FLUSH_EVERY = 200
#: ``[montecarlo]`` keys added after campaigns were first recorded (see :attr:`identity`)
LATER_MONTECARLO_KEYS = ("travel", "reverse", "friction")


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs: the base scenario, trials 0..trials-1, controllers, seed."""

    base: Scenario
    trials: int
    controllers: tuple[str, ...]
    seed: int
    backend: str = "auto"

    def validate(self) -> None:
        if not 1 <= self.trials <= MAX_TRIALS:
            raise CampaignError(f"--trials must be between 1 and {MAX_TRIALS:_}, got "
                                f"{self.trials:_}")
        if not self.controllers:
            raise CampaignError("--controllers: give at least one controller")
        unknown = [c for c in self.controllers if c not in CONTROLLERS]
        if unknown:
            raise CampaignError(f"--controllers: unknown {unknown[0]!r} (choose from "
                                f"{', '.join(CONTROLLERS)})")
        if len(set(self.controllers)) != len(self.controllers):
            raise CampaignError("--controllers: a controller is listed twice")
        if self.seed < 0:
            raise CampaignError(f"--seed must be >= 0, got {self.seed}")
        if self.backend not in BACKENDS:
            raise CampaignError(f"--backend must be one of {BACKENDS}, got {self.backend!r}")

    @property
    def identity(self) -> dict[str, Any]:
        """What rows of one campaign share (a rerun must match it to append). The
        ``[montecarlo]`` keys added later enter it only when set off their defaults (which
        leave the draws as they were), so an older campaign's directory keeps its id."""
        scenario = self.base.to_dict()
        defaults = dataclasses.asdict(MonteCarloConfig())
        for key in LATER_MONTECARLO_KEYS:
            if scenario["montecarlo"][key] == defaults[key]:
                del scenario["montecarlo"][key]
        return {"scenario": scenario, "seed": self.seed, "backend": self.backend}

    @property
    def campaign_id(self) -> str:
        """A hash of :attr:`identity`, numbers as floats (1 and 1.0 are the same value)."""
        text = json.dumps(_as_floats(self.identity), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:10]


def _as_floats(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _as_floats(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_as_floats(v) for v in obj]
    if isinstance(obj, int) and not isinstance(obj, bool):
        return float(obj)
    return obj


def check_record(out: Path, spec: CampaignSpec) -> dict[str, Any] | None:
    """The ``campaign.json`` of ``out`` (None if there is none), refusing another campaign's
    directory. Reads only: safe before the cluster is reachable and the lock is taken."""
    meta_path = Path(out) / "campaign.json"
    if not meta_path.is_file():
        return None
    try:
        old: dict[str, Any] = json.loads(meta_path.read_text())
    except ValueError as exc:
        raise CampaignError(f"{meta_path} is not JSON ({exc}); use another --out") from None
    if old.get("campaign_id") != spec.campaign_id:
        was = old.get("backend")
        if was in BACKENDS and was != spec.backend and dataclasses.replace(
                spec, backend=was).campaign_id == old.get("campaign_id"):
            raise CampaignError(f"{out} holds this campaign run with --backend {was} (this "
                                f"one: {spec.backend}); rerun with --backend {was}, or use "
                                "another --out")
        raise CampaignError(f"{out} holds a campaign of another scenario, seed or backend "
                            f"(id {old.get('campaign_id')}, this one {spec.campaign_id}); "
                            "use another --out")
    return old


def recorded_spec(spec: CampaignSpec, old: dict[str, Any] | None) -> CampaignSpec:
    """The campaign a directory records once ``spec`` has run in it: the union of the
    trials and controllers (a rerun of a subset never shrinks the record)."""
    if old is None:
        return spec
    controllers = [*old.get("controllers", []),
                   *(c for c in spec.controllers if c not in old.get("controllers", []))]
    return dataclasses.replace(spec, trials=max(int(old.get("trials", 0)), spec.trials),
                               controllers=tuple(controllers))


def prepare_dir(out: Path, spec: CampaignSpec, command: Sequence[str]) -> CampaignSpec:
    """Write (or check, on a rerun) ``scenario.toml``, ``campaign.json`` and ``command.txt``;
    return the recorded campaign (see :func:`recorded_spec`). Files are rewritten only when
    the record grows (a subset rerun leaves them as they are)."""
    out.mkdir(parents=True, exist_ok=True)
    old = check_record(out, spec)
    record = recorded_spec(spec, old)
    if old is not None and (record.trials, list(record.controllers)) == \
            (old.get("trials"), old.get("controllers")):
        return record
    atomic_write_text(out / "scenario.toml", scenario_to_toml(
        spec.base, header=f"base scenario of the Monte Carlo campaign in {out}"))
    cmd = " ".join(command)
    rerun = " ".join(rerun_command(out, record))
    atomic_write_json(out / "campaign.json", {
        "campaign_id": spec.campaign_id, "seed": spec.seed, "trials": record.trials,
        "controllers": list(record.controllers), "backend": spec.backend, "command": cmd,
        "rerun": rerun, "scenario": spec.base.name})
    atomic_write_text(out / "command.txt", f"# as given\n{cmd}\n# rerun or resume from this "
                      f"directory (same draws, runs only the missing rows)\n{rerun}\n")
    return record


def rerun_command(out: Path, spec: CampaignSpec) -> list[str]:
    """The command that reruns (resumes) the campaign from its own directory."""
    return ["pin-dem", "montecarlo", str(out / "scenario.toml"), "--trials", str(spec.trials),
            "--controllers", ",".join(spec.controllers), "--seed", str(spec.seed),
            "--backend", spec.backend, "--out", str(out)]
