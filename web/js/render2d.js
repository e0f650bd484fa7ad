// render2d.js: the 2-D canvas view of a world: the Scene's layout, the robot or car from each
// StateFrame, what the robot sees, trails of recent episodes, show-and-tell marks, replays,
// and dragging (robot, car, obstacles) while the world is paused.

const TRAILS_KEPT = 5;
const TRAIL_POINTS_MAX = 5000; // a long phase-one drive must not grow without bound
const MARGIN_PX = 14;
const MIN_BODY_PX = 7; // a tiny robot_radius must still be visible and grabbable
const GRAB_SLACK_PX = 6;

const COLOURS = {
  background: "#fbfcfd",
  grid: "#eef1f4",
  wall: "#3d4650",
  obstacle: "#b9a68f",
  obstacleEdge: "#7d6b55",
  goal: "rgba(46, 160, 67, 0.22)",
  goalEdge: "#2e9c43",
  robot: "#2563eb",
  robotEdge: "#1e40af",
  ghost: "#2563eb",
  replay: "#9333ea",
  trail: "37, 99, 235",
  laser: "#f59e0b",
  seenWall: "#db2777",
  seenCentre: "#0891b2",
  seenObstacle: "#dc2626",
  good: "#16a34a",
  bad: "#dc2626",
  track: "#5b6570",
  text: "#4b5563",
};

/** Worlds whose place is a state [x, v] on a one-dimensional track. */
export const isTrackWorld = (world) => world === "mountain-car" || world === "line-car";

/**
 * Fit bounds [xmin, xmax, ymin, ymax] into a width x height box keeping the aspect ratio.
 * @returns {{scale: number, ox: number, oy: number}} screen = (ox + x*scale, oy - y*scale)
 */
export function fitBounds(bounds, width, height, margin = MARGIN_PX) {
  const [xmin, xmax, ymin, ymax] = bounds;
  const spanX = Math.max(xmax - xmin, 1e-9);
  const spanY = Math.max(ymax - ymin, 1e-9);
  const scale = Math.max(
    1e-9,
    Math.min((width - 2 * margin) / spanX, (height - 2 * margin) / spanY),
  );
  // Centre the drawing: the spare room goes equally to both sides.
  const ox = (width - spanX * scale) / 2 - xmin * scale;
  const oy = (height + spanY * scale) / 2 + ymin * scale;
  return { scale, ox, oy };
}

export const toScreen = (t, [x, y]) => [t.ox + x * t.scale, t.oy - y * t.scale];
export const toWorld = (t, [px, py]) => [(px - t.ox) / t.scale, (t.oy - py) / t.scale];

/** Height of the track at x: the scene's hill samples interpolated, else sin(3x) (A.1). */
export function trackHeight(scene, x) {
  if (scene.world === "line-car") return 0;
  const hill = scene.hill || [];
  if (hill.length < 2) return Math.sin(3 * x);
  if (x <= hill[0][0]) return hill[0][1];
  for (let i = 1; i < hill.length; i += 1) {
    const [x1, y1] = hill[i];
    if (x <= x1) {
      const [x0, y0] = hill[i - 1];
      return y0 + ((y1 - y0) * (x - x0)) / Math.max(x1 - x0, 1e-12);
    }
  }
  return hill[hill.length - 1][1];
}

/** Where a place is drawn, in world coordinates: the pose's (x, y), or the car on its track. */
export function placePoint(scene, place) {
  if (isTrackWorld(scene.world)) return [place[0], trackHeight(scene, place[0])];
  return [place[0], place[1]];
}

/** Bounds widened so a degenerate axis (line-car's flat line) still gets some height. */
function viewBounds(scene) {
  const [xmin, xmax, ymin, ymax] = scene.bounds;
  if (ymax - ymin > 1e-6) return scene.bounds;
  const half = (xmax - xmin) * 0.15;
  return [xmin, xmax, ymin - half, ymax + half];
}

export class View2D {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{onPlace?: function(number[]), onMoveObstacle?: function(number, number[])}} callbacks
   */
  constructor(canvas, callbacks = {}) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.callbacks = callbacks;
    this.scene = null;
    this.frame = null;
    this.marks = [];
    this.trails = []; // finished episodes' places, oldest first
    this.current = { episode: null, places: [] };
    this.pending = null; // a place dragged to while paused, not yet used
    this.replay = null; // {places, index, timer}
    this.editable = false;
    this.drag = null; // {kind: "robot"|"obstacle", index, place}
    this.frameRequested = false;
    this.bindPointer();
    new ResizeObserver(() => this.requestDraw()).observe(canvas);
  }

  // ---- inputs -----------------------------------------------------------------------------
  setScene(scene) {
    if (this.scene && this.scene.world !== scene.world) this.clearTrails();
    this.scene = scene;
    this.requestDraw();
  }

  setFrame(frame) {
    this.frame = frame;
    this.extendTrail(frame);
    this.requestDraw();
  }

  setMarks(marks) {
    this.marks = marks || [];
    this.requestDraw();
  }

  /** Dragging is allowed only while the world is paused (the server would fight the person). */
  setEditable(editable) {
    this.editable = editable;
    if (!editable) this.drag = null;
    this.canvas.classList.toggle("editable", editable);
    this.requestDraw();
  }

  setPending(place) {
    this.pending = place;
    this.requestDraw();
  }

  /** Replace the trails, e.g. with recent episodes fetched on resume (oldest first). */
  setTrails(placesList) {
    this.trails = placesList.slice(-TRAILS_KEPT);
    this.requestDraw();
  }

  /** Forget everything about the session shown (another one is being opened). */
  reset() {
    this.stopReplay();
    this.scene = null;
    this.frame = null;
    this.marks = [];
    this.pending = null;
    this.drag = null;
    this.clearTrails();
    this.requestDraw();
  }

  clearTrails() {
    this.trails = [];
    this.current = { episode: null, places: [] };
  }

  extendTrail(frame) {
    if (frame.episode !== this.current.episode) this.finishTrail(frame.episode);
    const places = this.current.places;
    if (places.length < TRAIL_POINTS_MAX) places.push(frame.place);
    if (frame.done) this.finishTrail(frame.episode);
  }

  finishTrail(nextEpisode) {
    if (this.current.places.length > 1) {
      this.trails.push(this.current.places);
      this.trails = this.trails.slice(-TRAILS_KEPT);
    }
    this.current = { episode: nextEpisode, places: [] };
  }

  /** Animate an episode's places; period [s] per step, divided by speed. */
  playReplay(places, period = 0.05, speed = 1) {
    this.stopReplay();
    if (!places.length) return;
    const replay = { places, index: 0, timer: null };
    const stepMs = Math.max(10, (1000 * period) / Math.max(speed, 1e-3));
    replay.timer = setInterval(() => {
      replay.index += 1;
      if (replay.index >= places.length) this.stopReplay();
      this.requestDraw();
    }, stepMs);
    this.replay = replay;
    this.requestDraw();
  }

  stopReplay() {
    if (this.replay) clearInterval(this.replay.timer);
    this.replay = null;
    this.requestDraw();
  }

  // ---- geometry ---------------------------------------------------------------------------
  get transform() {
    const { width, height } = this.canvas.getBoundingClientRect();
    return fitBounds(this.shownBounds(), width, height);
  }

  /**
   * The area shown: the scene's bounds, grown on the robot worlds to hold the robot, its
   * trails and the marks (the obstacle floor is open: the robot can leave the layout's box).
   * Frozen during a drag, or the robot would slide away from under the pointer.
   */
  shownBounds() {
    if (this.drag?.bounds) return this.drag.bounds;
    const base = viewBounds(this.scene);
    if (isTrackWorld(this.scene.world)) return base;
    let [xmin, xmax, ymin, ymax] = base;
    const pad = (this.scene.robot_radius || 0) * 1.5;
    const include = (place) => {
      if (!place || !Number.isFinite(place[0]) || !Number.isFinite(place[1])) return;
      xmin = Math.min(xmin, place[0] - pad);
      xmax = Math.max(xmax, place[0] + pad);
      ymin = Math.min(ymin, place[1] - pad);
      ymax = Math.max(ymax, place[1] + pad);
    };
    include(this.frame?.place);
    include(this.pending);
    for (const mark of this.marks) include(mark.place);
    for (const places of [...this.trails, this.current.places, this.replay?.places ?? []]) {
      for (const place of places) include(place);
    }
    return [xmin, xmax, ymin, ymax];
  }

  bodyRadiusPx(t) {
    return Math.max(MIN_BODY_PX, (this.scene.robot_radius || 0) * t.scale);
  }

  /** The place the robot is shown at: a drag in progress, else the newest frame. */
  shownPlace() {
    if (this.drag?.kind === "robot") return this.drag.place;
    return this.frame?.place ?? null;
  }

  // ---- pointer: drag the robot or an obstacle ---------------------------------------------
  bindPointer() {
    const c = this.canvas;
    c.addEventListener("pointerdown", (event) => this.pointerDown(event));
    c.addEventListener("pointermove", (event) => this.pointerMove(event));
    c.addEventListener("pointerup", (event) => this.pointerUp(event));
    c.addEventListener("pointercancel", () => {
      this.drag = null;
      this.requestDraw();
    });
    c.addEventListener("wheel", (event) => this.wheel(event), { passive: false });
  }

  eventPoint(event) {
    const box = this.canvas.getBoundingClientRect();
    return [event.clientX - box.left, event.clientY - box.top];
  }

  /** What is under a screen point: {kind: "robot"} or {kind: "obstacle", index}, or null. */
  hitTest(point) {
    if (!this.scene) return null;
    const t = this.transform;
    // The ghost of a dragged place can be grabbed again, and so can the robot itself.
    for (const place of [this.pending, this.frame?.place]) {
      if (!place) continue;
      const [rx, ry] = toScreen(t, placePoint(this.scene, place));
      if (Math.hypot(point[0] - rx, point[1] - ry) <= this.bodyRadiusPx(t) + GRAB_SLACK_PX) {
        return { kind: "robot" };
      }
    }
    const circles = this.scene.circles || [];
    for (let index = 0; index < circles.length; index += 1) {
      const [cx, cy, r] = circles[index];
      const [sx, sy] = toScreen(t, [cx, cy]);
      if (Math.hypot(point[0] - sx, point[1] - sy) <= r * t.scale + GRAB_SLACK_PX) {
        return { kind: "obstacle", index };
      }
    }
    return null;
  }

  pointerDown(event) {
    if (!this.editable || !this.scene) return;
    const hit = this.hitTest(this.eventPoint(event));
    if (!hit) return;
    this.canvas.setPointerCapture(event.pointerId);
    this.drag = { ...hit, place: null, bounds: null };
    this.drag.bounds = this.shownBounds();
    this.pointerMove(event);
    event.preventDefault();
  }

  pointerMove(event) {
    if (!this.scene) return;
    const point = this.eventPoint(event);
    if (!this.drag) {
      const hover = this.editable && this.hitTest(point);
      this.canvas.style.cursor = hover ? "grab" : "";
      return;
    }
    const world = toWorld(this.transform, point);
    this.drag.place = this.drag.kind === "robot" ? this.robotPlaceAt(world) : this.clampXY(world);
    this.canvas.style.cursor = "grabbing";
    this.requestDraw();
  }

  pointerUp(event) {
    const drag = this.drag;
    this.drag = null;
    this.canvas.style.cursor = "";
    if (!drag || !drag.place) return;
    if (drag.kind === "robot") {
      this.pending = drag.place;
      this.callbacks.onPlace?.(drag.place);
    } else {
      this.callbacks.onMoveObstacle?.(drag.index, drag.place);
    }
    this.requestDraw();
    event.preventDefault();
  }

  /** The wheel over the robot turns the dragged pose by 15 degrees (robot worlds only). */
  wheel(event) {
    if (!this.editable || !this.scene || isTrackWorld(this.scene.world)) return;
    if (this.hitTest(this.eventPoint(event))?.kind !== "robot") return;
    event.preventDefault();
    const place = [...(this.pending ?? this.frame?.place ?? [])];
    if (place.length < 3) return;
    place[2] = wrapAngle(place[2] + Math.sign(event.deltaY) * (Math.PI / 12));
    this.pending = place;
    this.callbacks.onPlace?.(place);
    this.requestDraw();
  }

  /** A robot keeps its heading when moved; a car is put on its track at rest (v = 0). */
  robotPlaceAt(world) {
    const [xmin, xmax] = this.scene.bounds;
    if (isTrackWorld(this.scene.world)) {
      return [Math.max(xmin, Math.min(xmax, world[0])), 0];
    }
    const theta = (this.pending ?? this.frame?.place)?.[2] ?? 0;
    return [...this.clampXY(world), theta];
  }

  clampXY([x, y]) {
    const [xmin, xmax, ymin, ymax] = this.shownBounds();
    return [Math.max(xmin, Math.min(xmax, x)), Math.max(ymin, Math.min(ymax, y))];
  }

  // ---- drawing ----------------------------------------------------------------------------
  requestDraw() {
    if (this.frameRequested) return;
    this.frameRequested = true;
    requestAnimationFrame(() => {
      this.frameRequested = false;
      this.draw();
    });
  }

  /** Size the backing store to the CSS size times devicePixelRatio, so lines stay sharp. */
  prepare() {
    const { width, height } = this.canvas.getBoundingClientRect();
    const ratio = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(width * ratio));
    const h = Math.max(1, Math.round(height * ratio));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    this.ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    return { width, height };
  }

  draw() {
    const { width, height } = this.prepare();
    const ctx = this.ctx;
    ctx.fillStyle = COLOURS.background;
    ctx.fillRect(0, 0, width, height);
    if (!this.scene) {
      drawCentredText(ctx, "no session open", width, height);
      return;
    }
    const t = this.transform;
    this.drawLayout(t);
    this.drawTrails(t);
    this.drawMarks(t);
    if (this.frame?.sight) this.drawSight(t, this.frame.sight);
    this.drawBodies(t);
    this.drawCaption(height);
  }

  drawLayout(t) {
    const scene = this.scene;
    if (isTrackWorld(scene.world)) {
      this.drawTrack(t);
    } else {
      this.drawGrid(t);
      this.drawGoal(t);
      for (const wall of scene.walls || []) strokeSegment(this.ctx, t, wall, COLOURS.wall, 3);
      for (const circle of scene.circles || []) this.drawObstacle(t, circle);
    }
  }

  /** One-metre grid lines, so distances can be read off the robot worlds. */
  drawGrid(t) {
    const [xmin, xmax, ymin, ymax] = this.shownBounds();
    const ctx = this.ctx;
    ctx.strokeStyle = COLOURS.grid;
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let x = Math.ceil(xmin); x <= xmax; x += 1) {
      ctx.moveTo(...toScreen(t, [x, ymin]));
      ctx.lineTo(...toScreen(t, [x, ymax]));
    }
    for (let y = Math.ceil(ymin); y <= ymax; y += 1) {
      ctx.moveTo(...toScreen(t, [xmin, y]));
      ctx.lineTo(...toScreen(t, [xmax, y]));
    }
    ctx.stroke();
  }

  drawGoal(t) {
    const { goal, world, bounds } = this.scene;
    const ctx = this.ctx;
    if (!goal || !goal.length) return;
    ctx.fillStyle = COLOURS.goal;
    ctx.strokeStyle = COLOURS.goalEdge;
    ctx.lineWidth = 1.5;
    if (world === "obstacles" && goal.length >= 3) {
      const [sx, sy] = toScreen(t, goal);
      ctx.beginPath();
      ctx.arc(sx, sy, Math.max(3, goal[2] * t.scale), 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
    } else if (world === "corridor" && goal.length >= 2) {
      // The goal is a band across the corridor between x_from and x_to.
      const [x0, y0] = toScreen(t, [goal[0], bounds[3]]);
      const [x1, y1] = toScreen(t, [goal[1], bounds[2]]);
      ctx.fillRect(x0, y0, x1 - x0, y1 - y0);
    }
  }

  drawObstacle(t, [x, y, r]) {
    const ctx = this.ctx;
    const [sx, sy] = toScreen(t, [x, y]);
    ctx.beginPath();
    ctx.arc(sx, sy, Math.max(2, r * t.scale), 0, 2 * Math.PI);
    ctx.fillStyle = COLOURS.obstacle;
    ctx.fill();
    ctx.strokeStyle = COLOURS.obstacleEdge;
    ctx.lineWidth = this.editable ? 2 : 1;
    ctx.stroke();
  }

  /** Mountain-car's hill (or line-car's line), with the goal as a flag. */
  drawTrack(t) {
    const scene = this.scene;
    const ctx = this.ctx;
    const [xmin, xmax] = scene.bounds;
    const samples = 200;
    ctx.beginPath();
    for (let i = 0; i <= samples; i += 1) {
      const x = xmin + ((xmax - xmin) * i) / samples;
      const [sx, sy] = toScreen(t, [x, trackHeight(scene, x)]);
      if (i === 0) ctx.moveTo(sx, sy);
      else ctx.lineTo(sx, sy);
    }
    ctx.strokeStyle = COLOURS.track;
    ctx.lineWidth = 3;
    ctx.stroke();
    if (scene.goal && scene.goal.length) this.drawFlag(t, scene.goal[0]);
  }

  drawFlag(t, x) {
    const ctx = this.ctx;
    const [sx, sy] = toScreen(t, [x, trackHeight(this.scene, x)]);
    ctx.strokeStyle = COLOURS.goalEdge;
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(sx, sy);
    ctx.lineTo(sx, sy - 28);
    ctx.stroke();
    ctx.fillStyle = COLOURS.goalEdge;
    ctx.beginPath();
    ctx.moveTo(sx, sy - 28);
    ctx.lineTo(sx + 14, sy - 23);
    ctx.lineTo(sx, sy - 18);
    ctx.fill();
  }

  /** Older trails fade: the newest is the most opaque. */
  drawTrails(t) {
    const all = [...this.trails, this.current.places];
    all.forEach((places, i) => {
      const age = all.length - 1 - i; // 0 for the episode now running
      const alpha = Math.max(0.12, 0.7 - age * 0.12);
      this.strokePlaces(t, places, `rgba(${COLOURS.trail}, ${alpha})`, age === 0 ? 2 : 1.5);
    });
    if (this.replay) {
      const shown = this.replay.places.slice(0, this.replay.index + 1);
      this.strokePlaces(t, shown, COLOURS.replay, 2.5);
    }
  }

  strokePlaces(t, places, colour, width) {
    if (places.length < 2) return;
    const ctx = this.ctx;
    const points = isTrackWorld(this.scene.world) ? alongTrack(this.scene, places) : places;
    ctx.beginPath();
    points.forEach((place, i) => {
      const [sx, sy] = toScreen(t, placePoint(this.scene, place));
      if (i === 0) ctx.moveTo(sx, sy);
      else ctx.lineTo(sx, sy);
    });
    ctx.strokeStyle = colour;
    ctx.lineWidth = width;
    ctx.stroke();
  }

  /** Show-and-tell marks: green rings for good places, red for bad, the size of the robot. */
  drawMarks(t) {
    const ctx = this.ctx;
    for (const mark of this.marks) {
      if (!mark.place || mark.place.length < 2) continue;
      const [sx, sy] = toScreen(t, placePoint(this.scene, mark.place));
      const colour = mark.reward >= 0 ? COLOURS.good : COLOURS.bad;
      ctx.beginPath();
      ctx.arc(sx, sy, this.bodyRadiusPx(t) + 3, 0, 2 * Math.PI);
      ctx.strokeStyle = colour;
      ctx.lineWidth = 2.5;
      ctx.stroke();
      ctx.fillStyle = colour;
      ctx.font = "bold 12px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.textBaseline = "middle";
      ctx.fillText(mark.reward >= 0 ? "+" : "\u2212", sx, sy);
    }
  }

  /** What the robot sees: laser hits, fitted walls and centre line, detected obstacles. */
  drawSight(t, sight) {
    const ctx = this.ctx;
    ctx.fillStyle = COLOURS.laser;
    for (const point of sight.points || []) {
      const [sx, sy] = toScreen(t, point);
      ctx.fillRect(sx - 1.5, sy - 1.5, 3, 3);
    }
    for (const wall of sight.walls || []) strokeSegment(ctx, t, wall, COLOURS.seenWall, 2.5);
    if (sight.centre) strokeSegment(ctx, t, sight.centre, COLOURS.seenCentre, 2, [6, 4]);
    const radius = this.scene.circles?.[0]?.[2] ?? 0.1;
    for (const centre of sight.obstacles || []) {
      const [sx, sy] = toScreen(t, centre);
      ctx.beginPath();
      ctx.arc(sx, sy, Math.max(3, radius * t.scale), 0, 2 * Math.PI);
      ctx.strokeStyle = COLOURS.seenObstacle;
      ctx.lineWidth = 2;
      ctx.stroke();
    }
  }

  drawBodies(t) {
    if (this.pending && this.drag?.kind !== "robot") {
      this.drawBody(t, this.pending, COLOURS.ghost, { ghost: true });
    }
    if (this.replay) {
      const place = this.replay.places[Math.min(this.replay.index, this.replay.places.length - 1)];
      this.drawBody(t, place, COLOURS.replay, {});
    }
    const place = this.shownPlace();
    if (place) this.drawBody(t, place, COLOURS.robot, { ghost: this.drag?.kind === "robot" });
  }

  /** A disc of robot_radius with a heading line (robots), or a disc on the track (cars). */
  drawBody(t, place, colour, { ghost }) {
    const ctx = this.ctx;
    const [sx, sy] = toScreen(t, placePoint(this.scene, place));
    const r = this.bodyRadiusPx(t);
    ctx.save();
    ctx.globalAlpha = ghost ? 0.45 : 1;
    ctx.beginPath();
    ctx.arc(sx, sy, r, 0, 2 * Math.PI);
    ctx.fillStyle = colour;
    ctx.fill();
    ctx.strokeStyle = COLOURS.robotEdge;
    ctx.lineWidth = 1.5;
    if (ghost) ctx.setLineDash([4, 3]);
    ctx.stroke();
    if (!isTrackWorld(this.scene.world) && place.length >= 3) {
      // Screen y points down, so the heading's sine is negated.
      ctx.setLineDash([]);
      ctx.beginPath();
      ctx.moveTo(sx, sy);
      ctx.lineTo(sx + Math.cos(place[2]) * r * 1.4, sy - Math.sin(place[2]) * r * 1.4);
      ctx.strokeStyle = "#ffffff";
      ctx.lineWidth = 2.5;
      ctx.stroke();
    }
    ctx.restore();
  }

  /** The place in numbers, and a hint when dragging is possible. */
  drawCaption(height) {
    const ctx = this.ctx;
    const place = this.shownPlace();
    ctx.fillStyle = COLOURS.text;
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = "left";
    ctx.textBaseline = "bottom";
    if (place) ctx.fillText(describePlace(this.scene.world, place), 8, height - 6);
    if (this.editable) {
      // At the top: in a narrow view it would run into the place text at the bottom.
      ctx.textBaseline = "top";
      const what = isTrackWorld(this.scene.world)
        ? "the car"
        : "the robot (wheel: turn) or obstacles";
      ctx.fillText(`paused: drag ${what}`, 8, 6);
    }
  }
}

/** "x 0.52 v -0.013" for a state, "x 1.20 y 0.40 θ 90°" for a pose. */
export function describePlace(world, place) {
  if (isTrackWorld(world)) {
    return `x ${place[0].toFixed(3)}   v ${(place[1] ?? 0).toFixed(3)}`;
  }
  const degrees = ((place[2] ?? 0) * 180) / Math.PI;
  const [x, y] = [place[0].toFixed(2), place[1].toFixed(2)];
  return `x ${x} m   y ${y} m   \u03b8 ${degrees.toFixed(0)}\u00b0`;
}

/**
 * A car's places with extra samples between far-apart ones, so that a sparse trail (training
 * sends about ten frames a second) follows the hill instead of cutting straight across it.
 */
export function alongTrack(scene, places) {
  const [xmin, xmax] = scene.bounds;
  const stepX = (xmax - xmin) / 200;
  const out = [places[0]];
  for (let i = 1; i < places.length; i += 1) {
    const x0 = places[i - 1][0];
    const x1 = places[i][0];
    const extra = Math.min(200, Math.floor(Math.abs(x1 - x0) / stepX));
    for (let k = 1; k <= extra; k += 1) out.push([x0 + ((x1 - x0) * k) / (extra + 1), 0]);
    out.push(places[i]);
  }
  return out;
}

export const wrapAngle = (a) => Math.atan2(Math.sin(a), Math.cos(a));

function strokeSegment(ctx, t, [a, b], colour, width, dash = []) {
  ctx.save();
  ctx.setLineDash(dash);
  ctx.beginPath();
  ctx.moveTo(...toScreen(t, a));
  ctx.lineTo(...toScreen(t, b));
  ctx.strokeStyle = colour;
  ctx.lineWidth = width;
  ctx.lineCap = "round";
  ctx.stroke();
  ctx.restore();
}

function drawCentredText(ctx, text, width, height) {
  ctx.fillStyle = COLOURS.text;
  ctx.font = "14px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  ctx.fillText(text, width / 2, height / 2);
}
