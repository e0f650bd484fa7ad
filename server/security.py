"""Access token and body-size limits as plain ASGI middleware (HTTP and websockets alike)."""

from __future__ import annotations

import hmac
import json
from urllib.parse import parse_qs

UPLOAD_PATHS = ("/api/sessions/import",)
COOKIE = "jaql_token"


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
        how = self._allowed(scope)
        if how == "query" and scope["type"] == "http":
            # The page was opened with ?token=T: a cookie carries it to the page's own fetch,
            # websocket and viser-frame requests, which cannot all add headers.
            await self.app(scope, receive, self._with_cookie(send))
            return
        if how:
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

    def _allowed(self, scope) -> str:
        """How the request proved it holds the token: "header", "cookie", "query" or ""."""
        headers = dict(scope.get("headers") or [])
        given = headers.get(b"authorization", b"").decode("latin-1")
        if given.startswith("Bearer ") and self._same(given[7:]):
            return "header"
        cookie = headers.get(b"cookie", b"").decode("latin-1")
        for part in cookie.split(";"):
            name, _, value = part.strip().partition("=")
            if name == COOKIE and self._same(value):
                return "cookie"
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        return "query" if any(self._same(t) for t in query.get("token", [])) else ""

    def _same(self, given: str) -> bool:
        return hmac.compare_digest(given.encode(), self.token.encode())

    def _with_cookie(self, send):
        cookie = f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict".encode()

        async def sending(message):
            if message["type"] == "http.response.start":
                message = {
                    **message,
                    "headers": [*message.get("headers", []), (b"set-cookie", cookie)],
                }
            await send(message)

        return sending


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
