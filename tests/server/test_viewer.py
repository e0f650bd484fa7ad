"""The viser 3-D view and its same-origin proxy (server/viewer.py, server/viewer_proxy.py)."""

from __future__ import annotations

import math
import socket
import time
import types
import typing

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from fastapi import FastAPI
from pydantic import BaseModel
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from viser import _messages as viser_messages

from server.schemas import Scene, Sight, StateFrame, ValueGrid
from server.viewer import KEPT_TRAILS, MAX_BEAMS, Viewer
from server.viewer_proxy import PROTOCOL, router


# ---- messages built through the wire models, so a schema change breaks these tests -----------
def _filler(annotation: typing.Any) -> typing.Any:
    """A plain value for a required field the viewer does not read."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Literal:
        return args[0]
    if origin in (typing.Union, types.UnionType):
        return None if type(None) in args else _filler(args[0])
    if origin is typing.Annotated:
        return _filler(args[0])
    if origin in (list, tuple, dict):
        return origin()
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return _build(annotation).model_dump()
    return {float: 0.0, int: 0, bool: False, str: "x"}[annotation]


def _build(model: type[BaseModel], **given: typing.Any) -> BaseModel:
    for name, field in model.model_fields.items():
        if name not in given and field.is_required():
            given[name] = _filler(field.annotation)
    return model(**given)


def frame(place, sight=None, session="s1", episode=1, done=False) -> dict:
    message = _build(
        StateFrame,
        type="state",
        session=session,
        episode=episode,
        place=place,
        sight=sight,
        done=done,
    )
    return message.model_dump()


def corridor_scene() -> dict:
    walls = [[[0, 0], [10, 0]], [[0, 2], [10, 2]], [[10, 0], [10, 2]], [[0, 0], [0, 2]]]
    return Scene(
        type="scene",
        world="corridor",
        bounds=[-0.5, 10.5, -0.5, 2.5],
        walls=walls,
        circles=[],
        goal=[9.0, 10.0],
        hill=[],
        robot_radius=0.2,
    ).model_dump()


def obstacles_scene() -> dict:
    return Scene(
        type="scene",
        world="obstacles",
        bounds=[-1.0, 6.0, -2.0, 3.0],
        walls=[],
        circles=[[2.0, 0.5, 0.3], [3.5, -0.5, 0.4]],
        goal=[5.0, 1.0, 0.5],
        hill=[],
        robot_radius=0.2,
    ).model_dump()


def mountain_scene() -> dict:
    hill = [[float(x), math.sin(3 * x)] for x in np.linspace(-1.2, 0.5, 60)]
    return Scene(
        type="scene",
        world="mountain-car",
        bounds=[-1.2, 0.5, -1.1, 1.1],
        walls=[],
        circles=[],
        goal=[0.5],
        hill=hill,
        robot_radius=0.05,
    ).model_dump()


def line_scene() -> dict:
    return Scene(
        type="scene",
        world="line-car",
        bounds=[-1.0, 1.0, -0.5, 0.5],
        walls=[],
        circles=[],
        goal=[0.0],
        hill=[],
        robot_radius=0.05,
    ).model_dump()


def scan(x: float, y: float, count: int = 181) -> dict:
    angles = np.linspace(-math.pi / 2, math.pi / 2, count)
    points = [[x + 2 * math.cos(a), y + math.sin(a)] for a in angles]
    return Sight(
        points=points,
        walls=[[[0, 0], [5, 0]], [[0, 2], [5, 2]]],
        centre=[[x, 1.0], [x + 2, 1.0]],
        obstacles=[[x + 1.5, y + 0.2]],
        found=True,
    ).model_dump()


def value_grid(xs, ys, known=True) -> dict:
    value = [[float(x + 10 * y) for x in xs] for y in ys]
    return ValueGrid(
        dims=(0, 1),
        names=("position", "velocity"),
        x=list(xs),
        y=list(ys),
        value=value,
        greedy=value,
        known=[[bool(known) for _ in xs] for _ in ys],
        state=[0.0, 0.0],
    ).model_dump()


@pytest.fixture
def viewer():
    view = Viewer()
    view.start()
    yield view
    view.stop()


# ---- lifecycle --------------------------------------------------------------------------------
def test_start_binds_a_free_loopback_port_and_stop_is_idempotent():
    view = Viewer()
    assert view.port is None  # constructing does not start
    port = view.start()
    try:
        assert port > 0 and view.port == port
        assert view.start() == port  # a second start keeps the running server
        with socket.create_connection(("127.0.0.1", port), timeout=2):
            pass
    finally:
        view.stop()
    assert view.port is None
    view.stop()  # again: nothing happens
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port), timeout=1):
        pass


def test_calls_before_start_and_after_stop_are_ignored():
    view = Viewer()
    view.show_scene(corridor_scene())
    view.show_frame(frame([1.0, 1.0, 0.0]))
    view.end_episode()
    assert view.node_names() == []
    view.start()
    view.show_scene(corridor_scene())
    view.stop()
    view.show_frame(frame([1.0, 1.0, 0.0]))
    assert view.node_names() == []
    view.start()  # a restarted view starts empty and waits for a scene again
    try:
        view.show_frame(frame([1.0, 1.0, 0.0]))
        assert view.node_names() == []
    finally:
        view.stop()


# ---- robot worlds -----------------------------------------------------------------------------
def test_corridor_scene_draws_walls_goal_and_robot(viewer):
    viewer.show_scene(corridor_scene())
    names = viewer.node_names()
    assert [f"/world/wall{i}" for i in range(4)] == [
        n for n in names if n.startswith("/world/wall")
    ]
    goal = viewer.handle("/world/goal")
    # the goal spans x 9..10 and the corridor's width (the walls' y extent, 0..2)
    np.testing.assert_allclose(goal.dimensions, (1.0, 2.0, 0.02))
    np.testing.assert_allclose(goal.position[:2], (9.5, 1.0))
    assert viewer.handle("/robot/body").radius == pytest.approx(0.2)
    assert viewer.handle("/robot").visible is False  # no pose yet
    wall = viewer.handle("/world/wall2")  # the end wall, along +y
    np.testing.assert_allclose(wall.wxyz, (math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)))


def test_corridor_frame_places_robot_beams_hits_and_features(viewer):
    viewer.show_scene(corridor_scene())
    sight = scan(2.0, 1.0)
    viewer.show_frame(frame([2.0, 1.0, 0.4], sight))
    robot = viewer.handle("/robot")
    np.testing.assert_allclose(robot.position, (2.0, 1.0, 0.0))
    np.testing.assert_allclose(robot.wxyz, (math.cos(0.2), 0, 0, math.sin(0.2)))  # yaw 0.4
    assert robot.visible
    beams = viewer.handle("/sight/beams").points
    assert 2 <= len(beams) <= MAX_BEAMS
    np.testing.assert_allclose(beams[:, 0, :2], np.tile([2.0, 1.0], (len(beams), 1)))
    hits = viewer.handle("/sight/hits").points
    assert hits.shape == (181, 3)
    np.testing.assert_allclose(hits[:, :2], sight["points"], atol=1e-5)
    assert viewer.handle("/sight/walls").points.shape == (2, 2, 3)
    np.testing.assert_allclose(viewer.handle("/sight/centre").points[0, :, :2], sight["centre"])
    np.testing.assert_allclose(viewer.handle("/sight/obstacles").points[0, :2], (3.5, 1.2))
    # a frame without sight hides the sight again
    viewer.show_frame(frame([2.5, 1.0, 0.0], None))
    assert not viewer.handle("/sight/beams").visible
    assert not viewer.handle("/sight/centre").visible
    np.testing.assert_allclose(viewer.handle("/robot").position, (2.5, 1.0, 0.0))


def test_obstacles_scene_draws_cylinders_and_flat_goal(viewer):
    viewer.show_scene(obstacles_scene())
    first = viewer.handle("/world/obstacle1")
    assert first.radius == pytest.approx(0.4)
    np.testing.assert_allclose(first.position[:2], (3.5, -0.5))
    goal = viewer.handle("/world/goal")
    assert goal.radius == pytest.approx(0.5) and goal.height < 0.05
    np.testing.assert_allclose(goal.position[:2], (5.0, 1.0))
    viewer.show_frame(frame([0.0, 0.0, -1.0], scan(0.0, 0.0, count=10)))
    assert len(viewer.handle("/sight/beams").points) == 10  # fewer hits than the beam limit
    np.testing.assert_allclose(viewer.handle("/robot").wxyz, (math.cos(0.5), 0, 0, -math.sin(0.5)))


def test_show_frame_is_cheap(viewer):
    viewer.show_scene(corridor_scene())
    sight = scan(2.0, 1.0)
    message = frame([2.0, 1.0, 0.0], sight)
    steps = 200
    start = time.perf_counter()
    for i in range(steps):
        message["place"] = [2.0 + 0.01 * i, 1.0, 0.01 * i]
        viewer.show_frame(message)
    per_frame = (time.perf_counter() - start) / steps
    assert per_frame < 0.002  # 1 ms on a quiet machine; headroom for a loaded test run


# ---- car worlds -------------------------------------------------------------------------------
def test_mountain_car_sits_on_the_hill_tilted_along_it(viewer):
    viewer.show_scene(mountain_scene())
    assert viewer.handle("/world/track").points.shape == (59, 2, 3)
    for x in (-0.9, -0.52, 0.2):
        viewer.show_frame(frame([x, 0.01]))
        car = viewer.handle("/car")
        slope = 3 * math.cos(3 * x)
        # the box's centre is half its height off the curve, along the curve's normal
        normal = np.array([-slope, 0.0, 1.0]) / math.hypot(slope, 1.0)
        on_curve = np.asarray(car.position) - normal * 0.025
        assert on_curve[0] == pytest.approx(x, abs=0.01)
        assert on_curve[2] == pytest.approx(math.sin(3 * x), abs=0.02)
        # the box's +x axis points along the slope
        w, _, qy, _ = car.wxyz
        axis_z = -2 * w * qy  # z of the rotated +x for a rotation about y
        assert axis_z == pytest.approx(slope / math.hypot(slope, 1.0), abs=0.02)
    goal = viewer.handle("/world/goal").points
    assert goal[0, 0, 0] == pytest.approx(0.5)


def test_mountain_car_value_surface_is_banded_beside_the_hill(viewer):
    viewer.show_scene(mountain_scene())
    xs, ys = np.linspace(-1.2, 0.5, 16), np.linspace(-0.07, 0.07, 12)
    viewer.show_value_surface(value_grid(xs, ys))
    bands = [n for n in viewer.node_names() if n.startswith("/phase/value")]
    assert len(bands) >= 4  # value rises across the grid: several colours
    vertices = np.concatenate([viewer.handle(n).vertices for n in bands])
    colours = {tuple(viewer.handle(n).color) for n in bands}
    assert len(colours) == len(bands)
    # the surface keeps the hill's x, lies behind the hill's plane (y = 0): no overlap; 0.5 high
    assert vertices[:, 0].min() == pytest.approx(-1.2, abs=1e-5)
    assert vertices[:, 0].max() == pytest.approx(0.5, abs=1e-5)
    assert vertices[:, 1].min() > 0.1
    assert vertices[:, 1].max() - vertices[:, 1].min() == pytest.approx(1.7, abs=1e-4)
    assert vertices[:, 2].max() - vertices[:, 2].min() == pytest.approx(0.5, abs=1e-4)
    assert vertices[:, 2].min() < -1.0  # its floor lies under the hill's valley (sin 3x = -1)
    assert viewer.handle("/phase/unknown") is None
    # the state marker rides the surface at the car's state
    viewer.show_frame(frame([0.5, 0.07]))
    marker = viewer.handle("/phase/state")
    assert marker.visible
    assert marker.position[0] == pytest.approx(0.5)
    assert marker.position[2] == pytest.approx(vertices[:, 2].max() + 0.03, abs=1e-4)


def test_unknown_values_are_drawn_grey_and_translucent(viewer):
    viewer.show_scene(line_scene())
    xs, ys = np.linspace(-1, 1, 8), np.linspace(-1, 1, 8)
    viewer.show_value_surface(value_grid(xs, ys, known=False))
    unknown = viewer.handle("/phase/unknown")
    assert unknown is not None and unknown.opacity < 1
    assert len(unknown.faces) == 2 * 7 * 7
    assert not [n for n in viewer.node_names() if n.startswith("/phase/value")]
    # a newer grid that is confident everywhere removes the grey
    viewer.show_value_surface(value_grid(xs, ys, known=True))
    assert viewer.handle("/phase/unknown") is None


def test_line_car_moves_along_the_line(viewer):
    viewer.show_scene(line_scene())
    track = viewer.handle("/world/track").points
    np.testing.assert_allclose(track[0, :, 0], (-1.0, 1.0))
    viewer.show_frame(frame([0.3, -0.2]))
    np.testing.assert_allclose(viewer.handle("/car").position[:2], (0.3, 0.0))


def test_value_surface_is_ignored_for_robot_worlds(viewer):
    viewer.show_scene(corridor_scene())
    viewer.show_value_surface(value_grid([0.0, 1.0], [0.0, 1.0]))
    assert not [n for n in viewer.node_names() if n.startswith("/phase/")]


# ---- sessions and trails ----------------------------------------------------------------------
def test_other_sessions_are_ignored_once_one_is_followed(viewer):
    viewer.show_scene(corridor_scene())
    viewer.follow("a")
    assert viewer.followed_session == "a"
    assert viewer.node_names() == []  # follow clears the view
    viewer.show_scene(corridor_scene(), session="b")
    assert viewer.node_names() == []
    viewer.show_scene(corridor_scene(), session="a")
    viewer.show_frame(frame([1.0, 1.0, 0.0], session="a"))
    viewer.show_frame(frame([7.0, 1.5, 0.0], session="b"))
    np.testing.assert_allclose(viewer.handle("/robot").position, (1.0, 1.0, 0.0))


def test_finished_trails_are_kept_for_the_last_five_episodes(viewer):
    viewer.show_scene(corridor_scene())
    for episode in range(KEPT_TRAILS + 2):
        for i in range(5):
            viewer.show_frame(frame([1.0 + 0.2 * i, 1.0, 0.0], episode=episode, done=i == 4))
        viewer.end_episode()
    old = sorted(n for n in viewer.node_names() if n.startswith("/trail/old"))
    assert old == [f"/trail/old{i}" for i in range(KEPT_TRAILS)]
    assert viewer.handle("/trail/old0").points.shape == (4, 2, 3)
    viewer.show_scene(corridor_scene())  # a redraw (a world edit) keeps the finished trails
    assert len([n for n in viewer.node_names() if n.startswith("/trail/old")]) == KEPT_TRAILS
    viewer.show_scene(line_scene())  # another world forgets them
    assert not [n for n in viewer.node_names() if n.startswith("/trail/old")]


def test_a_new_episode_number_rolls_the_trail_over(viewer):
    viewer.show_scene(corridor_scene())
    for i in range(6):
        viewer.show_frame(frame([1.0 + 0.2 * i, 1.0, 0.0], episode=3))
    viewer.show_frame(frame([1.0, 1.5, 0.0], episode=4))  # no end_episode call in between
    np.testing.assert_allclose(viewer.handle("/trail/old0").points[-1, 1, :2], (2.0, 1.0))


# ---- the proxy --------------------------------------------------------------------------------
@pytest.fixture
def app(viewer):
    application = FastAPI()
    application.include_router(router)
    application.state.viewer = viewer
    return application


def test_page_is_viser_client_same_origin(app):
    with TestClient(app) as client:
        page = client.get("/viser/")
        assert page.status_code == 200
        assert page.headers["content-type"].startswith("text/html")
        assert "<title>Viser</title>" in page.text
        assert client.get("/viser").status_code == 200  # redirected to /viser/
        assert client.get("/viser/no-such-file.js").status_code == 404


def test_page_paths_cannot_climb_out(app):
    with TestClient(app) as client:
        for path in ("/viser/%2e%2e/%2e%2e/pyproject.toml", "/viser/a/..%5c..%5cx"):
            assert client.get(path).status_code == 404


def test_page_without_a_running_view_is_503():
    application = FastAPI()
    application.include_router(router)
    application.state.viewer = Viewer()  # never started
    with TestClient(application) as client:
        assert client.get("/viser/").status_code == 503


def _decode(raw: bytes) -> list[dict]:
    """viser's server-to-client frame: sizes, zstd-compressed msgpack, raw buffers."""
    size, compressed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + compressed], size)
    return msgspec.msgpack.decode(inner)["messages"]


def _camera_message(position=(0.0, -3.0, 2.0), look_at=(0.0, 0.0, 0.0)) -> bytes:
    """What a browser sends when its camera moves (the first one makes it a client)."""
    message = viser_messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=position,
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=480,
        image_width=640,
        look_at=look_at,
        up_direction=(0.0, 0.0, 1.0),
    )
    return msgspec.msgpack.encode(message.as_serializable_dict())


def test_websocket_relays_both_ways_with_viser_subprotocol(app, viewer):
    viewer.show_scene(corridor_scene())
    with (
        TestClient(app) as client,
        client.websocket_connect("/viser", subprotocols=[PROTOCOL]) as socket_,
    ):
        assert socket_.accepted_subprotocol == f"viser-v{viser.__version__}"
        types_seen: set[str] = set()
        while "ReplayDoneMessage" not in types_seen:  # viser replays the scene on connect
            types_seen |= {m["type"] for m in _decode(socket_.receive_bytes())}
        assert "BoxMessage" in types_seen  # the corridor's walls
        # browser -> viser: a camera message makes viser count a client
        socket_.send_bytes(_camera_message())
        deadline = time.monotonic() + 5
        while not viewer.server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(viewer.server.get_clients()) == 1
        # the follow camera puts that client's camera behind the robot, then carries it along
        viewer.show_frame(frame([3.0, 1.0, 0.0]))
        camera = next(iter(viewer.server.get_clients().values())).camera
        np.testing.assert_allclose(camera.look_at, (3.5, 1.0, 0.0))
        np.testing.assert_allclose(camera.position, (0.5, 1.0, 2.0))
        viewer.show_frame(frame([4.0, 1.5, 0.0], done=True))  # an episode's end redraws at once
        np.testing.assert_allclose(camera.look_at, (4.5, 1.5, 0.0), atol=1e-6)
        np.testing.assert_allclose(camera.position, (1.5, 1.5, 2.0), atol=1e-6)
        # the user orbits to look from the side: following keeps that angle and distance
        socket_.send_bytes(_camera_message(position=(4.5, -2.5, 3.0), look_at=(4.5, 1.5, 0.0)))
        deadline = time.monotonic() + 5
        while camera.position[1] > -2.4 and time.monotonic() < deadline:
            camera = next(iter(viewer.server.get_clients().values())).camera
            time.sleep(0.02)
        viewer.show_frame(frame([5.0, 1.5, 0.0], done=True))
        np.testing.assert_allclose(camera.look_at, (5.5, 1.5, 0.0), atol=1e-6)
        np.testing.assert_allclose(camera.position, (5.5, -2.5, 3.0), atol=1e-6)
    # viser drops the client when its own socket handler ends; under load that took over
    # 5 s once in CI, so allow more (the assertion is that it happens, not how fast)
    deadline = time.monotonic() + 20
    while viewer.server.get_clients() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not viewer.server.get_clients()  # closing the browser side closed viser's


def test_websocket_without_viser_subprotocol_is_refused(app):
    with TestClient(app) as client, pytest.raises(WebSocketDisconnect):
        with client.websocket_connect("/viser"):
            pass


def test_websocket_version_mismatch_passes_viser_close_on(app):
    with (
        TestClient(app) as client,
        client.websocket_connect("/viser", subprotocols=["viser-v0.0.0"]) as socket_,
    ):
        with pytest.raises(WebSocketDisconnect) as closed:
            socket_.receive_bytes()
        assert closed.value.code == 1002
