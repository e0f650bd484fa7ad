"""All sessions on disk under the data dir: create, list, delete, download and import."""

from __future__ import annotations

import logging
import platform
import shutil
from importlib.metadata import version
from pathlib import Path
from typing import Any, Literal

import fastapi
import numpy as np
import scipy
import viser

import server.catalog as catalog
from server.logs import Bundle, BundleError, SessionLog, read_bundle, read_log, write_bundle
from server.schemas import Parameters
from server.sessions import LOG_NAME, Session, SessionError, new_id

log = logging.getLogger("jaql.store")
FORMAT = "jaql-session"


def versions() -> dict[str, str]:
    """The software that wrote a bundle (for the manifest)."""
    return {
        "jaql": version("jaql"),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "fastapi": fastapi.__version__,
        "viser": viser.__version__,
    }


class SessionStore:
    """The sessions of one data dir. Directory names are ids this store made; no path is
    ever built from what a client sent."""

    def __init__(self, data_dir: Path, save_every: float = 60.0) -> None:
        self.save_every = save_every
        self.root = Path(data_dir) / "sessions"
        self.root.mkdir(parents=True, exist_ok=True)
        self.sessions: dict[str, Session] = {}

    def load_all(self) -> list[str]:
        """Restore every session on disk; a broken one is skipped with a warning, never
        deleted (its files stay for inspection)."""
        problems = []
        for directory in sorted(p for p in self.root.iterdir() if p.is_dir()):
            try:
                session = Session.restore(directory)
            except (ValueError, KeyError, OSError) as error:
                problems.append(f"{directory.name}: {error}")
                log.warning("session %s not restored: %s", directory.name, error)
                continue
            self._keep(session)
        return problems

    def _keep(self, session: Session) -> Session:
        session.save_every = self.save_every
        self.sessions[session.id] = session
        return session

    def create(
        self, world: str, learner: str, given: Parameters | None, name: str | None
    ) -> Session:
        parameters = catalog.resolve_parameters(world, learner, given)
        if problem := catalog.combination_problem(parameters):
            raise SessionError(problem)
        return self._keep(Session.create(self.root, world, learner, parameters, name))

    def get(self, session_id: str) -> Session:
        try:
            return self.sessions[session_id]
        except KeyError:
            raise KeyError(f"no session {session_id!r}") from None

    def delete(self, session_id: str) -> None:
        session = self.get(session_id)
        session.close()
        del self.sessions[session_id]
        shutil.rmtree(session.directory, ignore_errors=True)

    def close(self) -> None:
        for session in self.sessions.values():
            session.close()

    # ---- download ----------------------------------------------------------------------
    def bundle(self, session_id: str) -> bytes:
        """The download: log, manifest, evaluation table and the learner's saved state."""
        session = self.get(session_id)
        with session.lock:
            session.agent.work()
            session.log.sync()
            records = read_log(session.directory / LOG_NAME).records
            manifest = {
                "format": FORMAT,
                "format_version": 1,
                "id": session.id,
                "name": session.name,
                "world": session.world,
                "learner": session.learner,
                "parameters": session.parameters.model_dump(),
                "versions": versions(),
                "counts": {
                    "records": len(records),
                    "steps": sum(r.get("kind") == "step" for r in records),
                    "episodes": session.episodes_done,
                    "marks": len(session.marks),
                    "evaluations": len(session.evaluations),
                    "points": len(session.value_function),
                },
            }
            learner_npz = catalog.learner_bytes(session.value_function)
            return write_bundle(
                session.directory / LOG_NAME, manifest, session.evaluations, learner_npz
            )

    # ---- import ------------------------------------------------------------------------
    def import_bundle(self, data: bytes, mode: Literal["restore", "examples"]) -> Session:
        """A new session from a downloaded zip: the same lesson (restore), or a fresh learner
        whose phase one is the zip's trajectories (examples). Nothing is left behind on
        failure."""
        bundle = read_bundle(data)
        header = _checked_header(bundle)
        records = bundle.records if mode == "restore" else _examples(bundle.records)
        session_id = new_id()
        directory = self.root / session_id
        directory.mkdir(parents=True)
        try:
            session_log = SessionLog(directory / LOG_NAME)
            session_log.append({**header, "id": session_id})
            for record in records[1:]:
                session_log.append(record)
            session_log.close()
            session = Session.restore(directory)
            if mode == "restore":
                _check_learner(bundle, session)
        except (ValueError, KeyError, TypeError) as error:
            shutil.rmtree(directory, ignore_errors=True)
            raise BundleError(f"the archive's log cannot be replayed: {error}") from error
        return self._keep(session)


def _checked_header(bundle: Bundle) -> dict[str, Any]:
    header = bundle.records[0] if bundle.records else {}
    manifest = bundle.manifest
    if header.get("kind") != "session":
        raise BundleError("log.jsonl must start with the session header line")
    for key in ("world", "learner"):
        if header.get(key) != manifest.get(key):
            raise BundleError(
                f"manifest {key} {manifest.get(key)!r} disagrees with the log's {header.get(key)!r}"
            )
    if header["world"] not in catalog.WORLDS or header["learner"] not in catalog.LEARNERS:
        raise BundleError(f"unknown world {header['world']!r} or learner {header['learner']!r}")
    try:
        parameters = catalog.saved_parameters(header["parameters"])
    except (TypeError, ValueError) as error:
        raise BundleError(f"the log's parameters are not valid: {error}") from error
    if problem := catalog.combination_problem(parameters):
        raise BundleError(f"the log's parameters are not valid: {problem}")
    if "hedger" in header:
        try:
            catalog.check_hedger_settings(header["hedger"])
        except ValueError as error:
            raise BundleError(f"the log's HEDGER settings are not valid: {error}") from error
    return header


def _examples(records: list[dict]) -> list[dict]:
    """The header and the trajectories of the episodes kept, as phase-one experience."""
    discarded = {r.get("episode") for r in records if r.get("kind") == "discard"}
    kept = [
        r
        for r in records[1:]
        if r.get("kind") in ("step", "episode_end") and r.get("episode") not in discarded
    ]
    return [records[0], *({**r, "phase": 1} if r["kind"] == "step" else r for r in kept)]


def _check_learner(bundle: Bundle, session: Session) -> None:
    """The zip's saved learner must be the one its log replays to (a tampered or mismatched
    archive is refused)."""
    if bundle.learner_npz is None:
        return
    try:
        saved = catalog.learner_from_bytes(session.learner, bundle.learner_npz)
    except (ValueError, KeyError, OSError) as error:
        raise BundleError(f"learner.npz cannot be read: {error}") from error
    if len(saved) != len(session.value_function):
        raise BundleError(
            f"learner.npz holds {len(saved)} points but the log replays to "
            f"{len(session.value_function)}; the archive is inconsistent"
        )
