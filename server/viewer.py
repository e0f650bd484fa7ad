"""The viser 3-D view of a session's world (Smart 2002, chapters 6-7 worlds)."""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import viser

ROBOT_WORLDS = frozenset({"corridor", "obstacles"})
STATE_WORLDS = frozenset({"mountain-car", "line-car"})

FOLLOW_PERIOD = 0.25  # [s] camera follow and trail redraw: at most 4 Hz, frames come at 20
MAX_BEAMS = 30  # laser beams drawn; every hit point is still drawn as a point
TRAIL_POINTS = 512  # places kept per trail; a full trail is thinned to half, not cut
TRAIL_STEP = 0.01  # [scene units] a place closer than this to the last kept one is skipped
KEPT_TRAILS = 5  # finished episodes whose trails stay on screen
SURFACE_DEPTH = 1.7  # [m] the value surface's extent along the second state dimension
SURFACE_HEIGHT = 0.5  # [m] from the lowest to the highest value
SURFACE_GAP = 0.4  # [m] between the track (y = 0) and the value surface's near edge
VALUE_BANDS = 8  # viser meshes have one colour each: the surface is cut into value bands
LASER_HEIGHT = 0.15  # [m] where beams and hit points are drawn
WALL_HEIGHT = 0.3  # [m]
OBSTACLE_HEIGHT = 0.4  # [m]
ROBOT_HEIGHT = 0.25  # [m]
CAR_SIZE = (0.12, 0.06, 0.05)  # [m] the car box: along the track, across, up
DEFAULT_SPEED = {"mountain-car": 0.07, "line-car": 1.0}  # |v| bound when no value grid says

# viridis at the band centres: readable by the colour-blind, dark = low value
_VIRIDIS = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]])
UNKNOWN_COLOUR = (150, 150, 150)
WALL_COLOUR = (120, 120, 130)
OBSTACLE_COLOUR = (150, 100, 60)
GOAL_COLOUR = (40, 200, 80)
ROBOT_COLOUR = (40, 110, 230)
BEAM_COLOUR = (255, 170, 60)
HIT_COLOUR = (230, 80, 20)
FITTED_WALL_COLOUR = (30, 160, 255)
CENTRE_COLOUR = (40, 220, 120)
DETECTED_COLOUR = (230, 20, 30)
TRAIL_COLOUR = np.array([230.0, 40.0, 160.0])
OLD_TRAIL_COLOUR = np.array([200.0, 200.0, 210.0])


# ---- geometry ---------------------------------------------------------------------------------
def yaw_wxyz(theta: float) -> tuple[float, float, float, float]:
    """The quaternion turning +x to heading theta about +z."""
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def pitch_wxyz(slope: float) -> tuple[float, float, float, float]:
    """The quaternion tilting +x up a slope dz/dx (a negative turn about +y raises +x)."""
    angle = -math.atan(slope)
    return (math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0)


def show(handle: viser.SceneNodeHandle, visible: bool) -> None:
    """Set visibility only on a change: frames come at 20 Hz and most change nothing."""
    if handle.visible != visible:
        handle.visible = visible


def scene_bounds(scene: dict) -> tuple[float, float, float, float]:
    """xmin, xmax, ymin, ymax; a short list is padded so a bad scene still draws."""
    bounds = [float(b) for b in scene["bounds"]][:4]
    return tuple(bounds + [0.0, 1.0, 0.0, 1.0][len(bounds) :])  # type: ignore[return-value]


def segments_3d(segments: Sequence[Sequence[Sequence[float]]], z: float) -> np.ndarray:
    """2-D segments [[x0, y0], [x1, y1]] as an (N, 2, 3) array at height z."""
    flat = np.asarray(segments, dtype=np.float32).reshape(-1, 2, 2)
    out = np.full((flat.shape[0], 2, 3), z, dtype=np.float32)
    out[:, :, :2] = flat
    return out


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """Consecutive points (N, 3) as N - 1 segments (N - 1, 2, 3)."""
    return np.stack([points[:-1], points[1:]], axis=1)


def wall_box(segment: Sequence[Sequence[float]]) -> tuple[np.ndarray, float, float]:
    """The centre, length and heading of the box standing on a wall segment."""
    start, end = np.asarray(segment[0], dtype=float), np.asarray(segment[1], dtype=float)
    delta = end - start
    return (start + end) / 2, float(np.hypot(*delta)), float(math.atan2(delta[1], delta[0]))


@lru_cache(maxsize=8)
def beam_indices(count: int, limit: int = MAX_BEAMS) -> np.ndarray:
    """Evenly spread indices of at most limit of count laser points."""
    if count <= limit:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, limit).round().astype(int))


def band_colours(bands: int = VALUE_BANDS) -> np.ndarray:
    """The colour (bands, 3) of each value band, low to high."""
    at = np.linspace(0, len(_VIRIDIS) - 1, bands)
    return np.stack([np.interp(at, np.arange(len(_VIRIDIS)), _VIRIDIS[:, k]) for k in range(3)], 1)


def compact_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Only the vertices the faces use, so each band sends its own part of the grid."""
    used, inverse = np.unique(faces, return_inverse=True)
    return vertices[used], inverse.reshape(-1, 3).astype(np.uint32)


@dataclass(frozen=True)
class PhasePlane:
    """Where a 2-D state (position, velocity) lands beside the track: the value surface's box.

    The position axis keeps the track's own x, so the car and its state line up."""

    p_range: tuple[float, float]  # state dimension 0 (position) -> x
    v_range: tuple[float, float]  # state dimension 1 (velocity) -> y
    base: float  # [m] z of the lowest value

    def xy(self, p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.v_range
        y = SURFACE_GAP + (np.asarray(v, dtype=float) - lo) / max(hi - lo, 1e-12) * SURFACE_DEPTH
        return np.asarray(p, dtype=float), y

    @property
    def top(self) -> float:
        return self.base + SURFACE_HEIGHT


def surface_geometry(
    grid: dict, plane: PhasePlane
) -> tuple[np.ndarray, dict[int, np.ndarray], np.ndarray, np.ndarray]:
    """A ValueGrid's vertices, faces per value band, unknown faces, and heights in [0, 1]."""
    xs = np.asarray(grid["x"], dtype=float)
    ys = np.asarray(grid["y"], dtype=float)
    value = np.asarray(grid["value"], dtype=float).reshape(len(ys), len(xs))
    finite = np.isfinite(value)
    known = np.asarray(grid["known"], dtype=bool).reshape(len(ys), len(xs)) & finite
    low, high = (value[finite].min(), value[finite].max()) if finite.any() else (0.0, 0.0)
    if high > low:
        height = np.where(finite, (value - low) / (high - low), 0.0)
    else:  # a flat (or empty) value function: mid-height, so it is seen at all
        height = 0.5 * finite
    gx, gy = np.meshgrid(xs, ys)
    if list(grid["dims"]) == [0, 1]:
        px, py = plane.xy(gx, gy)
    else:  # other state dimensions: the grid's own ranges fill the same box
        p0, p1 = plane.p_range
        px = p0 + (gx - xs[0]) / max(xs[-1] - xs[0], 1e-12) * (p1 - p0)
        py = SURFACE_GAP + (gy - ys[0]) / max(ys[-1] - ys[0], 1e-12) * SURFACE_DEPTH
    vertices = np.stack([px, py, plane.base + SURFACE_HEIGHT * height], -1).reshape(-1, 3)
    nx, ny = len(xs), len(ys)
    corner = (np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).ravel()
    quads = np.stack([corner, corner + 1, corner + nx + 1, corner + nx], 1)
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    cell_height = (height[:-1, :-1] + height[:-1, 1:] + height[1:, :-1] + height[1:, 1:]) / 4
    cell_known = known[:-1, :-1] & known[:-1, 1:] & known[1:, :-1] & known[1:, 1:]
    band = np.minimum((cell_height * VALUE_BANDS).astype(int), VALUE_BANDS - 1).ravel()
    band = np.concatenate([band, band])  # each cell is two triangles
    cell_known = np.concatenate([cell_known.ravel(), cell_known.ravel()])
    bands = {b: faces[cell_known & (band == b)] for b in range(VALUE_BANDS)}
    bands = {b: f for b, f in bands.items() if len(f)}
    return vertices.astype(np.float32), bands, faces[~cell_known], height


# ---- the view ---------------------------------------------------------------------------------
class Viewer:
    """One viser server showing the followed session's world; safe to call from any thread."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self._host = host
        self._requested_port = port
        self._server: viser.ViserServer | None = None
        self._lock = threading.RLock()  # sessions step on their own threads
        self.followed_session: str | None = None
        self._shown_session: str | None = None  # whose frames the trails hold
        self._scene: dict | None = None
        self._nodes: dict[str, viser.SceneNodeHandle] = {}
        self._features: dict[str, list] = {}  # the sight features last drawn, by node name
        self._plane: PhasePlane | None = None
        self._grid: dict | None = None  # the last value grid, redrawn with a new scene
        self._heights: np.ndarray | None = None  # its drawn heights, to set the state marker on
        self._grid_axes = (np.zeros(1), np.zeros(1))
        self._trail = np.zeros((TRAIL_POINTS, 2))  # this episode's places (state or x, y)
        self._trail_length = 0
        self._trail_episode: int | None = None
        self._old_trails: deque[np.ndarray] = deque(maxlen=KEPT_TRAILS)
        self._last_tick = 0.0
        self._camera_target: np.ndarray | None = None
        self._placed_clients: set[int] = set()  # browsers whose camera already follows

    # ---- lifecycle ------------------------------------------------------------------------
    def start(self) -> int:
        """Start viser's own server thread (once) and return the port it really bound."""
        with self._lock:
            if self._server is None:
                # port 0 picks a free one; viser moves on from a busy port silently
                self._server = viser.ViserServer(
                    host=self._host, port=self._requested_port, verbose=False
                )
                # the share button would offer a public tunnel: not from a local studio
                self._server.gui.configure_theme(show_share_button=False, show_logo=False)
                # the view is embedded in the studio's page: the 3-D canvas matters, not the panel
                self._server.gui.main_panel.minimize()
            return self._server.get_port()

    def stop(self) -> None:
        """Stop the server; calling it again, or before start, does nothing."""
        with self._lock:
            server, self._server = self._server, None
            self._forget()  # a later start() begins from an empty view
        if server is not None:
            server.stop()

    @property
    def port(self) -> int | None:
        server = self._server
        return None if server is None else server.get_port()

    @property
    def server(self) -> viser.ViserServer | None:
        """The running viser server, for callers that add their own GUI."""
        return self._server

    def handle(self, name: str) -> viser.SceneNodeHandle | None:
        """The scene node this view drew under name (for example "/robot"), if any."""
        with self._lock:
            return self._nodes.get(name)

    def node_names(self) -> list[str]:
        with self._lock:
            return sorted(self._nodes)

    # ---- following ------------------------------------------------------------------------
    def follow(self, session_id: str) -> None:
        """Clear the view and show only this session from now on (its next scene redraws)."""
        with self._lock:
            self.followed_session = session_id
            self._shown_session = session_id
            self._clear_all()

    def _accepts(self, session: str | None) -> bool:
        followed = self.followed_session
        return followed is None or session is None or session == followed

    def _clear_all(self) -> None:
        server = self._server
        if server is not None:
            server.scene.reset()
        self._forget()

    def _forget(self) -> None:
        """Drop everything drawn and remembered (the caller clears or drops the scene)."""
        self._scene = None
        self._plane = None
        self._grid = None
        self._heights = None
        self._reset_trails()
        self._nodes.clear()
        self._features.clear()

    def _reset_trails(self) -> None:
        self._trail_length = 0
        self._trail_episode = None
        self._old_trails.clear()
        self._camera_target = None
        self._placed_clients.clear()  # the next frame puts every camera behind the robot

    @contextmanager
    def _drawing(self) -> Iterator[viser.ViserServer]:
        """The lock and viser's atomic batch: a frame's updates reach the browser together."""
        with self._lock:
            server = self._server
            if server is None:
                yield None  # type: ignore[misc]
                return
            with server.atomic():
                yield server

    # ---- the static world -----------------------------------------------------------------
    def show_scene(self, scene: dict, session: str | None = None) -> None:
        """Redraw the static world from a Scene message (Scene.model_dump())."""
        if not self._accepts(session):
            return
        with self._drawing() as server:
            if server is None:
                return
            new_world = self._scene is None or self._scene["world"] != scene["world"]
            if new_world:
                self._reset_trails()
                self._grid = None
                self._heights = None
            if session is not None:
                self._shown_session = session
            server.scene.reset()
            self._nodes.clear()
            self._features.clear()
            self._scene = scene
            world = scene["world"]
            if world in ROBOT_WORLDS:
                self._draw_robot_world(server, scene)
            elif world in STATE_WORLDS:
                self._draw_state_world(server, scene)
            self._redraw_trails()
            if self._grid is not None:
                self._draw_surface(self._grid)
            self._aim_initial_camera(server, scene, new_world)

    def _add(self, name: str, handle: viser.SceneNodeHandle) -> viser.SceneNodeHandle:
        self._nodes[name] = handle
        return handle

    def _draw_robot_world(self, server: viser.ViserServer, scene: dict) -> None:
        add = server.scene
        xmin, xmax, ymin, ymax = scene_bounds(scene)
        self._add(
            "/world/floor",
            add.add_grid(
                "/world/floor",
                width=xmax - xmin,
                height=ymax - ymin,
                position=((xmin + xmax) / 2, (ymin + ymax) / 2, 0.0),
                cell_size=0.5,
                section_size=1.0,
            ),
        )
        for i, segment in enumerate(scene["walls"]):
            centre, length, heading = wall_box(segment)
            name = f"/world/wall{i}"
            box = add.add_box(
                name,
                color=WALL_COLOUR,
                dimensions=(max(length, 0.02), 0.05, WALL_HEIGHT),
                position=(centre[0], centre[1], WALL_HEIGHT / 2),
                wxyz=yaw_wxyz(heading),
            )
            self._add(name, box)
        for i, (x, y, r) in enumerate(scene["circles"]):
            name = f"/world/obstacle{i}"
            self._add(
                name,
                add.add_cylinder(
                    name,
                    radius=r,
                    height=OBSTACLE_HEIGHT,
                    color=OBSTACLE_COLOUR,
                    position=(x, y, OBSTACLE_HEIGHT / 2),
                ),
            )
        self._draw_robot_goal(server, scene)
        radius = float(scene["robot_radius"]) or 0.2
        robot = self._add("/robot", add.add_frame("/robot", show_axes=False))
        self._add(
            "/robot/body",
            add.add_cylinder(
                "/robot/body",
                radius=radius,
                height=ROBOT_HEIGHT,
                color=ROBOT_COLOUR,
                position=(0.0, 0.0, ROBOT_HEIGHT / 2),
            ),
        )
        # the nose shows the heading; it sticks out ahead so it reads from any side
        self._add(
            "/robot/nose",
            add.add_box(
                "/robot/nose",
                color=(255, 255, 255),
                dimensions=(radius * 1.2, radius * 0.25, 0.03),
                position=(radius * 0.6, 0.0, ROBOT_HEIGHT + 0.015),
            ),
        )
        robot.visible = False  # until the first frame places it
        none = np.zeros((1, 2, 3), dtype=np.float32)
        lines = {
            "/sight/beams": (BEAM_COLOUR, 0.006),
            "/sight/walls": (FITTED_WALL_COLOUR, 0.03),
            "/sight/centre": (CENTRE_COLOUR, 0.03),
        }
        for name, (colour, thickness) in lines.items():
            handle = add.add_line_segments(name, none, colour, thickness=thickness, visible=False)
            self._add(name, handle)
        dot = np.zeros((1, 3), dtype=np.float32)
        clouds = {"/sight/hits": (HIT_COLOUR, 0.04), "/sight/obstacles": (DETECTED_COLOUR, 0.15)}
        for name, (colour, size) in clouds.items():
            handle = add.add_point_cloud(
                name,
                dot,
                colour,
                point_size=size,
                point_shape="circle",
                precision="float32",
                visible=False,
            )
            self._add(name, handle)

    def _corridor_span(self, scene: dict) -> tuple[float, float]:
        """The corridor's y extent: its walls' if drawn, else the scene bounds."""
        if scene["walls"]:
            ys = np.asarray(scene["walls"], dtype=float)[:, :, 1]
            return float(ys.min()), float(ys.max())
        return scene_bounds(scene)[2:]

    def _draw_robot_goal(self, server: viser.ViserServer, scene: dict) -> None:
        goal = scene["goal"]
        if scene["world"] == "corridor" and len(goal) >= 2:
            y0, y1 = self._corridor_span(scene)
            x0, x1 = float(goal[0]), float(goal[1])
            handle = server.scene.add_box(
                "/world/goal",
                color=GOAL_COLOUR,
                dimensions=(abs(x1 - x0), y1 - y0, 0.02),
                position=((x0 + x1) / 2, (y0 + y1) / 2, 0.01),
                opacity=0.35,
            )
            self._add("/world/goal", handle)
        elif len(goal) >= 3:
            handle = server.scene.add_cylinder(
                "/world/goal",
                radius=float(goal[2]),
                height=0.02,
                color=GOAL_COLOUR,
                position=(float(goal[0]), float(goal[1]), 0.01),
                opacity=0.4,
            )
            self._add("/world/goal", handle)

    def _draw_state_world(self, server: viser.ViserServer, scene: dict) -> None:
        add = server.scene
        world = scene["world"]
        bounds = list(scene["bounds"])
        if world == "mountain-car":
            lo, hi = (bounds[0], bounds[1]) if len(bounds) >= 2 else (-1.2, 0.5)
            hill = self._hill(scene)
            track = np.stack([hill[:, 0], np.zeros(len(hill)), hill[:, 1]], 1)
            base = float(hill[:, 1].min()) - 0.15
        else:
            lo, hi = (bounds[0], bounds[1]) if len(bounds) >= 2 else (-1.0, 1.0)
            track = np.array([[lo, 0.0, 0.0], [hi, 0.0, 0.0]])
            base = -0.7
        segments = polyline_segments(track.astype(np.float32))
        self._add("/world/track", add.add_line_segments("/world/track", segments, (90, 90, 90)))
        goal = float(scene["goal"][0]) if scene["goal"] else (0.5 if world == "mountain-car" else 0)
        foot = self._track_height(goal)
        pole = np.array([[[goal, 0.0, foot], [goal, 0.0, foot + 0.25]]], dtype=np.float32)
        self._add("/world/goal", add.add_line_segments("/world/goal", pole, GOAL_COLOUR))
        flag = add.add_box(
            "/world/goal/flag",
            color=GOAL_COLOUR,
            dimensions=(0.08, 0.005, 0.05),
            position=(goal + 0.04, 0.0, foot + 0.225),
        )
        self._add("/world/goal/flag", flag)
        car = add.add_box("/car", color=ROBOT_COLOUR, dimensions=CAR_SIZE, visible=False)
        self._add("/car", car)
        speed = DEFAULT_SPEED[world]
        self._plane = PhasePlane((float(lo), float(hi)), (-speed, speed), base)
        if self._grid is not None and list(self._grid["dims"]) == [0, 1]:
            ys = self._grid["y"]
            self._plane = PhasePlane(self._plane.p_range, (ys[0], ys[-1]), base)
        self._draw_phase_frame(server)

    def _draw_phase_frame(self, server: viser.ViserServer) -> None:
        """The value surface's floor and axis names, so an empty learner still shows where."""
        plane = self._plane
        if plane is None:
            return
        (x0, x1), y0 = plane.p_range, SURFACE_GAP
        floor = server.scene.add_grid(
            "/phase/floor",
            width=x1 - x0,
            height=SURFACE_DEPTH,
            position=((x0 + x1) / 2, y0 + SURFACE_DEPTH / 2, plane.base),
            cell_size=(x1 - x0) / 4,
            section_size=(x1 - x0) / 2,
        )
        self._add("/phase/floor", floor)
        for name, text, at in (
            ("/phase/position", "position", ((x0 + x1) / 2, y0 - 0.1, plane.base)),
            ("/phase/velocity", "velocity", (x1 + 0.1, y0 + SURFACE_DEPTH / 2, plane.base)),
        ):
            self._add(name, server.scene.add_label(name, text, position=at))
        marker = server.scene.add_icosphere(
            "/phase/state", radius=0.03, color=(230, 40, 160), visible=False
        )
        self._add("/phase/state", marker)

    def _hill(self, scene: dict) -> np.ndarray:
        """Mountain-car's hill samples (x, height): the scene's, else sin(3x)."""
        if scene.get("hill"):
            return np.asarray(scene["hill"], dtype=float).reshape(-1, 2)
        xs = np.linspace(-1.2, 0.5, 60)
        return np.stack([xs, np.sin(3 * xs)], 1)

    def _track_height(self, x: float) -> float:
        scene = self._scene
        if scene is None or scene["world"] != "mountain-car":
            return 0.0
        hill = self._hill(scene)
        return float(np.interp(x, hill[:, 0], hill[:, 1]))

    def _aim_initial_camera(self, server: viser.ViserServer, scene: dict, new_world: bool) -> None:
        """Where a newly connected browser looks first (and where "reset view" goes); browsers
        already watching are turned there too when the world itself changed."""
        bounds = scene_bounds(scene)
        if scene["world"] in STATE_WORLDS:
            # the track in front, the value surface behind and below it, all in view
            middle = (bounds[0] + bounds[1]) / 2
            base = self._plane.base if self._plane is not None else 0.0
            look_at = (middle, 0.8, base / 3)
            position = (middle, -2.4, 1.0)
        else:  # robot worlds: an overview until the first frame puts it behind the robot
            middle = ((bounds[0] + bounds[1]) / 2, (bounds[2] + bounds[3]) / 2)
            reach = max(bounds[1] - bounds[0], bounds[3] - bounds[2])
            look_at = (middle[0], middle[1], 0.0)
            position = (middle[0] - 0.4 * reach, middle[1] - 0.4 * reach, 0.6 * reach)
        server.initial_camera.position = position
        server.initial_camera.look_at = look_at
        if new_world:
            for client in server.get_clients().values():
                client.camera.position = position
                client.camera.look_at = look_at

    # ---- value surface ----------------------------------------------------------------------
    def show_value_surface(self, grid: dict, session: str | None = None) -> None:
        """Draw a ValueGrid as a surface beside the track (mountain-car, line-car only)."""
        if not self._accepts(session):
            return
        with self._drawing() as server:
            if server is None or self._scene is None or self._scene["world"] not in STATE_WORLDS:
                return
            self._grid = grid
            if list(grid["dims"]) == [0, 1] and self._plane is not None and len(grid["y"]) > 1:
                plane = self._plane
                self._plane = PhasePlane(plane.p_range, (grid["y"][0], grid["y"][-1]), plane.base)
            self._draw_surface(grid)

    def _draw_surface(self, grid: dict) -> None:
        server, plane = self._server, self._plane
        if server is None or plane is None or len(grid["x"]) < 2 or len(grid["y"]) < 2:
            return
        vertices, bands, unknown, self._heights = surface_geometry(grid, plane)
        self._grid_axes = (np.asarray(grid["x"], dtype=float), np.asarray(grid["y"], dtype=float))
        colours = band_colours()
        wanted = {f"/phase/value{b}" for b in bands}
        if len(unknown):
            wanted.add("/phase/unknown")
        for name in [
            n for n in self._nodes if n.startswith("/phase/value") or n == "/phase/unknown"
        ]:
            if name not in wanted:
                self._nodes.pop(name).remove()
        for b, faces in bands.items():
            name = f"/phase/value{b}"
            v, f = compact_mesh(vertices, faces)
            colour = tuple(int(c) for c in colours[b])
            mesh = server.scene.add_mesh_simple(name, v, f, color=colour, side="double")
            self._add(name, mesh)
        if len(unknown):
            v, f = compact_mesh(vertices, unknown)
            mesh = server.scene.add_mesh_simple(
                "/phase/unknown", v, f, color=UNKNOWN_COLOUR, opacity=0.35, side="double"
            )
            self._add("/phase/unknown", mesh)

    def _surface_height(self, p: float, v: float) -> float:
        """The drawn surface's height at a state (nearest grid point), for the state marker."""
        plane, heights = self._plane, self._heights
        if plane is None:
            return 0.0
        if heights is None or self._grid is None or list(self._grid["dims"]) != [0, 1]:
            return plane.top + 0.03
        xs, ys = self._grid_axes
        i, j = int(np.abs(xs - p).argmin()), int(np.abs(ys - v).argmin())
        return plane.base + SURFACE_HEIGHT * float(heights[j, i]) + 0.03

    # ---- frames -----------------------------------------------------------------------------
    def show_frame(self, frame: dict) -> None:
        """Move the robot or car, its sight and its trail (a StateFrame.model_dump())."""
        if not self._accepts(frame.get("session")):
            return
        with self._drawing() as server:
            scene = self._scene
            if server is None or scene is None:
                return  # nothing to place it in until a scene arrives
            session = frame.get("session")
            if session != self._shown_session:
                self._reset_trails()  # another session's frames: its trails are not ours
                self._shown_session = session
                self._redraw_trails()
            if self._trail_episode is not None and frame["episode"] != self._trail_episode:
                self._end_episode_locked()
            self._trail_episode = frame["episode"]
            place = [float(v) for v in frame["place"]]
            if scene["world"] in ROBOT_WORLDS and len(place) >= 3:
                self._place_robot(place, frame.get("sight"))
                self._extend_trail(place[0], place[1])
            elif scene["world"] in STATE_WORLDS and len(place) >= 1:
                velocity = place[1] if len(place) >= 2 else 0.0
                self._place_car(place[0], velocity)
                self._extend_trail(place[0], velocity)
            now = time.monotonic()
            if now - self._last_tick >= FOLLOW_PERIOD or frame.get("done"):
                self._last_tick = now
                self._draw_trail()
                if scene["world"] in ROBOT_WORLDS and len(place) >= 3:
                    self._follow_robot(server, place)

    def _place_robot(self, pose: list[float], sight: dict | None) -> None:
        x, y, theta = pose[:3]
        robot = self._nodes["/robot"]
        robot.position = (x, y, 0.0)
        robot.wxyz = yaw_wxyz(theta)
        show(robot, True)
        self._show_scan(x, y, sight["points"] if sight else [])
        self._show_feature("/sight/walls", sight["walls"] if sight else [])
        centre = sight["centre"] if sight else None
        self._show_feature("/sight/centre", [centre] if centre else [])
        self._show_feature("/sight/obstacles", sight["obstacles"] if sight else [])

    def _show_scan(self, x: float, y: float, hits: list) -> None:
        """Beams from the robot to a spread of the laser's hits, and every hit as a point."""
        beams, cloud = self._nodes["/sight/beams"], self._nodes["/sight/hits"]
        points = np.asarray(hits, dtype=np.float32).reshape(-1, 2)
        if not len(points):
            show(beams, False)
            show(cloud, False)
            return
        chosen = points[beam_indices(len(points))]
        rays = np.empty((len(chosen), 2, 3), dtype=np.float32)
        rays[:, 0] = (x, y, LASER_HEIGHT)
        rays[:, 1, :2] = chosen
        rays[:, 1, 2] = LASER_HEIGHT
        beams.points = rays
        at = np.full((len(points), 3), LASER_HEIGHT, dtype=np.float32)
        at[:, :2] = points
        cloud.points = at
        show(beams, True)
        show(cloud, True)

    def _show_feature(self, name: str, items: list) -> None:
        """Fitted segments or detected centres; features often repeat, so unchanged are skipped."""
        handle = self._nodes[name]
        if items and items != self._features.get(name):
            if name == "/sight/obstacles":
                found = np.asarray(items, dtype=np.float32).reshape(-1, 2)
                markers = np.full((len(found), 3), OBSTACLE_HEIGHT + 0.1, dtype=np.float32)
                markers[:, :2] = found
                handle.points = markers
            else:
                handle.points = segments_3d(items, 0.03)
        self._features[name] = items
        show(handle, bool(items))

    def _place_car(self, p: float, v: float) -> None:
        car = self._nodes["/car"]
        scene = self._scene
        if scene is not None and scene["world"] == "mountain-car":
            hill = self._hill(scene)
            z = float(np.interp(p, hill[:, 0], hill[:, 1]))
            slope = float(np.interp(p, hill[:, 0], np.gradient(hill[:, 1], hill[:, 0])))
            # sit on the curve, not in it: lift along the curve's normal by half the box
            normal = np.array([-slope, 0.0, 1.0]) / math.hypot(slope, 1.0)
            car.position = tuple(np.array([p, 0.0, z]) + normal * CAR_SIZE[2] / 2)
            car.wxyz = pitch_wxyz(slope)
        else:
            car.position = (p, 0.0, CAR_SIZE[2] / 2)
        show(car, True)
        marker, plane = self._nodes.get("/phase/state"), self._plane
        if marker is not None and plane is not None:
            x, y = plane.xy(np.array(p), np.array(v))
            marker.position = (float(x), float(y), self._surface_height(p, v))
            show(marker, True)

    # ---- trails -----------------------------------------------------------------------------
    def _extend_trail(self, a: float, b: float) -> None:
        n = self._trail_length
        if n and self._trail_distance(self._trail[n - 1], np.array([a, b])) < TRAIL_STEP:
            return
        if n == TRAIL_POINTS:  # thin the whole episode rather than forget its start
            kept = self._trail[:n:2].copy()
            n = len(kept)
            self._trail[:n] = kept
        self._trail[n] = (a, b)
        self._trail_length = n + 1

    def _trail_distance(self, last: np.ndarray, new: np.ndarray) -> float:
        plane = self._plane
        if plane is None:
            return float(np.hypot(*(new - last)))
        # state worlds: measure in the drawn plane, where velocity is stretched to metres
        xl, yl = plane.xy(last[0], last[1])
        xn, yn = plane.xy(new[0], new[1])
        return float(math.hypot(float(xn - xl), float(yn - yl)))

    def _trail_points(self, places: np.ndarray) -> np.ndarray:
        """Trail places (state or x, y) as 3-D points: on the floor, or over the value box."""
        out = np.empty((len(places), 3), dtype=np.float32)
        plane = self._plane
        if plane is None:
            out[:, :2] = places
            out[:, 2] = 0.03
        else:
            x, y = plane.xy(places[:, 0], places[:, 1])
            out[:, 0], out[:, 1], out[:, 2] = x, y, plane.top + 0.02
        return out

    def _draw_trail(self) -> None:
        server = self._server
        if server is None or self._scene is None:
            return
        n = self._trail_length
        handle = self._nodes.get("/trail/current")
        if n < 2:
            if handle is not None:
                handle.visible = False
            return
        segments = polyline_segments(self._trail_points(self._trail[:n]))
        if handle is None:
            handle = server.scene.add_line_segments(
                "/trail/current", segments, tuple(TRAIL_COLOUR.astype(int)), thickness=0.015
            )
            self._add("/trail/current", handle)
        else:
            handle.points = segments
        handle.visible = True

    def _redraw_trails(self) -> None:
        """Draw the kept trails afresh (after a scene reset or when the list changes)."""
        server = self._server
        for name in [n for n in self._nodes if n.startswith("/trail/")]:
            self._nodes.pop(name).remove()
        if server is None or self._scene is None:
            return
        count = len(self._old_trails)
        for age, places in enumerate(reversed(self._old_trails)):
            # the newest finished trail is darkest, older ones fade towards the background
            share = (age + 1) / (count + 1)
            colour = tuple(int(c) for c in TRAIL_COLOUR * (1 - share) + OLD_TRAIL_COLOUR * share)
            name = f"/trail/old{age}"
            segments = polyline_segments(self._trail_points(places))
            handle = server.scene.add_line_segments(name, segments, colour, thickness=0.008)
            self._add(name, handle)
        self._draw_trail()

    def end_episode(self) -> None:
        """Keep the finished episode's trail (the last KEPT_TRAILS stay) and start a new one."""
        with self._drawing():
            self._end_episode_locked()
            self._trail_episode = None

    def _end_episode_locked(self) -> None:
        if self._trail_length >= 2:
            self._old_trails.append(self._trail[: self._trail_length].copy())
        self._trail_length = 0
        self._redraw_trails()

    # ---- camera -----------------------------------------------------------------------------
    def _follow_robot(self, server: viser.ViserServer, pose: list[float]) -> None:
        """Carry every browser's camera along with the robot, keeping its own angle and zoom."""
        x, y, theta = pose[:3]
        target = np.array([x, y, 0.0])
        ahead = np.array([math.cos(theta), math.sin(theta), 0.0])
        look_at = target + 0.5 * ahead
        behind = target - 2.5 * ahead + np.array([0.0, 0.0, 2.0])
        previous = self._camera_target
        moved = previous is None or float(np.hypot(*(target - previous)[:2])) >= 0.01
        if moved:
            self._camera_target = target
            # new browsers (and "reset view") start behind and above the robot
            server.initial_camera.position = tuple(behind)
            server.initial_camera.look_at = tuple(look_at)
        clients = server.get_clients()
        self._placed_clients &= set(clients)
        for client_id, client in clients.items():
            camera = client.camera
            if client_id not in self._placed_clients:
                # a browser's first camera report can predate its own initial camera:
                # put a new one behind the robot outright
                camera.position = tuple(behind)
                camera.look_at = tuple(look_at)
                self._placed_clients.add(client_id)
            elif moved:
                # keep the browser's orbit (camera minus look-at: its angle and zoom) and move
                # its look-at onto the robot; the orbit does not change when the camera is
                # carried along, so a report still in flight cannot drag the camera back.
                # Setting the position moves viser's look-at by the same shift.
                orbit = np.asarray(camera.position) - np.asarray(camera.look_at)
                camera.position = tuple(look_at + orbit)
