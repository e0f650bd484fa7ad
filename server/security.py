"""Access token and body-size limits as plain ASGI middleware (HTTP and websockets alike)."""

from __future__ import annotations

import hmac
import json
from urllib.parse import parse_qs

UPLOAD_PATHS = ("/api/sessions/import",)


async def _answer(send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class AccessMiddleware:
    """With a token set, every request needs it: ``Authorization: Bearer T`` or, where a
    browser cannot set headers (websockets, the page, the viser frame), ``?token=T``."""

    def __init__(self, app, token: str | None) -> None:
        self.app, self.token = app, token

    async def __call__(self, scope, receive, send) -> None:
        if self.token is None or scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        if self._allowed(scope):
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 4401})
            return
        await _answer(
            send,
            401,
            "missing or wrong access token: send 'Authorization: Bearer "
            "<token>' or add ?token=<token> (printed by jaql serve)",
        )

    def _allowed(self, scope) -> bool:
        headers = dict(scope.get("headers") or [])
        given = headers.get(b"authorization", b"").decode("latin-1")
        if given.startswith("Bearer ") and hmac.compare_digest(given[7:], self.token):
            return True
        cookie = headers.get(b"cookie", b"").decode("latin-1")
        for part in cookie.split(";"):
            name, _, value = part.strip().partition("=")
            if name == "jaql_token" and hmac.compare_digest(value, self.token):
                return True
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        return any(hmac.compare_digest(t, self.token) for t in query.get("token", []))


class BodyLimitMiddleware:
    """Bodies over the limit get 413 before they are read (imports have their own limit,
    enforced again while streaming)."""

    def __init__(self, app, limit: int, upload_limit: int) -> None:
        self.app, self.limit, self.upload_limit = app, limit, upload_limit

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.upload_limit if scope["path"] in UPLOAD_PATHS else self.limit
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            await _answer(send, 413, f"request body over {limit} bytes")
            return
        if length is None:
            receive = _capped(receive, limit)
        await self.app(scope, receive, send)


class BodyTooLarge(Exception):
    pass


def _capped(receive, limit: int):
    """A receive() that stops a chunked body once it passes the limit."""
    seen = 0

    async def capped():
        nonlocal seen
        message = await receive()
        if message["type"] == "http.request":
            seen += len(message.get("body", b""))
            if seen > limit:
                raise BodyTooLarge(f"request body over {limit} bytes")
        return message

    return capped
