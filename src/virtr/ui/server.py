"""The local web app of the interactive teach: HTTP for the page and scene, a WebSocket for
the pilot, and the fixed-rate physics loop (Starlette + uvicorn).

Routes: ``/`` the page; ``/static/<file>`` only the files shipped in ``virtr/ui/static`` (a
fixed list: anything else, ``..`` included, is 404); ``/api/site`` (JSON), ``/api/mesh.bin``
(:func:`virtr.ui.scene.pack_mesh`), ``/api/orthophoto.png``, ``/api/forecast`` (JSON: the weak
stretches of the site's route forecasts, :func:`virtr.forecast.outputs.site_forecast_overlay`);
``/ws`` the pilot's socket.

Security: 127.0.0.1 by default (:class:`virtr.ui.config.ServerConfig`); with a token every
route needs ``?token=`` (or the ``X-Virtr-Token`` header); without one the Host header must be
a loopback name (no DNS rebinding) and a WebSocket's Origin must match it. One pilot socket at
a time (a new one takes over); messages are bounded in size and rate
(:class:`virtr.ui.protocol.RateLimiter`), and a bad one is answered, not fatal.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import secrets
import socket
import threading
import time
from pathlib import Path
from typing import Any

from virtr.core.errors import VirtrError
from virtr.ui.config import ServerConfig, is_loopback
from virtr.ui.protocol import RateLimiter
from virtr.ui.scene import DisplayMesh, Orthophoto, pack_mesh
from virtr.ui.session import TeachSession

log = logging.getLogger("virtr.ui")
STATIC_DIR = Path(__file__).parent / "static"
_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
    "": "text/plain",
}
_LOOPBACK_NAMES = {"127.0.0.1", "localhost", "[::1]", "::1"}
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
    "connect-src 'self' ws: wss:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
)


def static_files(root: Path = STATIC_DIR) -> dict[str, Path]:
    """The fixed map of servable names (posix, relative to ``root``) to files."""
    return {p.relative_to(root).as_posix(): p for p in sorted(root.rglob("*"))
            if p.is_file() and p.suffix in _TYPES}  # fmt: skip


class DriveApp:
    """The Starlette app around one :class:`TeachSession`.

    Args:
        session: the teach session (owned by the app's event loop once served).
        mesh: the display mesh; ortho: the orthophoto or None.
        site_info: JSON-ready facts for the page (extent, marks, limits).
        config: bind address, token, message bounds.
    """

    def __init__(
        self,
        session: TeachSession,
        mesh: DisplayMesh,
        ortho: Orthophoto | None,
        site_info: dict[str, Any],
        config: ServerConfig | None = None,
    ) -> None:
        self.session = session
        self.config = config or ServerConfig()
        self.site_info = site_info
        self.mesh_blob = pack_mesh(mesh)
        self.ortho = ortho
        self.files = static_files()
        self.stats = {"ticks": 0, "states_sent": 0, "late_ticks": 0, "drafts": 0}
        self._ws: Any = None
        self._queue: asyncio.Queue | None = None
        self.app = self._build()

    # ------------------------------------------------------------------------------- guard

    def _authorized(self, headers: Any, query: Any) -> bool:
        tok = self.config.token
        if tok is not None:
            given = query.get("token") or headers.get("x-virtr-token") or ""
            return secrets.compare_digest(given.encode(), tok.encode())
        host = headers.get("host", "").rsplit(":", 1)[0] if "]" not in headers.get("host", "") \
            else headers.get("host", "").split("]")[0] + "]"  # fmt: skip
        return host in _LOOPBACK_NAMES

    def _build(self) -> Any:
        from starlette.applications import Starlette
        from starlette.responses import JSONResponse, Response
        from starlette.routing import Route, WebSocketRoute

        def guard(handler: Any) -> Any:
            async def wrapped(request: Any) -> Any:
                if not self._authorized(request.headers, request.query_params):
                    return Response("forbidden: give ?token=TOKEN", 403)
                resp = await handler(request)
                resp.headers["Content-Security-Policy"] = CSP
                resp.headers["X-Content-Type-Options"] = "nosniff"
                resp.headers["Cache-Control"] = "no-store"
                return resp

            return wrapped

        async def index(request: Any) -> Any:
            return Response(self.files["index.html"].read_bytes(), media_type=_TYPES[".html"])

        async def static(request: Any) -> Any:
            p = self.files.get(request.path_params["name"])
            if p is None:
                return Response("not found", 404)
            return Response(p.read_bytes(), media_type=_TYPES[p.suffix])

        async def site(request: Any) -> Any:
            return JSONResponse({**self.site_info, "stream_rate_hz":
                                 self.session.config.stream_rate_hz})  # fmt: skip

        async def mesh(request: Any) -> Any:
            return Response(self.mesh_blob, media_type="application/octet-stream")

        async def ortho(request: Any) -> Any:
            if self.ortho is None:
                return Response("no orthophoto", 404)
            return Response(self.ortho.png, media_type="image/png")

        async def forecast(request: Any) -> Any:
            from virtr.forecast.outputs import site_forecast_overlay

            # read on request: a forecast run while the app is up shows at the next load
            return JSONResponse(await asyncio.to_thread(site_forecast_overlay,
                                                        self.session.site))  # fmt: skip

        routes = [Route("/", guard(index)), Route("/static/{name:path}", guard(static)),
                  Route("/api/site", guard(site)), Route("/api/mesh.bin", guard(mesh)),
                  Route("/api/orthophoto.png", guard(ortho)),
                  Route("/api/forecast", guard(forecast)),
                  WebSocketRoute("/ws", self._socket)]  # fmt: skip

        @contextlib.asynccontextmanager
        async def lifespan(app: Any) -> Any:
            task = asyncio.create_task(self._physics_loop())
            try:
                yield
            finally:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
                self._keep_draft()

        return Starlette(routes=routes, lifespan=lifespan)

    # ------------------------------------------------------------------------------- loops

    async def _physics_loop(self) -> None:
        """Tick the session at the physics rate in real time; stream state; flush the outbox."""
        cfg = self.session.config
        dt, every = cfg.dt_s, cfg.every(cfg.stream_rate_hz)
        t_next = time.monotonic()
        while True:
            n = 0
            while time.monotonic() >= t_next and n < 10:
                self.session.tick()
                self.stats["ticks"] += 1
                t_next += dt
                n += 1
                if self.stats["ticks"] % every == 0:
                    self._send(self.session.state(), droppable=True)
            if time.monotonic() - t_next > 0.25:  # far behind (machine busy): slow motion
                self.stats["late_ticks"] += 1
                t_next = time.monotonic()
            for msg in self.session.drain():
                self._send(msg)
            await asyncio.sleep(max(0.0, t_next - time.monotonic()))

    def _send(self, msg: dict, droppable: bool = False) -> None:
        q = self._queue
        if q is None:
            return
        if droppable and q.qsize() > 8:  # a slow page gets fewer states, never a backlog
            return
        q.put_nowait(json.dumps(msg, separators=(",", ":")))
        if droppable:
            self.stats["states_sent"] += 1

    async def _socket(self, ws: Any) -> None:
        from starlette.websockets import WebSocketDisconnect

        origin = ws.headers.get("origin")
        host = ws.headers.get("host", "")
        if not self._authorized(ws.headers, ws.query_params) or (
            origin is not None and origin not in (f"http://{host}", f"https://{host}")
        ):
            await ws.close(code=1008)
            return
        await ws.accept()
        if self._ws is not None:  # a reload or a second tab takes over the pilot's seat
            with contextlib.suppress(Exception):
                await self._ws.close(code=4000, reason="another page took over")
        queue: asyncio.Queue = asyncio.Queue()
        self._ws, self._queue = ws, queue
        sender = asyncio.create_task(self._sender(ws, queue))
        self.session.event("connected")
        self._send(self.session.path_message())
        limiter = RateLimiter(self.config.max_messages_per_s, self.config.message_burst)
        last_warn = 0.0
        try:
            while True:
                m = await ws.receive()
                if m["type"] == "websocket.disconnect":
                    break
                now = time.monotonic()
                if not limiter.allow(now):
                    if now - last_warn > 1.0:
                        last_warn = now
                        self.session.error("too many messages: slow down", "rate")
                    continue
                payload = m.get("text") if m.get("text") is not None else m.get("bytes", b"")
                self.session.handle(payload, self.config.max_message_bytes)
        except WebSocketDisconnect:
            pass
        finally:
            sender.cancel()
            if self._ws is ws:
                self._ws, self._queue = None, None
                self._keep_draft()

    async def _sender(self, ws: Any, queue: asyncio.Queue) -> None:
        with contextlib.suppress(Exception):
            while True:
                await ws.send_text(await queue.get())

    def _keep_draft(self) -> None:
        path = self.session.disconnect()
        if path is not None:
            self.stats["drafts"] += 1
            log.warning("page disconnected mid-teach: recording kept as draft %s", path)

    # ------------------------------------------------------------------------------ serving

    def serve(self, stop: threading.Event | None = None, ready: Any = None) -> None:
        """Serve until interrupted (or ``stop`` is set); ``ready(url)`` is called when bound."""
        import uvicorn

        cfg = self.config
        family = socket.AF_INET6 if ":" in cfg.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((cfg.host, cfg.port))
        port = sock.getsockname()[1]
        ucfg = uvicorn.Config(
            self.app,
            log_level="warning",
            ws_max_size=16 * cfg.max_message_bytes,
            ws_ping_interval=5.0,
            ws_ping_timeout=10.0,
            lifespan="on",
        )
        server = uvicorn.Server(ucfg)
        host = cfg.host if is_loopback(cfg.host) or ":" not in cfg.host else f"[{cfg.host}]"
        url = f"http://{host}:{port}/" + (f"?token={cfg.token}" if cfg.token else "")

        def watch() -> None:
            while not server.started:
                time.sleep(0.02)
            if ready is not None:
                ready(url)
            if stop is not None:
                stop.wait()
                server.should_exit = True

        threading.Thread(target=watch, daemon=True).start()
        server.run(sockets=[sock])


def start_in_thread(app: DriveApp, timeout_s: float = 30.0) -> tuple[str, Any]:
    """Serve ``app`` in a daemon thread; returns (url, stop()) once it listens (tests)."""
    stop, got = threading.Event(), []
    ready = threading.Event()

    def on_ready(url: str) -> None:
        got.append(url)
        ready.set()

    th = threading.Thread(target=app.serve, kwargs={"stop": stop, "ready": on_ready}, daemon=True)
    th.start()
    if not ready.wait(timeout_s):
        raise VirtrError(f"the teach server did not start within {timeout_s} s; is the port free?")

    def shutdown() -> None:
        stop.set()
        th.join(timeout_s)

    return got[0], shutdown
