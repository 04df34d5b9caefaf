"""The 3D view's gate: viser listens on loopback only; the page's iframe reaches it through this
ASGI app, on the port ``/api/status`` names, behind the station's request checks.

viser (1.x) is a ``websockets`` server whose HTTP side (its client, one ``index.html``) is a
``process_request`` hook and whose websocket carries the scene *and* its GUI's controls (the
sliders and checkboxes of web/scene.py, shared by every viewer); it has no token, no Host or Origin
check and no hook to add one. So viser binds ``127.0.0.1`` on a port of its own, and this gate,
served by the station's uvicorn on the public 3D-view port, applies :class:`server.security.RequestGuard`
— the Host allow-list, the Origin check on the websocket and, bound off loopback, the token on the
websocket too (server/README.md, "Security") — then relays: a ``GET``/``HEAD`` to viser's HTTP side,
a websocket frame for frame (text and binary, viser's ``viser-v…`` subprotocol passed through).

A page opened with ``?token=`` keeps the token in a same-site cookie (server/app.py), which the
browser sends to this port too (a site is the host, not the port): the iframe's websocket carries
it. The 3D view opened on its own as ``/?token=…`` sets the cookie likewise.
"""

from __future__ import annotations

import asyncio
import contextlib
from http import HTTPStatus

from starlette.types import Receive, Scope, Send

from server.api.deps import TOKEN_COOKIE
from server.security import RequestGuard, has_token
from server.settings import Settings

MAX_MESSAGE_BYTES = 50 * 1024 * 1024
"""viser's own limit on a websocket message (a render the client sends back)."""
_RELAYED_HEADERS = (b"content-type", b"content-length", b"content-encoding", b"cache-control")


def viser_gate(upstream_port: int, settings: Settings):
    """The ASGI app of the public 3D-view port: ``settings`` are that port's (host, port, token)."""
    return RequestGuard(_Relay(upstream_port, settings), settings=settings, websocket_token=True)


class _Relay:
    def __init__(self, upstream_port: int, settings: Settings) -> None:
        self.upstream_port = upstream_port
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            await self._http(scope, receive, send)
        elif scope["type"] == "websocket":
            await self._websocket(scope, receive, send)

    # -- HTTP: viser's client ---------------------------------------------------------------
    async def _http(self, scope: Scope, receive: Receive, send: Send) -> None:
        method = scope["method"]
        if method not in ("GET", "HEAD"):
            await _plain(send, HTTPStatus.METHOD_NOT_ALLOWED, b"the 3D view serves GET only\n")
            return
        target = scope.get("raw_path") or scope["path"].encode()
        if scope.get("query_string"):
            target += b"?" + scope["query_string"]
        accept = dict(scope["headers"]).get(b"accept-encoding", b"")
        try:
            status, headers, body = await self._fetch(target, accept)
        except (TimeoutError, OSError, ValueError) as exc:
            await _plain(send, HTTPStatus.BAD_GATEWAY, f"the 3D view is not answering: {exc}\n".encode())
            return
        headers = [(k, v) for k, v in headers if k in _RELAYED_HEADERS]
        query = scope.get("query_string", b"").decode("latin-1")
        if self.settings.token and has_token(self.settings, {}, query):  # /?token=…: kept, as the page does
            cookie = f"{TOKEN_COOKIE}={self.settings.token}; HttpOnly; SameSite=Strict; Path=/"
            headers.append((b"set-cookie", cookie.encode()))
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": b"" if method == "HEAD" else body})

    async def _fetch(self, target: bytes, accept_encoding: bytes) -> tuple[int, list, bytes]:
        """One HTTP/1.1 GET to viser on loopback (it answers with Content-Length and closes)."""
        reader, writer = await asyncio.wait_for(
            asyncio.open_connection("127.0.0.1", self.upstream_port), timeout=5.0
        )
        try:
            writer.write(
                b"GET "
                + target
                + b" HTTP/1.1\r\nHost: 127.0.0.1:"
                + str(self.upstream_port).encode()
                + b"\r\nAccept-Encoding: "
                + accept_encoding
                + b"\r\nConnection: close\r\n\r\n"
            )
            await writer.drain()
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), timeout=10.0)
            lines = head.split(b"\r\n")
            status = int(lines[0].split()[1])
            headers = []
            for line in lines[1:]:
                if b":" in line:
                    key, _, value = line.partition(b":")
                    headers.append((key.strip().lower(), value.strip()))
            length = dict(headers).get(b"content-length")
            if length is not None:
                body = await asyncio.wait_for(reader.readexactly(int(length)), timeout=30.0)
            else:
                body = await asyncio.wait_for(reader.read(), timeout=30.0)
            return status, headers, body
        except asyncio.IncompleteReadError as exc:
            raise ValueError("viser closed the connection mid-answer") from exc
        finally:
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    # -- websocket: the scene and its controls ------------------------------------------------
    async def _websocket(self, scope: Scope, receive: Receive, send: Send) -> None:
        from websockets.asyncio.client import connect
        from websockets.exceptions import WebSocketException

        message = await receive()
        if message["type"] != "websocket.connect":
            return
        target = scope.get("raw_path") or scope["path"].encode()
        url = f"ws://127.0.0.1:{self.upstream_port}{target.decode('latin-1')}"
        offered = list(scope.get("subprotocols") or [])
        try:
            upstream = await connect(
                url,
                subprotocols=offered or None,
                max_size=MAX_MESSAGE_BYTES,
                compression=None,
                open_timeout=10,
                ping_interval=None,  # the browser's side has uvicorn's; viser's side is loopback
            )
        except (TimeoutError, OSError, WebSocketException):
            await send({"type": "websocket.close", "code": 1011, "reason": "the 3D view is not answering"})
            return
        await send({"type": "websocket.accept", "subprotocol": upstream.subprotocol})

        async def downstream() -> None:  # viser → browser
            with contextlib.suppress(WebSocketException):
                async for frame in upstream:
                    key = "text" if isinstance(frame, str) else "bytes"
                    await send({"type": "websocket.send", key: frame})
            with contextlib.suppress(Exception):
                await send({"type": "websocket.close", "code": upstream.close_code or 1000})

        async def upstream_pump() -> None:  # browser → viser
            while True:
                message = await receive()
                if message["type"] == "websocket.disconnect":
                    return
                frame = message.get("bytes")
                if frame is None:
                    frame = message.get("text")
                if frame is not None:
                    await upstream.send(frame)

        tasks = [asyncio.create_task(downstream()), asyncio.create_task(upstream_pump())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
            with contextlib.suppress(Exception):
                await upstream.close()
            for task in tasks:
                with contextlib.suppress(BaseException):
                    await task


async def _plain(send: Send, status: HTTPStatus, body: bytes) -> None:
    headers = [(b"content-type", b"text/plain; charset=utf-8"), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": int(status), "headers": headers})
    await send({"type": "http.response.body", "body": body})


class ByPort:
    """ASGI: each request to the app of the local port it came in on (one uvicorn, several sockets);
    lifespan and every other port go to ``main``."""

    def __init__(self, main, by_port: dict[int, object]) -> None:
        self.main = main
        self.by_port = by_port

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        server = scope.get("server")
        app = self.by_port.get(server[1]) if server and scope["type"] in ("http", "websocket") else None
        await (app or self.main)(scope, receive, send)
