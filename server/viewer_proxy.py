"""The viser client served same-origin: its page over HTTP and its websocket relayed both ways."""

from __future__ import annotations

import asyncio
import contextlib
from urllib.parse import quote

import httpx
import viser
import websockets
from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import Response
from starlette.websockets import WebSocketDisconnect
from websockets.asyncio.client import ClientConnection, connect

router = APIRouter()

PROTOCOL = f"viser-v{viser.__version__}"  # viser refuses (1002) a socket not offering this
UPSTREAM_TIMEOUT = 10.0  # [s] for viser's page and for its websocket handshake
MAX_MESSAGE = 64 * 2**20  # [bytes] viser itself accepts 50 MB messages (meshes, plots)
# close codes a close frame must not carry (RFC 6455, 7.4.1): sent as "internal error"
_RESERVED_CLOSE = frozenset({1004, 1005, 1006, 1015})


def _viser_port(app) -> int:
    viewer = getattr(app.state, "viewer", None)
    port = None if viewer is None else viewer.port
    if port is None:
        raise HTTPException(status_code=503, detail="the 3-D view is not running")
    return port


def _safe_path(path: str) -> str:
    """The asset path, URL-quoted; anything that could climb out of viser's folder is refused.

    viser's own server also refuses "..", but the proxy must not depend on that."""
    segments = [s for s in path.split("/") if s not in ("", ".")]
    if any(s == ".." or "\\" in s or "\x00" in s for s in segments):
        raise HTTPException(status_code=404, detail="not found")
    return "/".join(quote(s, safe="") for s in segments)


# ---- the page ---------------------------------------------------------------------------------
@router.get("/viser/", include_in_schema=False)
async def viser_index(request: Request) -> Response:
    """viser's page: one HTML file holding the whole client."""
    return await _fetch(request, "")


@router.get("/viser/{path:path}", include_in_schema=False)
async def viser_asset(request: Request, path: str) -> Response:
    """Anything else the page asks for (viser answers 404 for what it does not have)."""
    return await _fetch(request, path)


async def _fetch(request: Request, path: str) -> Response:
    """Fetch from viser's own port, so no path from the browser meets the filesystem here."""
    port = _viser_port(request.app)
    url = f"http://127.0.0.1:{port}/{_safe_path(path)}"
    # pass the browser's gzip choice on and the bytes through unchanged (800 kB page)
    headers = {"Accept-Encoding": request.headers.get("accept-encoding", "identity")}
    try:
        async with (
            httpx.AsyncClient(timeout=UPSTREAM_TIMEOUT, trust_env=False) as client,
            client.stream("GET", url, headers=headers) as upstream,
        ):
            body = b"".join([chunk async for chunk in upstream.aiter_raw()])
    except httpx.HTTPError as error:
        raise HTTPException(status_code=502, detail="the 3-D view did not answer") from error
    passed = {"Cache-Control": "no-cache", "Vary": "Accept-Encoding"}
    for name in ("content-type", "content-encoding"):
        if name in upstream.headers:
            passed[name] = upstream.headers[name]
    return Response(content=body, status_code=upstream.status_code, headers=passed)


# ---- the websocket ----------------------------------------------------------------------------
# The client connects to its page's own URL with ws(s):// and no trailing slash (viser's
# getDefaultServerFromUrl in client/src/App.tsx): the page /viser/ opens the socket /viser.
@router.websocket("/viser")
async def viser_socket(websocket: WebSocket) -> None:
    """Relay the browser's socket to viser's, byte for byte, with viser's subprotocol."""
    offered = [p for p in websocket.scope.get("subprotocols", []) if p.startswith("viser-v")]
    viewer = getattr(websocket.app.state, "viewer", None)
    port = None if viewer is None else viewer.port
    if port is None or not offered:
        # refused before accepting: the browser sees a failed handshake (HTTP 403)
        await websocket.close(code=1008)
        return
    try:
        # offer what the browser offered: a version mismatch then reaches the browser as
        # viser's own 1002 close with its message, rather than as a silent refusal here
        upstream = await connect(
            f"ws://127.0.0.1:{port}/",
            subprotocols=offered,  # type: ignore[arg-type]
            compression=None,  # viser turns it off: too slow for its meshes
            max_size=MAX_MESSAGE,
            open_timeout=UPSTREAM_TIMEOUT,
            close_timeout=2,  # shutting the app down must not wait on a stuck socket
            proxy=None,  # a configured HTTP proxy must not see a loopback connection
        )
    except (OSError, TimeoutError, websockets.exceptions.WebSocketException):
        await websocket.close(code=1011)
        return
    try:
        await websocket.accept(subprotocol=upstream.subprotocol)
        await _relay(websocket, upstream)
    finally:  # also when the app shuts down and cancels us; closing twice is harmless
        await upstream.close()


async def _relay(websocket: WebSocket, upstream: ClientConnection) -> None:
    """Pump both ways until either side closes, then close the other with its code."""
    to_viser = asyncio.create_task(_browser_to_viser(websocket, upstream))
    to_browser = asyncio.create_task(_viser_to_browser(websocket, upstream))
    try:
        await asyncio.wait({to_viser, to_browser}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (to_viser, to_browser):
            task.cancel()
        await asyncio.gather(to_viser, to_browser, return_exceptions=True)
    left = to_viser.done() and not to_viser.cancelled() and to_viser.exception() is None
    if left:  # the browser left: tell viser, with the browser's code
        await upstream.close(code=_sendable(to_viser.result()))
        return
    # viser closed (a version mismatch, a stop) or a send failed: pass viser's code on
    await upstream.close()
    with contextlib.suppress(RuntimeError, WebSocketDisconnect):
        code, reason = upstream.close_code or 1000, upstream.close_reason or ""
        await websocket.close(code=_sendable(code), reason=reason)


async def _browser_to_viser(websocket: WebSocket, upstream: ClientConnection) -> int:
    """Forward until the browser disconnects; return its close code."""
    while True:
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return int(message.get("code", 1000))
        if message.get("bytes") is not None:
            await upstream.send(message["bytes"])
        elif message.get("text") is not None:
            await upstream.send(message["text"])


async def _viser_to_browser(websocket: WebSocket, upstream: ClientConnection) -> None:
    """Forward until viser closes its side."""
    with contextlib.suppress(websockets.exceptions.ConnectionClosed):
        async for message in upstream:
            if isinstance(message, bytes):
                await websocket.send_bytes(message)
            else:
                await websocket.send_text(message)


def _sendable(code: int) -> int:
    return 1011 if code in _RESERVED_CLOSE or not 1000 <= code < 5000 else code
