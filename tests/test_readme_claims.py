"""Every number and status the README states is the output of the command it names, and so are
the cheap claims of the docs pages (the example scenarios, the tutorials, the rows of the
paper's cases that `pin-dem run` reproduces alone). The runs are the shipped scenarios at full
length (about 1-9 s each); results of the long studies and campaigns are not rerun here (their
pages name their commands)."""

from __future__ import annotations

import functools
import re
import sys
from pathlib import Path
from typing import Any

import pytest

from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import Scenario, load_scenario, scenario_from_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
DOCS = ROOT / "docs"


@functools.cache
def _run(name: str, **changes: Any) -> tuple[str, str | None, dict[str, Any], Scenario]:
    """(status, reason, metrics, scenario) of a shipped scenario, or of a docs example."""
    sc = _examples().get(name) or load_scenario(name)
    for section, value in changes.items():
        sc = sc.replace(**{section: dict(value)})
    res = simulate(sc)
    return res.status, res.error, compute_metrics(res), sc


@functools.cache
def _examples() -> dict[str, Scenario]:
    text = (DOCS / "how-to" / "write-a-scenario.md").read_text()
    out = {}
    for block in re.findall(r"```toml\n(.*?)```", text, flags=re.S):
        sc = scenario_from_dict(tomllib.loads(block))
        out[sc.name] = sc
    return out


def _same(written: str, value: float) -> bool:
    """``value`` rounds to ``written`` at the digits written."""
    digits = len(written.split(".")[1]) if "." in written else 0
    return round(value, digits) == float(written)


def _check_row(name: str, status_cell: str, rms_cell: str) -> None:
    status, reason, m, _ = _run(name)
    m_status = re.fullmatch(r"`(\w+)`(.*)", status_cell.strip())
    assert m_status, status_cell
    assert status == m_status.group(1), (name, status, reason)
    rest = m_status.group(2)
    at = re.search(r"at t = ([\d.]+) s", rest)
    if at:
        assert reason is not None and f"t = {at.group(1)} s" in reason, (name, reason)
    force = re.search(r"max \\\|lambda - lambda_d\\\| ([\d.]+) > ([\d.]+)", rest)
    if force:
        assert _same(force.group(1), m["max_force_error"]), (name, m["max_force_error"])
        sc = _run(name)[3]  # the allowance: max(force_floor, force_relative max |lambda_d|)
        assert float(force.group(2)) == sc.tolerances.force_allowed(max(sc.reference.lambda_d))
    if rms_cell.strip() != "-":
        mm = re.fullmatch(r"([\d.]+) mm", rms_cell.strip())
        assert mm, rms_cell
        assert _same(mm.group(1), 1e3 * m["rms_tracking_error_m"]), (
            name, 1e3 * m["rms_tracking_error_m"])


def _rows(text: str) -> list[tuple[str, str, str]]:
    return re.findall(r"^\| `(?:pin-dem run )?(\w+)` \| (.+?) \| (.+?) \|$", text, flags=re.M)


README_ROWS = _rows(README)


def test_the_readme_has_its_table() -> None:
    assert [r[0] for r in README_ROWS] == ["paper_nominal", "paper_disturbed", "paper_force",
                                           "contact_sm", "spatial_plane"]


@pytest.mark.slow
@pytest.mark.parametrize("row", README_ROWS, ids=[r[0] for r in README_ROWS])
def test_readme_table(row: tuple[str, str, str]) -> None:
    _check_row(*row)


def _claims() -> list[tuple[str, Any]]:
    """(phrase of the README, check of the phrase against the runs' output)."""
    def nominal() -> dict[str, Any]:
        return _run("paper_nominal")[2]

    return [
        (r"its 0\.1 m travel", lambda: _run("paper_nominal")[3].reference.distance == (0.1,)),
        (r"the paper's lambda\^d = 0",
         lambda: _run("paper_nominal")[3].reference.lambda_d == (0.0,)),
        (r"negative in 43 % of the samples of `paper_nominal`",
         lambda: round(100 * nominal()["pull_fraction"]) == 43 and nominal()["min_lambda"] < 0),
        (r"loses the contact at 2 ms", lambda: "t = 0.0020 s" in str(_run("paper_force")[1])),
        (r"`contact_sm`: the multiplier never below zero",
         lambda: _run("contact_sm")[2]["min_lambda"] >= 0.0),
        (r"pushes it 0\.059 m\s+away in 6 s",
         lambda: _same("0.059", _run("contact_sm")[2]["com_drift_m"])
         and _run("contact_sm")[3].sim.duration == 6.0),
    ]


#: numbers that are not measurements: equation and section numbers, the licence
STRUCTURAL = [r"eqs?\. \(?\d+(-\d+)?\)?", r"\(\d+-\d+\)", r"section \d+", r"BSD-3-Clause",
              r"m c'' = f"]


def _prose(text: str) -> str:
    text = re.sub(r"```.*?```", "", text, flags=re.S)        # commands, verbatim
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)  # link targets
    text = re.sub(r"^\|.*\|$", "", text, flags=re.M)         # the table (checked above)
    return text


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(_claims())))
def test_readme_claim(index: int) -> None:
    phrase, check = _claims()[index]
    assert re.search(phrase, " ".join(README.split())), f"README no longer says {phrase!r}"
    assert check(), phrase


def _unchecked(readme: str) -> list[str]:
    """The numbers of the README's prose left after removing the checked phrases and the
    structural numbers (inline code names commands and files, it states no result)."""
    text = " ".join(_prose(readme).split())
    for phrase, _ in _claims():
        text = re.sub(phrase, "", text)
    for pat in STRUCTURAL:
        text = re.sub(pat, "", text)
    text = re.sub(r"`[^`]*`", "", text)
    return re.findall(r".{0,40}\d.{0,40}", text)


def test_every_number_of_the_readme_is_checked() -> None:
    left = _unchecked(README)
    assert not left, f"numbers in the README that no test checks: {left}"
    assert _unchecked(README + "\nThe plane tracks to 0.18 mm.\n")  # the check can fail


# -- the docs pages' cheap claims -------------------------------------------------------------

SCENARIO_PAGE = (DOCS / "how-to" / "write-a-scenario.md").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("row", _rows(SCENARIO_PAGE), ids=[r[0] for r in _rows(SCENARIO_PAGE)])
def test_example_scenarios_table(row: tuple[str, str, str]) -> None:
    _check_row(*row)


@pytest.mark.slow
def test_example_scenarios_prose() -> None:
    text = " ".join(SCENARIO_PAGE.split())
    _, _, m, _ = _run("spatial_press")
    assert "tracks to 1.55 mm" in text and _same("1.55", 1e3 * m["rms_tracking_error_m"])
    assert "(down to -0.085) in 23 % of the samples" in text
    assert _same("-0.085", m["min_lambda"]) and round(100 * m["pull_fraction"]) == 23
    status, _, mp, sc = _run("spatial_plane")
    assert "gives `ok`, 0.0043 mm RMS, the multiplier never below zero" in text
    assert status == "ok" and _same("0.0043", 1e3 * mp["rms_tracking_error_m"])
    assert mp["min_lambda"] >= 0.0 and sc.contact.unilateral and sc.reference.t_f == 3.0


@pytest.mark.slow
def test_tutorial_the_controller() -> None:
    text = " ".join((DOCS / "tutorials" / "the-controller.md").read_text().split())
    assert "status `ok`, RMS error along the line 0.1620 mm" in text
    status, _, m, _ = _run("paper_nominal")
    assert status == "ok" and _same("0.1620", 1e3 * m["rms_tracking_error_m"])
    assert "# ok 0.000115 0.438" in text
    status, _, m, _ = _run("paper_disturbed")
    assert status == "ok" and _same("0.000115", m["rms_tracking_error_m"])
    assert _same("0.438", m["pull_fraction"])
    assert "about 44 % of the run" in text and round(100 * m["pull_fraction"]) == 44
    base = m["rms_tracking_error_m"]
    off = _run("paper_disturbed", controller=(("kind", "hinf_no_nn"),))[2]
    fast = _run("paper_disturbed", controller=(("Z_inv", 100.0),))[2]
    assert "changes the error by about 1 %" in text
    assert abs(off["rms_tracking_error_m"] / base - 1) < 0.02
    assert "divides it by about 8" in text
    assert 7.5 <= base / fast["rms_tracking_error_m"] < 8.5


@pytest.mark.slow
def test_tutorial_pressing() -> None:
    text = " ".join((DOCS / "tutorials" / "pressing-on-a-surface.md").read_text().split())
    status, _, m, sc = _run("contact_sm")
    assert "It finishes `ok`, RMS error along the line 0.1551 mm" in text
    assert status == "ok" and _same("0.1551", 1e3 * m["rms_tracking_error_m"])
    assert "the multiplier never below zero" in text and m["min_lambda"] >= 0.0
    assert "pushed 0.059 m away over the 6 s" in text and _same("0.059", m["com_drift_m"])
    assert "lambda^d = 0.02 ramped in over 0.5 s and slides 0.1 m along it in 3 s" in text
    r = sc.reference
    assert (r.lambda_d, r.lambda_ramp, r.distance, r.t_f) == ((0.02,), 0.5, (0.1,), 3.0)
    assert "10 kg base" in text and sc.robot.sm_base_mass == 10.0
    assert "(`adaptive_hinf`) ends `contact_lost` at t = 1.6780 s" in text
    status, reason, _, _ = _run("contact_sm", controller=(("kind", "adaptive_hinf"),))
    assert status == "contact_lost" and "t = 1.6780 s" in str(reason)


#: rows of the paper's table (docs/results/paper.md) that one shipped scenario reproduces
PAPER_ROWS = {"nominal": "paper_nominal", "uncertain_only": "paper_uncertain_only",
              "disturbance_only": "paper_disturbance_only", "disturbed": "paper_disturbed",
              "force": "paper_force", "pressing": "paper_pressing",
              "sm_nominal": "paper_nominal_sm", "sm_disturbed": "paper_disturbed_sm"}


@pytest.mark.slow
@pytest.mark.parametrize("row", sorted(PAPER_ROWS))
def test_paper_results_rows(row: str) -> None:
    """Status, RMS and max error along the line and pulling fraction of `pin-dem paper`'s
    rows, against `pin-dem run` of the same scenario."""
    text = (DOCS / "results" / "paper.md").read_text()
    line = re.search(rf"^\| {row} \| (.*)$", text, flags=re.M)
    assert line, row
    cells = [c.strip() for c in line.group(1).split("|")]
    status, _, m, _ = _run(PAPER_ROWS[row])
    assert cells[0] == status
    assert _same(cells[1], 1e3 * m["rms_tracking_error_m"]), (row, m["rms_tracking_error_m"])
    assert _same(cells[2], 1e3 * m["max_tracking_error_m"]), (row, m["max_tracking_error_m"])
    assert round(100 * m["pull_fraction"]) == int(cells[5].rstrip("%")), row


@pytest.mark.slow
def test_studies_page_paper_pressing() -> None:
    """The `pin-dem run paper_pressing` sentence of docs/results/studies.md."""
    text = " ".join((DOCS / "results" / "studies.md").read_text().split())
    assert ("(`pin-dem run paper_pressing`: `degraded`, minimum contact force -0.56 mN, RMS error "
            "along the line 0.52 mm") in text
    assert "RMS force error 0.027, and lambda = 0.125 at 4 s against lambda^d = 0.05" in text
    assert "the base turns by 1.0 rad over the run" in text
    sc = load_scenario("paper_pressing")
    res = simulate(sc)
    m = compute_metrics(res)
    L = res.log.trimmed()
    assert res.status == "degraded" and _same("-0.56", 1e3 * m["min_contact_force_n"])
    assert "tolerances.base_attitude" in str(res.reason)
    assert _same("0.52", 1e3 * m["rms_tracking_error_m"]) and _same("0.027", m["rms_force_error"])
    assert L["t"][-1, 0] == pytest.approx(4.0)
    assert _same("0.125", float(L["lam"][-1, 0])) and float(L["lamd"][-1, 0]) == 0.05
    assert _same("1.0", m["base_attitude_drift_rad"])


@pytest.mark.slow
def test_contact_results_rows_of_the_shipped_scenarios() -> None:
    """Two rows of `pin-dem study contact` (docs/results/contact.md) are shipped scenarios:
    the strict SM case at lambda_d = 0.02, travel +0.1 m is `contact_sm`, the spatial case is
    `contact_spatial`; `pin-dem run` of each gives the study's numbers."""
    text = (DOCS / "results" / "contact.md").read_text()
    row = "| sm strict lambda_d=0.02 d=+0.1 | ok | 0.155 | 0.00267 | 0 |"
    assert row in text
    status, _, m, _ = _run("contact_sm")
    assert status == "ok" and _same("0.155", 1e3 * m["rms_tracking_error_m"])
    assert _same("0.00267", m["max_force_error"]) and m["min_lambda"] >= 0.0
    assert ("| sm strict lambda_d=0.02 d=+0.1 | ok 0.16 mm | contact_lost at 1.68 s |"
            in text)
    status, reason, _, _ = _run("contact_sm", controller=(("kind", "adaptive_hinf"),))
    assert status == "contact_lost" and "t = 1.6780 s" in str(reason)
    assert "| spatial sm strict | ok | 0.000198 | 0.00289 |" in text
    status, _, m, _ = _run("contact_spatial")
    assert status == "ok" and _same("0.000198", 1e3 * m["rms_tracking_error_m"])
    assert _same("0.00289", m["max_force_error"])
