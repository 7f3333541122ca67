"""The meshcat server, bound to one address, as a child process that dies with its parent.

meshcat 0.3.2's ``ZMQWebSocketBridge`` serves its files with tornado's ``app.listen(port)``,
which listens on every interface. :class:`BoundBridge` passes the address to ``listen``
(127.0.0.1 unless the user asks otherwise) and always binds the ZeroMQ command socket to
127.0.0.1 (only this machine's client talks to it). The child (``python -m pin_dem.sim.viz.server``)
prints ``zmq_url=`` and ``web_url=`` lines, stops on SIGTERM/SIGINT, and stops by itself
within half a second once its parent process is gone (so no server outlives ``pin-dem viz``,
even one killed with SIGKILL).

    with MeshcatServer(host="127.0.0.1", port=0) as server:
        vis = server.visualizer()
        print(server.web_url)
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

#: ZeroMQ endpoint of the command socket: loopback, port chosen by the OS
ZMQ_URL = "tcp://127.0.0.1:*"
DEFAULT_PORT = 7000


def _bridge_class() -> type:
    import tornado.web
    import zmq
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
        ZMQWebSocketBridge,
    )

    class BoundApplication(tornado.web.Application):
        """``listen`` binds to ``address`` unless told otherwise; keeps the HTTP server."""

        def __init__(self, handlers: Any, address: str) -> None:
            super().__init__(handlers)
            self.address = address
            self.server: Any = None

        def listen(self, port: int, address: str | None = None, **kwargs: Any) -> Any:
            self.server = super().listen(port, address=self.address if address is None
                                         else address, **kwargs)
            return self.server

    class BoundBridge(ZMQWebSocketBridge):  # type: ignore[misc, valid-type]
        """meshcat's bridge with its file server listening on ``host`` only."""

        def make_app(self) -> tornado.web.Application:  # meshcat's routes, bound listen
            return BoundApplication([
                (r"/static/(.*)", StaticFileHandlerNoCache,
                 {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
                (r"/", WebSocketHandler, {"bridge": self}),
            ], self.host)

        def setup_zmq(self, url: str) -> Any:
            sock, stream, _ = super().setup_zmq(url)
            return sock, stream, sock.getsockopt(zmq.LAST_ENDPOINT).decode()

        def bound_port(self) -> int:
            socks = list(self.app.server._sockets.values())
            return int(socks[0].getsockname()[1])

    return BoundBridge


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def serve(host: str = "127.0.0.1", port: int | None = DEFAULT_PORT,
          parent_pid: int | None = None) -> None:
    """Run the bridge in this process until SIGTERM/SIGINT or the parent's death."""
    import tornado.ioloop

    Bridge = _bridge_class()
    if port is None or port == DEFAULT_PORT:
        from meshcat.servers.zmqserver import find_available_port

        def make(p: int) -> Any:
            return Bridge(zmq_url=ZMQ_URL, host=host, port=p)

        bridge, _ = find_available_port(make, DEFAULT_PORT)
    else:
        bridge = Bridge(zmq_url=ZMQ_URL, host=host, port=port)
    bridge.fileserver_port = bridge.bound_port()
    bridge.web_url = f"http://{_url_host(host)}:{bridge.fileserver_port}/static/"
    loop = tornado.ioloop.IOLoop.current()

    def stop(*_: object) -> None:
        loop.add_callback_from_signal(loop.stop)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if parent_pid is not None:
        def watch() -> None:
            if os.getppid() != parent_pid:
                loop.stop()

        tornado.ioloop.PeriodicCallback(watch, 500).start()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    loop.start()


class MeshcatServer:
    """``python -m pin_dem.sim.viz.server`` as a child process, with a client visualizer.

    Args:
        host: address the viewer's HTTP server listens on (default loopback only).
        port: HTTP port; 0 lets the OS choose, None/7000 takes the first free from 7000.
    """

    def __init__(self, host: str = "127.0.0.1", port: int | None = None,
                 timeout: float = 20.0) -> None:
        self.host, self.port, self.timeout = host, port, timeout
        self.proc: subprocess.Popen[bytes] | None = None
        self.zmq_url = self.web_url = ""
        self._log = tempfile.TemporaryFile()
        self._window: Any = None

    def start(self) -> MeshcatServer:
        """Start the child and read its URLs (RuntimeError if it does not come up)."""
        args = [sys.executable, "-u", "-m", "pin_dem.sim.viz.server", "--host", self.host,
                "--parent-pid", str(os.getpid())]
        if self.port is not None:
            args += ["--port", str(self.port)]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self._log,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        assert self.proc.stdout is not None
        lines: dict[str, str] = {}
        deadline = time.monotonic() + self.timeout
        buf = b""
        while len(lines) < 2:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.proc.stdout], [], [], max(left, 0))
            chunk = os.read(self.proc.stdout.fileno(), 4096) if ready else b""
            if not chunk:
                self.stop()
                self._log.seek(0)
                raise RuntimeError("meshcat server did not start: "
                                   + self._log.read().decode(errors="replace")[-2000:])
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                key, _, value = line.decode().strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    lines[key] = value
        self.zmq_url, self.web_url = lines["zmq_url"], lines["web_url"]
        return self

    @property
    def pid(self) -> int | None:
        """Process id of the server (None before start)."""
        return self.proc.pid if self.proc else None

    def visualizer(self) -> Any:
        """Return a meshcat ``Visualizer`` talking to this server (5 s timeout per command)."""
        import meshcat
        import zmq
        from meshcat.visualizer import ViewerWindow

        server = self

        class Window(ViewerWindow):  # type: ignore[misc]
            def __init__(self) -> None:  # no second server, no print
                self.server_proc = None
                self.zmq_url, self.web_url = server.zmq_url, server.web_url
                self.connect_zmq()

            def connect_zmq(self) -> None:
                self.zmq_socket = self.context.socket(zmq.REQ)
                self.zmq_socket.setsockopt(zmq.RCVTIMEO, 5000)
                self.zmq_socket.setsockopt(zmq.LINGER, 0)
                self.zmq_socket.connect(self.zmq_url)

            def close(self) -> None:
                self.zmq_socket.close(linger=0)

        self._window = Window()
        return meshcat.Visualizer(window=self._window)

    def stop(self) -> None:
        """SIGTERM the server, wait for it (SIGKILL after 5 s); idempotent."""
        if self._window is not None:
            self._window.close()
            self._window = None
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout:
            self.proc.stdout.close()
        self._log.close()

    def __enter__(self) -> MeshcatServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pin_dem.sim.viz.server [--host H] [--port P] [--parent-pid PID]``."""
    p = argparse.ArgumentParser(description="meshcat server bound to one address")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=None, help="0: any free port")
    p.add_argument("--parent-pid", type=int, default=None)
    a = p.parse_args(argv)
    serve(a.host, a.port, a.parent_pid)
    return 0


if __name__ == "__main__":
    sys.exit(main())
