"""The exported animation in a real browser: headless Chromium (Debian's ``chromium``) loads
the page offline, runs it without JavaScript errors or network requests, draws both robots,
and plays the animation in real time (two screenshots differ, the animation clock advances
with the wall clock)."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

pytest.importorskip("meshcat", reason="viz extra not installed: pip install -e '.[viz]'")
Image = pytest.importorskip("PIL.Image", reason="Pillow needed to read screenshots")

from viz_helpers import make_run  # noqa: E402

from pin_dem.sim.viz.chromium import Chromium, find_chromium  # noqa: E402
from pin_dem.sim.viz.replay import load_replay  # noqa: E402
from pin_dem.sim.viz.scene import COLORS, export_html  # noqa: E402

pytestmark = pytest.mark.browser
CHROMIUM = find_chromium()
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="Chromium not found on PATH: apt-get install chromium "
    "(CI installs it in .ci/system-deps.sh), or set $CHROMIUM")


def _rgb(hex_color: int) -> np.ndarray:
    return np.array([(hex_color >> 16) & 255, (hex_color >> 8) & 255, hex_color & 255])


def _near(img: np.ndarray, color: int, tol: float = 60.0) -> float:
    """Fraction of pixels within ``tol`` (RGB distance) of a colour (lit shades included)."""
    return float((np.linalg.norm(img - _rgb(color), axis=2) < tol).mean())


@pytest.fixture(scope="module")
def page_shots(tmp_path_factory):
    if CHROMIUM is None:
        pytest.skip("Chromium not found on PATH: apt-get install chromium")
    tmp = tmp_path_factory.mktemp("browser")
    run = make_run(tmp / "run", duration=1.0)
    html = tmp / "anim.html"
    html.write_text(export_html(load_replay(run)))
    with Chromium(CHROMIUM, width=960, height=540) as browser:
        t0 = time.monotonic()
        page = browser.open(html.as_uri())
        load_s = time.monotonic() - t0
        page.wait(0.3)
        # the animation clock and the page's clock [s], read inside one animation frame
        clock = ("new Promise(r => requestAnimationFrame(() => "
                 "r([viewer.animator.mixer.time, performance.now() / 1000])))")
        a_time, a_wall = page.evaluate(clock, await_promise=True)
        shot_a = page.screenshot()
        page.wait(0.8)
        b_time, b_wall = page.evaluate(clock, await_promise=True)
        shot_b = page.screenshot()
        info = {"load_s": load_s, "anim_dt": b_time - a_time, "wall_dt": b_wall - a_wall,
                "canvas": page.evaluate("document.querySelectorAll('canvas').length"),
                "playing": page.evaluate("viewer.animator.playing"),
                "duration": page.evaluate("viewer.animator.duration")}
        errors, requests = list(page.errors), list(page.requests)
    imgs = [np.asarray(Image.open(io.BytesIO(s)).convert("RGB"), dtype=float)
            for s in (shot_a, shot_b)]
    return {"imgs": imgs, "errors": errors, "requests": requests, **info}


@needs_chromium
def test_page_loads_offline_without_errors(page_shots):
    assert page_shots["errors"] == []
    assert page_shots["canvas"] >= 1
    external = [u for u in page_shots["requests"] if not u.startswith(("file://", "data:"))]
    assert external == [], external
    assert page_shots["load_s"] < 20


@needs_chromium
def test_canvas_shows_both_robots(page_shots):
    img = page_shots["imgs"][0]
    assert img.shape == (540, 960, 3)
    background = np.median(img.reshape(-1, 3), axis=0)
    drawn = float((np.abs(img - background).max(axis=2) > 40).mean())
    assert 0.02 < drawn < 0.6, drawn  # not blank, not garbage
    assert _near(img, COLORS["dem"]) > 0.003  # DEM links (blue)
    assert _near(img, COLORS["sm"]) > 0.003  # SM links (orange)
    assert _near(img, COLORS["force"]) + _near(img, COLORS["ref"]) > 0.0005


@needs_chromium
def test_animation_plays_in_real_time(page_shots):
    a, b = page_shots["imgs"]
    changed = float((np.abs(a - b).max(axis=2) > 30).mean())
    # the robots moved between the screenshots: a still page renders the same pixels (0 change);
    # the 1 s test run moves the arm by millimetres, 4.5e-4 to over 5e-4 of the frame measured
    assert changed > 1e-4, changed
    assert page_shots["playing"] is True
    assert page_shots["duration"] == pytest.approx(1.0, abs=0.05)
    ratio = page_shots["anim_dt"] / page_shots["wall_dt"]
    assert 0.9 < ratio < 1.1, ratio  # the animation clock runs at wall-clock speed
