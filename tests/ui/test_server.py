"""The web app: bind rules, token, static files, path traversal, the socket, stream rate."""

from __future__ import annotations

import asyncio
import json
import time

import numpy as np
import pytest

from virtr.core.errors import ConfigError
from virtr.ui.config import ServerConfig
from virtr.ui.scene import display_mesh, pack_mesh, unpack_mesh
from virtr.ui.server import DriveApp, start_in_thread, static_files
from virtr.ui.session import DRAFT_FILE, TeachSession
from virtr.world.model import Heightfield

pytestmark = pytest.mark.filterwarnings("ignore:.*httpx2")  # starlette >= 1 prefers httpx2

TOKEN = "s3cret-token-0123456789"


def _app(tmp_path, **server) -> DriveApp:
    z = np.zeros((121, 121))
    hf = Heightfield(np.array([-15.0, -15.0]), 0.25, z, z.copy())
    session = TeachSession(tmp_path, hf, None, "r1", start_pose=(0.0, 0.0, 0.0))
    mesh = display_mesh(None, hf, None, 5000)
    info = {"site": "t", "route": "r1", "extent_xy_m": hf.extent_xy_m.tolist(), "ortho": None,
            "marks": [], "start_pose": [0, 0, 0], "limits": {}, "mesh": {}}  # fmt: skip
    return DriveApp(session, mesh, None, info, ServerConfig(port=0, **server))


def test_bind_defaults_and_remote_rules():
    assert ServerConfig().host == "127.0.0.1"
    assert ServerConfig(host="localhost").token is None
    with pytest.raises(ConfigError, match="--allow-remote"):
        ServerConfig(host="0.0.0.0")
    with pytest.raises(ConfigError, match="token"):
        ServerConfig(host="0.0.0.0", allow_remote=True)
    with pytest.raises(ConfigError, match="token"):
        ServerConfig(host="192.0.2.1", allow_remote=True, token="short")
    assert ServerConfig(host="0.0.0.0", allow_remote=True, token=TOKEN).allow_remote


def test_http_routes_static_whitelist_and_traversal(tmp_path):
    from starlette.testclient import TestClient

    app = _app(tmp_path)
    with TestClient(app.app, base_url="http://127.0.0.1:8765") as c:
        r = c.get("/")
        assert r.status_code == 200 and "app.js" in r.text
        assert "default-src 'self'" in r.headers["content-security-policy"]
        assert c.get("/static/app.js").status_code == 200
        assert c.get("/static/vendor/three/three.module.min.js").status_code == 200
        assert "MIT" in c.get("/static/vendor/three/LICENSE").text
        for bad in (
            "/static/../server.py",
            "/static/%2e%2e/server.py",
            "/static/%2e%2e%2f%2e%2e%2fconfig.py",
            "/static/..%2f..%2fetc%2fpasswd",
            "/static//etc/passwd",
            "/static/vendor/../../session.py",
            "/static/",
        ):
            assert c.get(bad).status_code == 404, bad
        site = c.get("/api/site").json()
        assert site["stream_rate_hz"] >= 30
        v, col, f = unpack_mesh(c.get("/api/mesh.bin").content)
        assert len(f) <= 5000 and v.shape[1] == 3 and col.dtype == np.uint8
        assert c.get("/api/orthophoto.png").status_code == 404
    # A foreign Host header (DNS rebinding) is refused without a token.
    with TestClient(app.app, base_url="http://evil.example:8765") as c:
        assert c.get("/").status_code == 403
    assert set(static_files()) >= {
        "index.html",
        "app.js",
        "style.css",
        "vendor/three/three.module.min.js",
        "vendor/three/LICENSE",
    }


def test_token_is_required_when_set(tmp_path):
    from starlette.testclient import TestClient
    from starlette.websockets import WebSocketDisconnect

    app = _app(tmp_path, token=TOKEN)
    with TestClient(app.app, base_url="http://192.0.2.1:8765") as c:
        assert c.get("/").status_code == 403
        assert c.get("/api/site?token=wrong").status_code == 403
        assert c.get(f"/api/site?token={TOKEN}").status_code == 200
        assert c.get("/api/site", headers={"X-Virtr-Token": TOKEN}).status_code == 200
        with pytest.raises(WebSocketDisconnect), c.websocket_connect("/ws") as ws:
            ws.receive_text()
        with c.websocket_connect(f"/ws?token={TOKEN}") as ws:
            assert json.loads(ws.receive_text())["type"] in ("event", "path", "state")


def test_socket_origin_must_match(tmp_path):
    from starlette.testclient import TestClient
    from starlette.websockets import WebSocketDisconnect

    app = _app(tmp_path)
    bad = {"origin": "http://evil.example"}
    with (
        TestClient(app.app, base_url="http://127.0.0.1:8765") as c,
        pytest.raises(WebSocketDisconnect),
        c.websocket_connect("/ws", headers=bad) as ws,
    ):
        ws.receive_text()


async def _client(url: str, seconds: float, extra: list[str] | None = None) -> dict:
    """Drive forward for ``seconds`` (command at 20 Hz) and count what comes back."""
    import websockets

    got: dict = {"state": 0, "error": [], "last": None}
    async with websockets.connect(url.replace("http", "ws", 1) + "ws", max_size=2**20) as ws:

        async def pilot() -> None:
            for m in extra or []:
                await ws.send(m)
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds:
                await ws.send('{"type": "cmd", "v": 1, "w": 0}')
                await asyncio.sleep(0.05)

        task = asyncio.create_task(pilot())
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            with __import__("contextlib").suppress(asyncio.TimeoutError):
                m = json.loads(await asyncio.wait_for(ws.recv(), 0.2))
                if m["type"] == "state":
                    got["state"] += 1
                    got["last"] = m
                elif m["type"] == "error":
                    got["error"].append(m)
        got["hz"] = got["state"] / (time.monotonic() - t0)
        await task
    return got


def test_stream_rate_rate_limit_size_limit_and_draft_on_disconnect(tmp_path):
    app = _app(tmp_path)
    url, stop = start_in_thread(app)
    try:
        flood = ['{"type": "ping", "t": 1}'] * 200  # far above 60/s with a burst of 30
        big = json.dumps({"type": "cmd", "v": 0, "w": 0, "x": "y" * 8000})
        start = '{"type": "record", "action": "start", "route": "drafty"}'
        got = asyncio.run(_client(url, 2.5, [start, big, *flood]))
    finally:
        stop()
    assert got["hz"] >= 30, got["hz"]
    codes = {e["code"] for e in got["error"]}
    assert {"rate", "bad_message"} <= codes  # bounded, and the session went on:
    assert got["last"]["v_mps"] > 0.5 and got["last"]["samples"] > 20
    draft = tmp_path / "routes" / "drafty" / DRAFT_FILE
    assert draft.is_file() and app.stats["drafts"] >= 1


def test_pack_mesh_roundtrip():
    from virtr.ui.scene import DisplayMesh

    m = DisplayMesh(np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32),
                    np.array([[0, 1, 2], [2, 3, 4]], np.uint32),
                    np.arange(15, dtype=np.uint8).reshape(5, 3), "t", 2, 0.0)  # fmt: skip
    v, c, f = unpack_mesh(pack_mesh(m))
    np.testing.assert_array_equal(v, m.vertices_m)
    np.testing.assert_array_equal(c, m.colors)
    np.testing.assert_array_equal(f, m.triangles)
