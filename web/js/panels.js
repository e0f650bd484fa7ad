// panels.js: writing the side panels from the studio's state: the create form's choices, the
// controls that depend on the open session's world, the phase and training controls, the
// marks and the evaluation table. Reading input and calling the server is in controls.js.

import * as api from "./api.js";
import { byId, el, fmt, setOptions, setText } from "./dom.js";
import { describePlace } from "./render2d.js";

/** World options a session can be created with: the Parameters fields worlds may list. */
const WORLD_OPTION_FIELDS = new Set(["n_obstacles", "corridor_length", "corridor_width"]);

// ---- the create form ----------------------------------------------------------------------
export function setupSessionPanels(app) {
  const { worlds, learners } = app.catalogue;
  setOptions(
    byId("world-select"),
    worlds.map((w) => [w.id, w.title]),
  );
  setOptions(
    byId("learner-select"),
    learners.map((l) => [l.id, l.title]),
  );
  if (learners.some((l) => l.id === "hedger")) byId("learner-select").value = "hedger";
  renderWorldOptions(app);
}

/** The chosen world's description and its creation options (n_obstacles, corridor size). */
export function renderWorldOptions(app) {
  const world = app.catalogue.worlds.find((w) => w.id === byId("world-select").value);
  byId("world-description").textContent = world ? `${world.action}. Stick: ${world.stick}` : "";
  const options = (world?.parameters ?? []).filter((p) => WORLD_OPTION_FIELDS.has(p.name));
  byId("world-options").replaceChildren(...options.map(worldOptionInput));
}

function worldOptionInput(info) {
  const id = `world-param-${info.name.replace(/_/g, "-")}`;
  const input =
    info.kind === "bool"
      ? el("input", { id, name: info.name, type: "checkbox", checked: Boolean(info.default) })
      : el("input", {
          id,
          name: info.name,
          type: "number",
          value: info.default,
          min: info.minimum,
          max: info.maximum,
          step: info.kind === "int" ? 1 : "any",
        });
  return el(
    "label",
    { class: "number", title: info.description },
    el("span", {}, info.name.replace(/_/g, " ")),
    input,
  );
}

/** The create form's world options as Parameters fields. */
export function readWorldOptions() {
  const out = {};
  for (const input of byId("world-options").querySelectorAll("input")) {
    if (input.type === "checkbox") out[input.name] = input.checked;
    else if (input.value !== "") out[input.name] = Number(input.value);
  }
  return out;
}

// ---- controls that depend on the open session's world -------------------------------------
export function setupWorldControls(app) {
  const world = app.world;
  const session = app.session;
  setOptions(byId("driver-select"), [
    ["human", "human (you)"],
    ...(world?.drivers ?? []).map((d) => [d, d]),
  ]);
  showDriver(session);
  setupValueDims(world);
  const kind = session.world;
  byId("world-goal").hidden = kind !== "obstacles";
  byId("world-corridor").hidden = kind !== "corridor";
  byId("world-none").hidden = kind === "obstacles" || kind === "corridor";
  byId("corridor-length").value = session.parameters.corridor_length ?? "";
  byId("corridor-width").value = session.parameters.corridor_width ?? "";
  byId("stick-hint").textContent = world ? `Stick: ${world.stick}` : "";
  const log = byId("download-log");
  log.href = api.logUrl(session.id);
  log.setAttribute("download", `jaql-session-${session.id}.zip`);
  log.removeAttribute("aria-disabled");
}

function setupValueDims(world) {
  const names = world?.observation ?? ["0", "1"];
  const items = names.map((name, i) => [String(i), name]);
  setOptions(byId("value-dim-x"), items);
  setOptions(byId("value-dim-y"), items);
  const [dx, dy] = world?.value_dims ?? [0, 1];
  byId("value-dim-x").value = String(dx);
  byId("value-dim-y").value = String(dy);
}

// ---- phase, running and training ----------------------------------------------------------
export function renderSessionControls(app) {
  const session = app.session;
  const open = Boolean(session);
  document.body.classList.toggle("has-session", open);
  for (const id of SESSION_BUTTONS) byId(id).disabled = !open;
  if (open) renderOpenSession(app, session);
  else {
    setText(byId("session-title"), "");
    renderJob(null);
  }
  for (const button of app.busy) button.disabled = true;
}

/** Phase two's driver is "learner", which is no choice in the select: keep the last one. */
function showDriver(session) {
  const select = byId("driver-select");
  const known = [...select.options].some((o) => o.value === session.driver);
  if (known && document.activeElement !== select) select.value = session.driver;
}

function renderOpenSession(app, session) {
  setText(
    byId("session-title"),
    `${session.name} \u00b7 ${session.world} \u00b7 ${session.learner}`,
  );
  byId("phase1").setAttribute("aria-pressed", String(session.phase === 1));
  byId("phase2").setAttribute("aria-pressed", String(session.phase === 2));
  showDriver(session);
  renderPendingPlace(app);
  renderJob(app.job);
  // While a training job runs the server refuses to start, reset or change phase.
  const training = app.job?.state === "running";
  byId("start").disabled = session.running || training;
  byId("pause").disabled = !session.running;
  for (const id of ["reset", "phase1", "phase2"]) byId(id).disabled = training;
  document.body.classList.toggle("running", session.running);
  byId("session-picker").value = session.id;
}

/** Buttons that need an open session (the rest of the page works without one). */
const SESSION_BUTTONS = [
  "phase1",
  "phase2",
  "start",
  "pause",
  "reset",
  "train",
  "mark-good",
  "mark-bad",
  "reward-now",
  "evaluate",
  "params-apply",
  "goal-here",
  "world-apply",
];

function renderPendingPlace(app) {
  const place = app.pendingPlace;
  const text = place
    ? `Dragged to ${describePlace(app.session.world, place)}: marks go there, Reset starts there.`
    : "Pause, then drag the robot on the 2-D view to mark or start somewhere else.";
  setText(byId("pending-place"), text);
  byId("clear-place").hidden = !place;
  setText(byId("reset"), place ? "Reset here" : "Reset episode");
}

function renderJob(job) {
  const running = job?.state === "running";
  const progress = byId("train-progress");
  byId("train").disabled = running;
  byId("train-cancel").disabled = !running;
  progress.max = Math.max(1, job?.runs ?? 1);
  progress.value = job?.done ?? 0;
  const text = job ? `${job.done} / ${job.runs} runs \u00b7 ${job.state}` : "";
  setText(byId("train-text"), text);
}

// ---- marks and evaluations ------------------------------------------------------------------
export function renderMarks(app) {
  const marks = app.session?.marks ?? [];
  const world = app.session?.world;
  const rows = marks.map((mark) =>
    el(
      "li",
      { class: mark.reward >= 0 ? "good" : "bad", dataset: { mark: String(mark.id) } },
      el("span", { class: "reward" }, `${mark.reward >= 0 ? "+" : ""}${fmt(mark.reward, 2)}`),
      el("span", { class: "where" }, describePlace(world, mark.place)),
      el(
        "button",
        { type: "button", class: "small remove", onclick: () => removeMark(app, mark.id) },
        "Remove",
      ),
    ),
  );
  byId("marks-list").replaceChildren(...rows);
}

function removeMark(app, markId) {
  app.run(async () => {
    const id = app.requireSession();
    await api.deleteMark(id, markId);
    await app.refreshSession();
    app.requestValue();
  });
}

export function renderEvaluations(app) {
  const rows = app.evaluations.map((e) =>
    el(
      "tr",
      {},
      el("td", {}, e.episode),
      el("td", {}, fmt(e.success, 1)),
      el("td", {}, fmt(e.mean_steps, 1)),
      el("td", {}, fmt(e.mean_reward, 3)),
      el("td", {}, fmt(e.non_default, 1)),
      el("td", {}, e.starts),
    ),
  );
  byId("evaluations").tBodies[0].replaceChildren(...rows);
}
