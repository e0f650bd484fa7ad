"""The session websocket: joystick commands in, state frames and events out (WEB-NOTES)."""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from pydantic import ValidationError

from server.schemas import CLIENT_MESSAGE, CommandMessage, ErrorMessage, Event, PingMessage

router = APIRouter()
MAX_MESSAGE_BYTES = 4096  # a command is about 60 bytes


@router.websocket("/api/sessions/{session_id}/ws")
async def session_socket(websocket: WebSocket, session_id: str) -> None:
    store, hub = websocket.app.state.store, websocket.app.state.hub
    session = store.sessions.get(session_id)
    await websocket.accept()
    if session is None:
        await websocket.send_text(_error(f"no session {session_id[:64]!r}"))
        await websocket.close(code=4404)
        return
    queue = hub.subscribe(session.id)
    hub.follow(session)
    sender = asyncio.create_task(_send(websocket, queue))
    try:
        first = await asyncio.to_thread(lambda: [session.scene(), session.frame()])
        for message in first:
            queue.put_nowait(message.model_dump_json())
        await _receive(websocket, session, queue)
    except WebSocketDisconnect:
        pass
    finally:
        session.release_stick()  # the deadman acts at once on disconnect
        hub.unsubscribe(session.id, queue)
        sender.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await sender


async def _send(websocket: WebSocket, queue: asyncio.Queue[str]) -> None:
    while True:
        text = await queue.get()
        await websocket.send_text(text)


async def _receive(websocket: WebSocket, session, queue: asyncio.Queue[str]) -> None:
    while True:
        text = await websocket.receive_text()
        if len(text) > MAX_MESSAGE_BYTES:
            queue.put_nowait(
                _error(f"message of {len(text)} bytes; the limit is {MAX_MESSAGE_BYTES}")
            )
            continue
        try:
            message = CLIENT_MESSAGE.validate_json(text)
        except ValidationError as error:
            queue.put_nowait(_error(_explain(error)))
            continue
        if isinstance(message, CommandMessage):
            session.receive_command(message.x, message.y, message.seq)
        elif isinstance(message, PingMessage):
            pong = Event(type="event", kind="pong", data={"seq": message.seq})
            queue.put_nowait(pong.model_dump_json())


def _explain(error: ValidationError) -> str:
    parts = []
    for problem in error.errors()[:3]:
        where = ".".join(str(p) for p in problem["loc"]) or "message"
        parts.append(f"{where}: {problem['msg']}")
    return "bad message (" + "; ".join(parts) + "); see the protocol in the README"


def _error(detail: str) -> str:
    return ErrorMessage(type="error", detail=detail).model_dump_json()
