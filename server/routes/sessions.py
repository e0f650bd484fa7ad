"""The sessions resource: create, drive, teach, train, evaluate, download (Smart 2002, ch. 5)."""

from __future__ import annotations

import threading
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from server.deps import HubDep, SessionDep, SettingsDep, StoreDep
from server.logs import BundleError
from server.schemas import (
    EpisodeSummary,
    EpisodeTrace,
    ErrorBody,
    Evaluation,
    Event,
    Job,
    Mark,
    MarkRequest,
    ParametersUpdate,
    PhaseRequest,
    ResetRequest,
    RewardRequest,
    Session,
    SessionCreate,
    SessionSummary,
    StartRequest,
    TrainRequest,
    ValueGrid,
    WorldEdit,
)

router = APIRouter(prefix="/api/sessions", tags=["sessions"])
ERRORS = {
    404: {"model": ErrorBody, "description": "no such session, mark, job or episode"},
    409: {"model": ErrorBody, "description": "a training job holds the session"},
    422: {"model": ErrorBody, "description": "the request is not valid for this session"},
}


@router.post("", status_code=201, responses=ERRORS)
def create_session(body: SessionCreate, store: StoreDep) -> Session:
    """A new session: a world, a learner and (optionally) parameters; the id is random."""
    return store.create(body.world, body.learner, body.parameters, body.name).model()


@router.get("")
def list_sessions(store: StoreDep) -> list[SessionSummary]:
    return [s.summary() for s in store.sessions.values()]


@router.post("/import", status_code=201, responses={413: {"model": ErrorBody}, **ERRORS})
async def import_session(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    mode: Annotated[Literal["restore", "examples"], Query()] = "restore",
) -> Session:
    """A session from a downloaded zip (the raw body): the same lesson, or a fresh learner
    whose phase one is the zip's trajectories."""
    data = await _read_body(request, settings.max_upload_bytes)
    try:
        session = await run_in_threadpool(store.import_bundle, data, mode)
    except BundleError as error:
        raise HTTPException(422, f"import refused: {error}") from error
    return session.model()


async def _read_body(request: Request, limit: int) -> bytes:
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise HTTPException(413, f"upload over {limit} bytes; export a smaller session")
        chunks.append(chunk)
    return b"".join(chunks)


@router.get("/{session_id}", responses=ERRORS)
def get_session(session: SessionDep) -> Session:
    return session.model()


@router.delete("/{session_id}", status_code=204, responses=ERRORS)
def delete_session(session: SessionDep, store: StoreDep, hub: HubDep) -> Response:
    hub.forget(session.id)
    store.delete(session.id)
    return Response(status_code=204)


@router.post("/{session_id}/start", responses=ERRORS)
def start(session: SessionDep, hub: HubDep, body: StartRequest | None = None) -> Session:
    """The world runs in real time (times the speed factor); learning on unless told off."""
    session.start(learning=(body or StartRequest()).learning)
    hub.ensure_running(session)
    return session.model()


@router.post("/{session_id}/stop", responses=ERRORS)
def stop(session: SessionDep) -> Session:
    session.stop()
    return session.model()


@router.post("/{session_id}/phase", responses=ERRORS)
def set_phase(body: PhaseRequest, session: SessionDep, hub: HubDep) -> Session:
    """Phase one: a person ("human") or a supplied policy drives; phase two: the learner."""
    hub.publish(session, [session.set_phase(body.phase, body.driver)])
    return session.model()


@router.post("/{session_id}/reset", responses=ERRORS)
def reset(session: SessionDep, hub: HubDep, body: ResetRequest | None = None) -> Session:
    body = body or ResetRequest()
    messages = session.reset(body.place, body.end_episode)
    hub.publish(session, [*messages, session.frame()])
    return session.model()


@router.put("/{session_id}/parameters", responses=ERRORS)
def set_parameters(body: ParametersUpdate, session: SessionDep, hub: HubDep) -> Session:
    """Speed, deadman, epsilon and sigma apply at once; a learner setting replays the log
    into a fresh learner."""
    hub.publish(session, session.set_parameters(body.parameters))
    return session.model()


@router.post("/{session_id}/world", responses=ERRORS)
def edit_world(body: WorldEdit, session: SessionDep, hub: HubDep) -> Session:
    hub.publish(session, [*session.edit_world(body), session.frame()])
    return session.model()


@router.post("/{session_id}/train", status_code=202, responses=ERRORS)
def train(body: TrainRequest, session: SessionDep, hub: HubDep) -> Job:
    """Phase-two runs faster than real time, in the background; poll or cancel the job."""
    job = session.begin_job(body.runs)
    thread = threading.Thread(
        target=session.train,
        args=(job, lambda m: hub.publish(session, m)),
        daemon=True,
        name=f"train-{job.id[:6]}",
    )
    thread.start()
    return job.model()


def _job(session, job_id: str):
    job = session.last_job
    if job is None or job.id != job_id:
        raise HTTPException(404, f"no job {job_id!r} in this session")
    return job


@router.get("/{session_id}/jobs/{job_id}", responses=ERRORS)
def get_job(job_id: Annotated[str, Path(max_length=64)], session: SessionDep) -> Job:
    return _job(session, job_id).model()


@router.delete("/{session_id}/jobs/{job_id}", responses=ERRORS)
def cancel_job(job_id: Annotated[str, Path(max_length=64)], session: SessionDep) -> Job:
    """Stop the job after the step it is on; what it learned so far stays."""
    job = _job(session, job_id)
    job.cancel.set()
    return job.model()


@router.post("/{session_id}/evaluate", responses=ERRORS)
def evaluate(session: SessionDep, hub: HubDep) -> Evaluation:
    """Greedy runs from the dissertation's fixed starts; the result joins the curve."""
    evaluation = session.evaluate()
    hub.publish(session, [Event(type="event", kind="evaluation", data=evaluation.model_dump())])
    return evaluation


@router.get("/{session_id}/evaluations", responses=ERRORS)
def list_evaluations(session: SessionDep) -> list[Evaluation]:
    return session.model().evaluations


@router.post("/{session_id}/marks", status_code=201, responses=ERRORS)
def add_mark(body: MarkRequest, session: SessionDep, hub: HubDep) -> Mark:
    """Show-and-tell (5.5.3): this place is good or bad, by this much."""
    mark = session.add_mark(body.reward, body.place)
    hub.publish(
        session, [Event(type="event", kind="mark", data={"id": mark.id, "reward": mark.reward})]
    )
    return mark


@router.get("/{session_id}/marks", responses=ERRORS)
def list_marks(session: SessionDep) -> list[Mark]:
    return session.model().marks


@router.delete("/{session_id}/marks/{mark_id}", status_code=204, responses=ERRORS)
def delete_mark(mark_id: int, session: SessionDep, hub: HubDep) -> Response:
    hub.publish(session, session.remove_mark(mark_id))
    return Response(status_code=204)


@router.post("/{session_id}/reward", responses=ERRORS)
def reward(body: RewardRequest, session: SessionDep) -> Session:
    """The person as the reward function: added to the next step; it may end the episode."""
    session.human_reward(body.reward, body.end_episode)
    return session.model()


@router.get("/{session_id}/value", responses=ERRORS)
def value(
    session: SessionDep,
    request: Request,
    dims: Annotated[str, Query(pattern=r"^\d{1,2},\d{1,2}$", description="two indices")] = "0,1",
    resolution: Annotated[int, Query(ge=4, le=96)] = 32,
) -> ValueGrid:
    """max_a Q over two observation dimensions (the others at the current state)."""
    first, second = (int(d) for d in dims.split(","))
    worker = request.app.state.plot_worker
    compute = worker.grid if worker is not None else None
    return session.value_grid((first, second), resolution, compute)


@router.get("/{session_id}/episodes", responses=ERRORS)
def list_episodes(session: SessionDep) -> list[EpisodeSummary]:
    """Every finished episode: its phase, steps, return, how it ended, whether discarded."""
    return [EpisodeSummary(**e) for e in session.episodes()]


@router.get("/{session_id}/episodes/{episode}", responses=ERRORS)
def episode_trace(episode: Annotated[int, Path(ge=0)], session: SessionDep) -> EpisodeTrace:
    return EpisodeTrace(**session.episode_trace(episode))


@router.post("/{session_id}/episodes/{episode}/discard", responses=ERRORS)
def discard(episode: Annotated[int, Path(ge=0)], session: SessionDep, hub: HubDep) -> Session:
    """A bad demonstration: the learner is rebuilt from the log without it."""
    hub.publish(session, session.discard(episode))
    return session.model()


@router.get("/{session_id}/log", responses={200: {"content": {"application/zip": {}}}, **ERRORS})
def download_log(session: SessionDep, store: StoreDep) -> Response:
    """One zip: log.jsonl, manifest.json, evaluations.csv and learner.npz."""
    data = store.bundle(session.id)
    filename = f"jaql-session-{session.id[:8]}.zip"
    return Response(
        data,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )
