"""pin-dem viz: replay frames, self-contained HTML export, the server bound to 127.0.0.1 and its
clean shutdown (normal exit, SIGINT, SIGTERM, parent killed)."""

from __future__ import annotations

import contextlib
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("meshcat", reason="viz extra not installed: pip install -e '.[viz]'")

from viz_helpers import alive, children, listening, make_run  # noqa: E402

from pin_dem.sim.viz.replay import frame_indices, group, load_replay, read_trajectory  # noqa: E402
from pin_dem.sim.viz.scene import Scene, export_html, rotation_y_to  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
linux_only = pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("viz") / "nominal", duration=0.6)


# ----------------------------------------------------------------------------- frames
def test_frame_indices_uniform_clock():
    t = np.arange(0, 1.0005, 1e-3)
    idx = frame_indices(t, 30.0)
    assert idx.size == 31
    np.testing.assert_allclose(t[idx], np.arange(31) / 30.0, atol=5e-4)


def test_rotation_y_to_maps_y_axis():
    rng = np.random.default_rng(0)
    for u in [*rng.normal(size=(20, 3)), np.array([0, -1.0, 0]), np.array([0, 1.0, 0])]:
        R = rotation_y_to(u)
        np.testing.assert_allclose(R @ [0, 1, 0], u / np.linalg.norm(u), atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_replay_dem_and_sm_agree(run_dir):
    """The SM drawn beside the DEM is its equivalent: same end-effector in the inertial frame,
    centre of mass at the origin (DEM plant, lambda small), EE as logged in trajectory.csv."""
    r = load_replay(run_dir, fps=30)
    assert r.n_frames == 19 and r.duration == pytest.approx(0.6)
    np.testing.assert_allclose(r.dem_ee, r.sm_ee, atol=1e-9)
    np.testing.assert_allclose(r.sm_com, 0.0, atol=1e-9)
    cols = read_trajectory(run_dir / "trajectory.csv")
    idx = frame_indices(cols["t"], 30)
    np.testing.assert_allclose(r.dem_ee[:, :2], group(cols, "p")[idx, 1:], atol=1e-9)
    # the reference point lies on the constraint line; the force is along its normal
    n = np.asarray(r.constraint["normal"])
    np.testing.assert_allclose((r.ref - r.constraint["point"]) @ n, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(r.force, n), 0.0, atol=1e-12)
    # the SM base moves (reaction of the arm), the DEM's passive joint does not
    base = r.sm_oMb[r.sm_chain.bodies[0].name][:, :3, 3]
    assert np.ptp(base, axis=0).max() > 1e-5
    np.testing.assert_allclose(r.dem_oMb[r.dem_chain.bodies[0].name][:, :3, 3], 0.0,
                               atol=1e-12)


def test_scene_layout_side_by_side(run_dir):
    s = Scene(load_replay(run_dir))
    (dem_lo, dem_hi), (sm_lo, sm_hi) = (s.bounds[k] + s.offsets[k] for k in ("dem", "sm"))
    assert dem_hi[0] < sm_lo[0]  # DEM panel left of the SM panel, no overlap
    assert s.force_scale > 0


# ----------------------------------------------------------------------------- export
def test_export_is_self_contained(run_dir, tmp_path):
    out = tmp_path / "anim.html"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pin_dem.sim.cli", "viz", str(run_dir),
                           "-o", str(out)],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    assert "self-contained" in proc.stdout and elapsed < 20
    html = out.read_text()
    assert 0.5e6 < len(html) < 5e6
    # no external resource: the only absolute URLs are the XHTML namespace and the viewer's
    # websocket template ws://${location.host} (used by index.html's connect(), not here)
    urls = {u for u in re.findall(r"""(?:https?|wss?|ftp)://[^\s"'<>)]+""", html)
            if "${location.host}" not in u}
    assert urls <= {"http://www.w3.org/1999/xhtml"}, urls
    assert "viewer.connect" not in html.split("MeshCat.Viewer(", 1)[1]
    assert not re.search(r"""<(?:script|link|img|iframe)[^>]+(?:src|href)\s*=""", html)
    fetches = re.findall(r'fetch\("([^"]{0,40})', html)
    assert fetches and all(f.startswith("data:application/octet-binary;base64,")
                           for f in fetches)
    assert "pin-dem-legend" in html and "MeshCat.Viewer" in html


def test_recording_window_matches_server_static_html():
    """Our offline window renders exactly the HTML meshcat's own server returns."""
    import meshcat
    import meshcat.geometry as g
    from meshcat.animation import Animation

    from pin_dem.sim.viz.recording import RecordingWindow
    from pin_dem.sim.viz.server import MeshcatServer

    # objects made once, so both windows see the same uuids
    mat = g.MeshLambertMaterial(color=0x2f6db5)
    box, ball = g.Mesh(g.Box([0.1, 0.2, 0.3]), mat), g.Mesh(g.Sphere(0.05), mat)
    def scene(vis):
        anim = Animation(default_framerate=30)
        vis["a/box"].set_object(box)
        vis["a/ball"].set_object(ball)
        vis["a"].set_transform(np.diag([1.0, 1.0, 1.0, 1.0]))
        vis["/Grid"].set_property("visible", False)
        for k in range(3):
            with anim.at_frame(vis, k) as f:
                f["a"].set_transform(np.eye(4) + np.eye(4, k=3) * 0.1 * k)
        vis.set_animation(anim)
        vis["a/ball"].delete()
        return vis.static_html()

    offline = scene(meshcat.Visualizer(window=RecordingWindow()))
    with MeshcatServer(port=0) as server:
        served = scene(server.visualizer())
    assert offline == served


# ----------------------------------------------------------------------------- serving
def _read_until(proc: subprocess.Popen, needle: str, timeout: float = 30.0) -> str:
    buf, deadline = "", time.monotonic() + timeout
    while needle not in buf:
        ready, _, _ = select.select([proc.stdout], [], [], max(deadline - time.monotonic(), 0))
        if not ready:
            raise AssertionError(f"no {needle!r} within {timeout} s; got {buf!r}")
        chunk = os.read(proc.stdout.fileno(), 4096).decode()
        if not chunk:
            raise AssertionError(f"exited ({proc.wait()}) before {needle!r}: {buf!r}")
        buf += chunk
    return buf


@contextlib.contextmanager
def _serving(run_dir: Path, *extra: str) -> Iterator[subprocess.Popen]:
    """``pin-dem viz RUN_DIR --serve`` in a subprocess, killed on the way out whatever the
    test did to it."""
    proc = subprocess.Popen([sys.executable, "-u", "-m", "pin_dem.sim.cli", "viz",
                             str(run_dir),
                             "--serve", "--port", "0", *extra], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _servers(pid: int) -> list[int]:
    out = []
    for k in children(pid):
        try:
            if b"pin_dem.sim.viz.server" in Path(f"/proc/{k}/cmdline").read_bytes():
                out.append(k)
        except OSError:  # exited meanwhile
            pass
    return out


def _gone(pids: list[int], timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(alive(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


@linux_only
def test_socket_check_sees_wildcard_listeners():
    """The /proc socket check itself: it reports a socket bound to 0.0.0.0 by this process."""
    s = socket.socket()
    try:
        s.bind(("0.0.0.0", 0))
        s.listen()
        port = s.getsockname()[1]
        assert ("0.0.0.0", port) in listening([os.getpid()])
    finally:
        s.close()


@linux_only
def test_serve_listens_on_loopback_only_and_stops_on_sigint(run_dir):
    with _serving(run_dir) as proc:
        out = _read_until(proc, "replaying")
        url = re.search(r"meshcat viewer: (http://\S+)", out).group(1)
        assert url.startswith("http://127.0.0.1:")
        servers = _servers(proc.pid)
        assert len(servers) == 1
        socks = listening([proc.pid, *children(proc.pid)])
        assert len(socks) >= 2, socks  # the viewer's HTTP server and the ZeroMQ socket
        assert all(host == "127.0.0.1" for host, _ in socks), socks
        assert not any(host in ("0.0.0.0", "::") for host, _ in socks)
        with urllib.request.urlopen(url, timeout=5) as resp:
            assert resp.status == 200 and b"main.min.js" in resp.read()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 130
        assert _gone(servers), "meshcat server outlived pin-dem viz after SIGINT"


@linux_only
def test_serve_stops_on_sigterm(run_dir):
    with _serving(run_dir) as proc:
        _read_until(proc, "replaying")
        servers = _servers(proc.pid)
        assert servers
        proc.terminate()
        assert proc.wait(timeout=10) == 143
        assert _gone(servers)


@linux_only
def test_serve_replays_in_real_time_then_exits(run_dir):
    """--repeat 1 at real time: wall time ~ the run's 0.6 s, exit 0, no server left."""
    with _serving(run_dir, "--repeat", "1", "--speed", "0.5") as proc:
        _read_until(proc, "replaying")
        t0 = time.monotonic()
        servers = _servers(proc.pid)
        assert servers
        assert proc.wait(timeout=20) == 0
        wall = time.monotonic() - t0
        assert 1.0 < wall < 4.0, wall  # 0.6 s replayed at half speed = 1.2 s (+ shutdown)
        assert b"viewer stopped" in proc.stdout.read()
        assert _gone(servers)


@linux_only
def test_server_dies_with_a_killed_parent(run_dir):
    """SIGKILL leaves no cleanup to pin-dem: the server's parent watch stops it."""
    with _serving(run_dir) as proc:
        _read_until(proc, "replaying")
        servers = _servers(proc.pid)
        assert servers
        proc.kill()
        proc.wait(timeout=10)
        assert _gone(servers, timeout=5.0), "meshcat server survived its killed parent"


def test_export_api_matches_cli(run_dir):
    html = export_html(load_replay(run_dir))
    assert html.count('fetch("data:') > 10
