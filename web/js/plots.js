// plots.js: the studio's canvas plots, no libraries: Q over the action range at the current
// state (Smart 2002, figure 7.21), the value map with its greedy actions, and stacked line
// panels for returns, the confident share and the learning curve. All sizes are CSS pixels;
// the backing store is scaled by devicePixelRatio so text and lines stay sharp.

const FONT = "11px system-ui, sans-serif";
const INK = "#374151";
const FAINT = "#9ca3af";
const GRID = "#eceff3";
const CONFIDENT = "#2563eb";
const UNSURE = "#b0b7c0";
const GREEDY = "#dc2626";
const UNKNOWN_CELL = [200, 204, 209];

/** Perceptually ordered colour stops (viridis, sampled), from low to high. */
const COLOUR_STOPS = [
  [68, 1, 84],
  [59, 82, 139],
  [33, 145, 140],
  [94, 201, 98],
  [253, 231, 37],
];

// ---- small pure helpers (exported so they can be checked with node) -------------------------

/** [min, max] of the finite values, widened when flat so a scale never divides by zero. */
export function extent(values, fallback = [0, 1]) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (Number.isFinite(v)) {
      lo = Math.min(lo, v);
      hi = Math.max(hi, v);
    }
  }
  if (lo === Infinity) return fallback;
  if (hi - lo < 1e-12) {
    const pad = Math.max(Math.abs(lo) * 0.1, 0.5);
    return [lo - pad, hi + pad];
  }
  return [lo, hi];
}

/** About `count` round tick values covering [lo, hi] (steps of 1, 2 or 5 times a power of 10). */
export function niceTicks(lo, hi, count = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / Math.max(1, count);
  const power = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw) ?? 10 * power;
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) {
    ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  return ticks;
}

/** Compact tick text: 0.001, 12.5, 1.2e4. */
export function formatTick(v) {
  if (v === 0) return "0";
  const a = Math.abs(v);
  if (a >= 1e4 || a < 1e-3) return v.toExponential(1);
  return String(Number(v.toPrecision(3)));
}

/** A linear map from [d0, d1] to [r0, r1]. */
export function linear(d0, d1, r0, r1) {
  const k = (r1 - r0) / (d1 - d0 || 1);
  return (v) => r0 + (v - d0) * k;
}

/** Colour for t in [0, 1] as [r, g, b], interpolated between the stops. */
export function colourAt(t) {
  const u = Math.max(0, Math.min(1, Number.isFinite(t) ? t : 0)) * (COLOUR_STOPS.length - 1);
  const i = Math.min(Math.floor(u), COLOUR_STOPS.length - 2);
  const f = u - i;
  return COLOUR_STOPS[i].map((c, j) => Math.round(c + (COLOUR_STOPS[i + 1][j] - c) * f));
}

// ---- canvas plumbing --------------------------------------------------------------------

/** Match the backing store to the CSS size times devicePixelRatio; returns the CSS size. */
export function setupCanvas(canvas) {
  const { width, height } = canvas.getBoundingClientRect();
  const ratio = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(width * ratio));
  const h = Math.max(1, Math.round(height * ratio));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
  }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  ctx.clearRect(0, 0, width, height);
  ctx.font = FONT;
  return { ctx, width, height };
}

function message(ctx, width, height, text) {
  ctx.fillStyle = FAINT;
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  ctx.fillText(text, width / 2, height / 2);
}

/** Axes with ticks and grid lines. rect: {left, top, right, bottom} in CSS pixels. */
function drawAxes(ctx, rect, xDomain, yDomain, labels = {}) {
  const sx = linear(xDomain[0], xDomain[1], rect.left, rect.right);
  const sy = linear(yDomain[0], yDomain[1], rect.bottom, rect.top);
  ctx.lineWidth = 1;
  ctx.fillStyle = INK;
  ctx.strokeStyle = GRID;
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  for (const v of niceTicks(xDomain[0], xDomain[1], labels.xTicks ?? 5)) {
    const x = Math.round(sx(v)) + 0.5;
    line(ctx, x, rect.top, x, rect.bottom);
    if (!labels.hideXText) ctx.fillText(formatTick(v), x, rect.bottom + 3);
  }
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  for (const v of niceTicks(yDomain[0], yDomain[1], labels.yTicks ?? 4)) {
    const y = Math.round(sy(v)) + 0.5;
    line(ctx, rect.left, y, rect.right, y);
    ctx.fillText(formatTick(v), rect.left - 4, y);
  }
  ctx.strokeStyle = FAINT;
  ctx.strokeRect(rect.left + 0.5, rect.top + 0.5, rect.right - rect.left, rect.bottom - rect.top);
  axisLabels(ctx, rect, labels);
  return { sx, sy };
}

function axisLabels(ctx, rect, labels) {
  ctx.fillStyle = INK;
  if (labels.x) {
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillText(labels.x, (rect.left + rect.right) / 2, rect.bottom + 30);
  }
  if (labels.y) {
    ctx.save();
    ctx.translate(11, (rect.top + rect.bottom) / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText(labels.y, 0, 0);
    ctx.restore();
  }
}

function line(ctx, x0, y0, x1, y1) {
  ctx.beginPath();
  ctx.moveTo(x0, y0);
  ctx.lineTo(x1, y1);
  ctx.stroke();
}

// ---- (1) Q over the action range --------------------------------------------------------

/**
 * Q(s, a) over the sampled actions at the current state: blue where confident, grey where
 * not; the greedy action as a red vertical line.
 * @param {HTMLCanvasElement} canvas
 * @param {import("./protocol.js").QCurve|null} q
 * @param {{actionLabel?: string}} [options]
 */
export function drawQPlot(canvas, q, options = {}) {
  const { ctx, width, height } = setupCanvas(canvas);
  if (!q || !q.actions?.length) {
    message(ctx, width, height, "no Q values yet");
    return;
  }
  const rect = { left: 46, top: 10, right: width - 10, bottom: height - 34 };
  const xDomain = extent([...q.actions, q.greedy]);
  const yDomain = extent([...q.values, q.greedy_value]);
  const labels = { x: options.actionLabel ?? "action", y: "Q" };
  const { sx, sy } = drawAxes(ctx, rect, xDomain, yDomain, labels);
  ctx.lineWidth = 2;
  for (let i = 1; i < q.actions.length; i += 1) {
    // A segment is trusted only when both of its ends are.
    ctx.strokeStyle = q.confident[i - 1] && q.confident[i] ? CONFIDENT : UNSURE;
    line(ctx, sx(q.actions[i - 1]), sy(q.values[i - 1]), sx(q.actions[i]), sy(q.values[i]));
  }
  q.actions.forEach((a, i) => {
    ctx.fillStyle = q.confident[i] ? CONFIDENT : UNSURE;
    ctx.fillRect(sx(a) - 2, sy(q.values[i]) - 2, 4, 4);
  });
  ctx.strokeStyle = GREEDY;
  ctx.lineWidth = 1.5;
  line(ctx, sx(q.greedy), rect.top, sx(q.greedy), rect.bottom);
  ctx.fillStyle = GREEDY;
  ctx.textAlign = sx(q.greedy) > (rect.left + rect.right) / 2 ? "right" : "left";
  ctx.textBaseline = "top";
  const pad = ctx.textAlign === "right" ? -4 : 4;
  ctx.fillText(`greedy ${formatTick(q.greedy)}`, sx(q.greedy) + pad, rect.top + 2);
}

// ---- (2) value map ----------------------------------------------------------------------

/**
 * max_a Q over two observation dimensions: colour for value, grey where not confident,
 * arrows for the greedy action's sign and size, a ring at the current state.
 * @param {HTMLCanvasElement} canvas
 * @param {object|null} grid  a ValueGrid
 * @param {{state?: number[]}} [options]  state: the current observation (overrides grid.state)
 */
export function drawValueMap(canvas, grid, options = {}) {
  const { ctx, width, height } = setupCanvas(canvas);
  if (!grid || !grid.x?.length || !grid.y?.length) {
    message(ctx, width, height, "no value map yet");
    return;
  }
  const rect = { left: 48, top: 8, right: width - 56, bottom: height - 34 };
  const xDomain = cellDomain(grid.x);
  const yDomain = cellDomain(grid.y);
  const range = extent(knownValues(grid));
  paintCells(ctx, rect, grid, range);
  const labels = { x: grid.names?.[0] ?? "x", y: grid.names?.[1] ?? "y" };
  const { sx, sy } = drawAxesOver(ctx, rect, xDomain, yDomain, labels);
  drawGreedyArrows(ctx, grid, sx, sy, rect);
  drawStateRing(ctx, grid, options.state ?? grid.state, sx, sy, rect);
  drawColourBar(ctx, { left: rect.right + 10, top: rect.top, bottom: rect.bottom }, range);
}

/** Grid values are cell centres: the plotted range reaches half a cell beyond each end. */
export function cellDomain(values) {
  if (values.length < 2) return extent(values);
  const half = (values[values.length - 1] - values[0]) / (values.length - 1) / 2;
  return [values[0] - half, values[values.length - 1] + half];
}

function knownValues(grid) {
  const out = [];
  grid.value.forEach((row, j) => row.forEach((v, i) => grid.known[j][i] && out.push(v)));
  // With nothing confident yet, colour by all values rather than by none.
  return out.length ? out : grid.value.flat();
}

/** One pixel per cell in an offscreen image, scaled up without smoothing: sharp and cheap. */
function paintCells(ctx, rect, grid, range) {
  const nx = grid.x.length;
  const ny = grid.y.length;
  const image = new ImageData(nx, ny);
  const scale = linear(range[0], range[1], 0, 1);
  for (let j = 0; j < ny; j += 1) {
    for (let i = 0; i < nx; i += 1) {
      const rgb = grid.known[j][i] ? colourAt(scale(grid.value[j][i])) : UNKNOWN_CELL;
      const offset = ((ny - 1 - j) * nx + i) * 4; // row 0 of the image is the top: the largest y
      image.data.set([...rgb, 255], offset);
    }
  }
  const off = document.createElement("canvas");
  off.width = nx;
  off.height = ny;
  off.getContext("2d").putImageData(image, 0, 0);
  ctx.save();
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(off, rect.left, rect.top, rect.right - rect.left, rect.bottom - rect.top);
  ctx.restore();
}

/** Axes drawn over the cells: ticks and frame only (grid lines would hide the colours). */
function drawAxesOver(ctx, rect, xDomain, yDomain, labels) {
  const sx = linear(xDomain[0], xDomain[1], rect.left, rect.right);
  const sy = linear(yDomain[0], yDomain[1], rect.bottom, rect.top);
  ctx.fillStyle = INK;
  ctx.strokeStyle = INK;
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  for (const v of niceTicks(xDomain[0], xDomain[1], 4)) {
    line(ctx, sx(v), rect.bottom, sx(v), rect.bottom + 3);
    ctx.fillText(formatTick(v), sx(v), rect.bottom + 4);
  }
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  for (const v of niceTicks(yDomain[0], yDomain[1], 4)) {
    line(ctx, rect.left - 3, sy(v), rect.left, sy(v));
    ctx.fillText(formatTick(v), rect.left - 5, sy(v));
  }
  ctx.strokeStyle = FAINT;
  ctx.strokeRect(rect.left + 0.5, rect.top + 0.5, rect.right - rect.left, rect.bottom - rect.top);
  axisLabels(ctx, rect, labels);
  return { sx, sy };
}

/** Horizontal arrows: which way and how hard the greedy action pushes, on a sparse lattice. */
function drawGreedyArrows(ctx, grid, sx, sy, rect) {
  const greedy = grid.greedy.flat().filter(Number.isFinite);
  const biggest = Math.max(1e-12, ...greedy.map(Math.abs));
  const cellW = (rect.right - rect.left) / grid.x.length;
  const cellH = (rect.bottom - rect.top) / grid.y.length;
  const every = Math.max(1, Math.ceil(16 / Math.min(cellW, cellH))); // arrows >= 16 px apart
  const reach = (every * Math.min(cellW, cellH)) / 2 - 1;
  ctx.lineWidth = 1.2;
  for (let j = Math.floor(every / 2); j < grid.y.length; j += every) {
    for (let i = Math.floor(every / 2); i < grid.x.length; i += every) {
      const g = grid.greedy[j][i];
      if (!Number.isFinite(g)) continue;
      // Arrows where the value is unsure are faint: that greedy action is hardly a policy.
      ctx.strokeStyle = grid.known[j][i] ? "rgba(255,255,255,0.9)" : "rgba(55,65,81,0.3)";
      arrow(ctx, sx(grid.x[i]), sy(grid.y[j]), (g / biggest) * reach);
    }
  }
}

function arrow(ctx, x, y, dx) {
  if (Math.abs(dx) < 1) {
    ctx.strokeRect(x - 0.5, y - 0.5, 1, 1); // about no push: a dot
    return;
  }
  const head = Math.min(4, Math.abs(dx) * 0.6) * Math.sign(dx);
  ctx.beginPath();
  ctx.moveTo(x - dx, y);
  ctx.lineTo(x + dx, y);
  ctx.moveTo(x + dx - head, y - Math.abs(head) * 0.8);
  ctx.lineTo(x + dx, y);
  ctx.lineTo(x + dx - head, y + Math.abs(head) * 0.8);
  ctx.stroke();
}

function drawStateRing(ctx, grid, state, sx, sy, rect) {
  if (!state || grid.dims === undefined) return;
  const [dx, dy] = grid.dims;
  const x = sx(state[dx]);
  const y = sy(state[dy]);
  if (!(x >= rect.left && x <= rect.right && y >= rect.top && y <= rect.bottom)) return;
  ctx.lineWidth = 2;
  ctx.strokeStyle = "#ffffff";
  ctx.beginPath();
  ctx.arc(x, y, 6, 0, 2 * Math.PI);
  ctx.stroke();
  ctx.lineWidth = 1;
  ctx.strokeStyle = GREEDY;
  ctx.beginPath();
  ctx.arc(x, y, 6, 0, 2 * Math.PI);
  ctx.stroke();
}

function drawColourBar(ctx, bar, range) {
  const steps = 48;
  const h = (bar.bottom - bar.top) / steps;
  for (let k = 0; k < steps; k += 1) {
    const [r, g, b] = colourAt(1 - k / (steps - 1));
    ctx.fillStyle = `rgb(${r},${g},${b})`;
    ctx.fillRect(bar.left, bar.top + k * h, 10, h + 0.5);
  }
  ctx.fillStyle = INK;
  ctx.textAlign = "left";
  ctx.textBaseline = "top";
  ctx.fillText(formatTick(range[1]), bar.left + 13, bar.top);
  ctx.textBaseline = "bottom";
  ctx.fillText(formatTick(range[0]), bar.left + 13, bar.bottom);
  ctx.fillStyle = `rgb(${UNKNOWN_CELL.join(",")})`;
  ctx.fillRect(bar.left, bar.bottom + 8, 10, 10);
  ctx.fillStyle = INK;
  ctx.textBaseline = "middle";
  ctx.fillText("unsure", bar.left - 2, bar.bottom + 26);
}

// ---- (3, 4) stacked line panels ---------------------------------------------------------

/**
 * Panels stacked vertically sharing one x axis (episodes), each with its own y axis.
 * @param {HTMLCanvasElement} canvas
 * @param {Array<{label: string, yDomain?: number[], series: Array<{name: string,
 *   colour: string, points: number[][], dots?: boolean}>}>} panels  points are [x, y]
 * @param {{xLabel?: string, empty?: string}} [options]
 */
export function drawPanels(canvas, panels, options = {}) {
  const { ctx, width, height } = setupCanvas(canvas);
  const xs = panels.flatMap((p) => p.series.flatMap((s) => s.points.map((pt) => pt[0])));
  if (!xs.length) {
    message(ctx, width, height, options.empty ?? "nothing to plot yet");
    return;
  }
  const xDomain = extent(xs);
  const top = 6;
  const bottom = height - 32;
  const gap = 14;
  const panelH = (bottom - top - gap * (panels.length - 1)) / panels.length;
  panels.forEach((panel, k) => {
    const rect = { left: 48, right: width - 10, top: top + k * (panelH + gap) };
    rect.bottom = rect.top + panelH;
    const last = k === panels.length - 1;
    drawPanel(ctx, rect, xDomain, panel, last ? (options.xLabel ?? "episode") : null);
  });
}

function drawPanel(ctx, rect, xDomain, panel, xLabel) {
  const ys = panel.series.flatMap((s) => s.points.map((pt) => pt[1]));
  const yDomain = panel.yDomain ?? extent(ys);
  // Only the bottom panel labels the shared x axis; the others' tick text would collide.
  const labels = {
    x: xLabel ?? "",
    xTicks: 5,
    yTicks: rect.bottom - rect.top > 70 ? 4 : 2,
    hideXText: !xLabel,
  };
  const { sx, sy } = drawAxes(ctx, rect, xDomain, yDomain, labels);
  ctx.save();
  ctx.beginPath();
  ctx.rect(rect.left, rect.top, rect.right - rect.left, rect.bottom - rect.top);
  ctx.clip();
  for (const series of panel.series) strokeSeries(ctx, series, sx, sy);
  ctx.restore();
  legend(ctx, rect, panel);
}

function strokeSeries(ctx, series, sx, sy) {
  const points = series.points.filter((p) => Number.isFinite(p[1]));
  ctx.strokeStyle = series.colour;
  ctx.fillStyle = series.colour;
  ctx.lineWidth = 1.5;
  ctx.beginPath();
  points.forEach(([x, y], i) => (i === 0 ? ctx.moveTo(sx(x), sy(y)) : ctx.lineTo(sx(x), sy(y))));
  ctx.stroke();
  if (series.dots || points.length < 40) {
    for (const [x, y] of points) ctx.fillRect(sx(x) - 2, sy(y) - 2, 4, 4);
  }
}

function legend(ctx, rect, panel) {
  let x = rect.left + 6;
  ctx.textAlign = "left";
  ctx.textBaseline = "top";
  ctx.fillStyle = INK;
  ctx.fillText(panel.label, x, rect.top + 3);
  x += ctx.measureText(panel.label).width + 10;
  for (const series of panel.series) {
    if (panel.series.length < 2) break; // one series: the panel's label says it all
    ctx.fillStyle = series.colour;
    ctx.fillRect(x, rect.top + 6, 10, 3);
    ctx.fillText(series.name, x + 13, rect.top + 3);
    x += ctx.measureText(series.name).width + 24;
  }
}
