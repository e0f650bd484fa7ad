"""FastAPI dependencies: the store, the hub and one session, looked up from the app's state."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request

from server.realtime import Hub
from server.sessions import Session
from server.settings import Settings
from server.store import SessionStore

SESSION_ID = Path(max_length=64, pattern=r"^[A-Za-z0-9_-]+$", description="a session id")


def get_store(request: Request) -> SessionStore:
    return request.app.state.store


def get_hub(request: Request) -> Hub:
    return request.app.state.hub


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[SessionStore, Depends(get_store)]
HubDep = Annotated[Hub, Depends(get_hub)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


def get_session(store: StoreDep, session_id: Annotated[str, SESSION_ID]) -> Session:
    try:
        return store.get(session_id)
    except KeyError:
        raise HTTPException(
            404, f"no session {session_id!r}; list them at GET /api/sessions"
        ) from None


SessionDep = Annotated[Session, Depends(get_session)]
