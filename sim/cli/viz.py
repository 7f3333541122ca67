"""``pin-dem viz RUN_DIR``: replay a run in meshcat, or export it as a static HTML animation.

    pin-dem viz results/paper/nominal -o nominal.html     # self-contained, plays offline
    pin-dem viz results/paper/nominal --serve             # headless server, prints its URL,
                                                          # replays in real time until Ctrl-C
    pin-dem viz RUN --serve --repeat 1                    # one replay, then exit
    pin-dem viz RUN -o anim.html --screenshot shot.png --at 2.0   # headless Chromium PNG
    pin-dem viz RUN -o anim.html --urdf my_sm.urdf        # the arm's meshes from its SM URDF

The server listens on 127.0.0.1 unless ``--host`` says otherwise, and stops with the command
(normal exit, Ctrl-C, SIGTERM; it also stops by itself if the command is killed).
"""

from __future__ import annotations

import argparse
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def play_live(vis: Any, scene: Any, repeat: int = 0, speed: float = 1.0) -> int:
    """Pose the frames on a live viewer at real time x ``speed``; return the frames sent.

    Late frames are dropped; ``repeat = 0`` loops until interrupted.
    """
    r = scene.replay
    sent, done = 0, 0
    period = 1.0 / r.fps
    while repeat == 0 or done < repeat:
        start = time.monotonic()
        for k in range(r.n_frames):
            delay = start + (r.t[k] - r.t[0]) / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period and k < r.n_frames - 1:
                continue
            scene.apply(vis, k)
            sent += 1
        done += 1
    return sent


def screenshot(html: Path, png: Path, at: float, width: int = 1280, height: int = 720) -> None:
    """PNG of the exported animation ``at`` seconds after load, by headless Chromium."""
    from pin_dem.sim.viz.chromium import Chromium

    with Chromium(width=width, height=height) as browser:
        page = browser.open(html.resolve().as_uri())
        page.wait(at)
        png.parent.mkdir(parents=True, exist_ok=True)
        png.write_bytes(page.screenshot())
        if page.errors:
            print("viz: page errors: " + "; ".join(page.errors), file=sys.stderr)


def _sigterm(*_: object) -> None:
    raise SystemExit(143)


def cmd_viz(args: argparse.Namespace) -> int:
    """Run ``pin-dem viz``."""
    from pin_dem.errors import PinDemError

    try:
        import meshcat  # noqa: F401
    except ImportError:
        from pin_dem.install import install_hint

        raise PinDemError(f"pin-dem viz needs meshcat: {install_hint('viz')}") from None
    from pin_dem.sim.viz.replay import load_replay
    from pin_dem.sim.viz.scene import Scene, export_html

    checks = [(0 < args.fps <= 240, f"--fps must be in (0, 240], got {args.fps}"),
              (0 < args.speed <= 1e3, f"--speed must be in (0, 1000], got {args.speed}"),
              (args.repeat >= 0, f"--repeat must be >= 0, got {args.repeat}"),
              (0 <= args.at <= 3600, f"--at must be in [0, 3600] s, got {args.at}"),
              (args.port is None or 0 <= args.port <= 65535,
               f"--port must be in [0, 65535] (0: any free port), got {args.port}")]
    for ok, message in checks:
        if not ok:
            raise PinDemError(message)
    from pin_dem.sim.reporting.io import check_output_file

    for path in (args.output, args.screenshot):
        if path:
            check_output_file(path)
    if Path(args.run_dir).is_dir():
        from pin_dem.sim.reporting.outputs import check_whole_run

        note = check_whole_run(Path(args.run_dir))  # raises if run.json names a missing file
        if note is not None:
            print(f"viz: warning: {note}", file=sys.stderr)
    replay = load_replay(args.run_dir, fps=args.fps)
    from pin_dem.sim.viz.meshes import find_visuals

    visuals, note = find_visuals(replay, args.urdf)
    if note is not None:
        print(f"viz: {note}", file=sys.stderr)
    out = Path(args.output) if args.output else None
    if args.screenshot and out is None:
        out = Path(tempfile.mkdtemp(prefix="pin-dem-viz-")) / "anim.html"
    if out is not None:
        from pin_dem.sim.reporting.io import atomic_write_text

        html = export_html(replay, visuals)
        atomic_write_text(out, html)
        if args.output:
            print(f"wrote {out} ({replay.n_frames} frames, {replay.duration:.2f} s at "
                  f"{replay.fps:g} fps, {len(html) / 1e6:.2f} MB, self-contained)")
    if args.screenshot:
        assert out is not None
        from pin_dem.sim.viz.chromium import ChromiumError

        try:
            screenshot(out, Path(args.screenshot), args.at)
        except ChromiumError as exc:  # no browser, or it crashed: one line, not a traceback
            raise PinDemError(f"--screenshot: {exc}") from None
        print(f"wrote {args.screenshot}")
    if out is not None and not args.serve:
        return 0

    from pin_dem.sim.viz.server import MeshcatServer

    previous = signal.signal(signal.SIGTERM, _sigterm)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)  # even if inherited
    server = MeshcatServer(host=args.host, port=args.port)
    try:
        server.start()
        vis = server.visualizer()
        scene = Scene(replay, visuals=visuals)
        scene.build(vis)
        print(f"meshcat viewer: {server.web_url}", flush=True)
        print(f"replaying {replay.name}: {replay.n_frames} frames, {replay.duration:.2f} s "
              f"at {replay.fps:g} fps" + (" (Ctrl-C to stop)" if args.repeat == 0 else ""),
              flush=True)
        if not args.serve:
            import webbrowser

            webbrowser.open(server.web_url, new=2)
        play_live(vis, scene, repeat=args.repeat, speed=args.speed)
    finally:
        server.stop()
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
    print("viewer stopped", flush=True)
    return 0


def add_viz_command(sub: argparse._SubParsersAction) -> None:
    """Register ``pin-dem viz`` on the ``pin-dem`` parser."""
    p = sub.add_parser("viz", help="replay a run in meshcat or export a static HTML animation",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", help="a run directory (trajectory.csv, plant.urdf, config.json)")
    p.add_argument("-o", "--output", help="write a self-contained HTML animation and exit "
                   "(unless --serve)")
    p.add_argument("--serve", action="store_true",
                   help="start the viewer headless (no browser), print its URL, replay")
    p.add_argument("--host", default="127.0.0.1",
                   help="address the viewer listens on (default: the loopback address only)")
    p.add_argument("--port", type=int, default=None,
                   help="viewer HTTP port (default: first free from 7000; 0: any)")
    p.add_argument("--fps", type=float, default=30.0, help="display frames per second")
    p.add_argument("--repeat", type=int, default=0,
                   help="number of live replays, 0 = until interrupted")
    p.add_argument("--speed", type=float, default=1.0, help="live replay speed factor")
    p.add_argument("--urdf", help="SM URDF whose visuals (meshes) to draw on the SM, e.g. "
                   "the output of pin-dem mount (default: the shipped arm's; else cylinders)")
    p.add_argument("--screenshot", help="PNG of the exported page in headless Chromium")
    p.add_argument("--at", type=float, default=2.0,
                   help="seconds after load of the --screenshot")
    p.set_defaults(func=cmd_viz)
