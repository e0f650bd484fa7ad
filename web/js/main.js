// main.js: the studio page. It opens one session at a time, keeps its websocket, and routes
// what arrives (scene, state, event, error) to the 2-D view, the status bar and the plots.
// The buttons and forms are wired in controls.js; this module owns the state they act on.

import * as api from "./api.js";
import { bindControls, renderSessions } from "./controls.js";
import { byId, Messages } from "./dom.js";
import {
  EpisodeHistory,
  EpisodesList,
  curvePanels,
  finishedEpisodes,
  returnsPanels,
  traceSummary,
} from "./episodes.js";
import { Teleop, attachIframeKeys, connectSources } from "./joystick.js";
import { ParamsForm } from "./params.js";
import { drawPanels, drawQPlot, drawValueMap } from "./plots.js";
import { View2D } from "./render2d.js";
import { SessionSocket } from "./socket.js";
import { StatusBar, frameTexts, sessionTexts } from "./status.js";
import {
  renderEvaluations,
  renderMarks,
  renderSessionControls,
  setupSessionPanels,
  setupWorldControls,
} from "./panels.js";

const VALUE_REFRESH_MS = 1000; // the value map is fetched at most this often
const JOB_POLL_MS = 500;
const TRACES_ON_OPEN = 10; // recent episodes fetched when a session is opened (list and trails)

class Studio {
  constructor() {
    this.messages = new Messages(byId("messages"));
    this.catalogue = { worlds: [], learners: [] };
    this.status = new StatusBar();
    this.view = new View2D(byId("canvas-2d"), {
      onPlace: (place) => this.setPendingPlace(place),
      onMoveObstacle: (index, centre) => this.moveObstacle(index, centre),
    });
    this.teleop = new Teleop((message) => this.socket?.send(message) ?? false, {
      onCommand: (command) => this.showCommand(command),
    });
    this.sources = connectSources(this.teleop, byId("stick"));
    attachIframeKeys(this.sources.keyboard, byId("viser-frame"));
    this.params = new ParamsForm(byId("params-form"), (changes) => this.applyParameters(changes));
    this.params.build(); // the inputs (and #speed) exist before any session is open
    this.episodesList = new EpisodesList(byId("episodes-list"), {
      onReplay: (n) => this.run(() => this.replay(n)),
      onDiscard: (n) => this.run(() => this.discard(n)),
    });
    this.drawQueue = new Set();
    this.busy = new Set(); // buttons whose request is out: they stay disabled until it ends
    this.resetSessionState();
    this.teleop.setEnabled(false);
  }

  /** Everything that belongs to the open session, cleared when another is opened. */
  resetSessionState() {
    this.session = null;
    this.world = null;
    this.scene = null;
    this.socket = null;
    this.lastFrame = null;
    this.framesReceived = 0;
    this.history = new EpisodeHistory();
    this.evaluations = [];
    this.pendingPlace = null;
    this.job = null;
    clearInterval(this.jobTimer);
    this.jobTimer = null;
    this.valueGrid = null;
    this.lastQ = null;
    clearTimeout(this.valueState?.timer);
    this.valueState = { inflight: false, again: false, last: 0, timer: null, error: "" };
  }

  // ---- running actions --------------------------------------------------------------------
  /** Run an action, showing any error in the message area; the button is off while it runs. */
  async run(action, button = null) {
    if (button) {
      this.busy.add(button);
      button.disabled = true;
    }
    try {
      return await action();
    } catch (error) {
      this.messages.error(error);
      return undefined;
    } finally {
      if (button) {
        this.busy.delete(button);
        button.disabled = false;
      }
      renderSessionControls(this); // puts back the state-dependent disabling
    }
  }

  requireSession() {
    if (!this.session) throw new Error("Create or open a session first.");
    return this.session.id;
  }

  // ---- start-up ---------------------------------------------------------------------------
  async boot() {
    bindControls(this);
    const [worlds, learners] = await Promise.all([api.worlds(), api.learners()]);
    this.catalogue = { worlds, learners };
    setupSessionPanels(this);
    await this.refreshSessions();
    const wanted = new URLSearchParams(location.hash.slice(1)).get("session");
    if (wanted) await this.openSession(wanted);
  }

  async refreshSessions() {
    renderSessions(this, await api.listSessions());
  }

  // ---- opening and closing a session ------------------------------------------------------
  async openSession(id) {
    const session = await api.getSession(id);
    this.closeSession();
    this.world = this.catalogue.worlds.find((w) => w.id === session.world) ?? null;
    const learner = this.catalogue.learners.find((l) => l.id === session.learner);
    this.params.build(learner?.parameters ?? []);
    this.params.fill(session.parameters, { force: true });
    this.session = session;
    setupWorldControls(this);
    this.applySession(session);
    document.body.dataset.session = session.id;
    history.replaceState(null, "", `#session=${encodeURIComponent(session.id)}`);
    this.socket = new SessionSocket(session.id, {
      onMessage: (message) => this.receive(message),
      onBadMessage: (error) => this.messages.error(error),
      onConnected: (connected) => this.setConnected(connected),
      onFatal: (reason) => this.messages.error(`Live updates stopped: ${reason}.`),
    });
    this.teleop.setEnabled(true);
    this.status.show(sessionTexts(session));
    this.run(() => this.refreshSessions()); // the list marks the open session
    await Promise.all([this.loadRecentEpisodes(session), this.refreshEvaluations()]);
    this.requestValue();
    if (session.job?.state === "running") this.trackJob(session.job);
  }

  closeSession() {
    this.socket?.close();
    this.teleop.setEnabled(false);
    this.resetSessionState();
    this.view.reset();
    this.status.clear();
    delete document.body.dataset.session;
    this.setConnected(false);
    this.scheduleAll();
  }

  setConnected(connected) {
    // After a lost connection the session may have moved on (or the server restarted).
    if (connected && this.socket?.reconnected) this.run(() => this.refreshSession());
    document.body.dataset.connected = String(connected);
    const pill = byId("connection");
    pill.textContent = connected ? "connected" : this.session ? "reconnecting\u2026" : "no session";
    pill.classList.toggle("ok", connected);
  }

  /** A Session from any REST answer: the page's controls follow it. */
  applySession(session) {
    this.session = session;
    this.params.fill(session.parameters);
    this.view.setMarks(session.marks);
    this.view.setEditable(!session.running);
    if (session.running && this.pendingPlace) this.setPendingPlace(null);
    renderSessionControls(this);
    renderMarks(this);
    this.renderEpisodes();
  }

  async refreshSession() {
    if (!this.session) return;
    const id = this.session.id;
    const session = await api.getSession(id);
    if (this.session?.id === id) this.applySession(session);
  }

  // ---- websocket messages -----------------------------------------------------------------
  receive(message) {
    if (message.type === "state") this.onState(message);
    else if (message.type === "scene") this.onScene(message);
    else if (message.type === "event") this.onEvent(message);
    else if (message.type === "error") this.messages.show(`Server: ${message.detail}`, "error");
  }

  onScene(scene) {
    this.scene = scene;
    this.view.setScene(scene);
  }

  onState(frame) {
    this.lastFrame = frame;
    this.framesReceived += 1;
    // Training sends frames without Q (too costly at full speed): keep showing the last one.
    if (frame.q) this.lastQ = frame.q;
    this.history.countFrame(frame);
    this.view.setFrame(frame);
    this.status.show(frameTexts(frame, this.session?.driver, this.socket?.rtt));
    this.followFrame(frame);
    this.schedule("q");
    // With more than two observation dimensions the map is a slice through the current
    // observation, so it goes stale as the robot moves; with two it changes only by learning.
    if (frame.running && frame.observation.length > 2) this.requestValue();
    else this.schedule("value");
  }

  /** Keep the Session's copy of what frames report, so the controls match what runs. */
  followFrame(frame) {
    const s = this.session;
    if (!s) return;
    const changed = s.running !== frame.running || s.phase !== frame.phase;
    Object.assign(s, {
      running: frame.running,
      phase: frame.phase,
      episode: frame.episode,
      step: frame.step,
    });
    s.counters = frame.counters;
    if (!changed) return;
    this.view.setEditable(!frame.running);
    if (frame.running && this.pendingPlace) this.setPendingPlace(null);
    renderSessionControls(this);
  }

  onEvent({ kind, data }) {
    const handlers = {
      episode: () => this.onEpisode(data),
      backup: () => this.requestValue(),
      rebuilt: () => this.run(() => this.refreshSession()).then(() => this.requestValue()),
      phase: () => this.run(() => Promise.all([this.refreshSession(), this.refreshSessions()])),
      parameters: () => this.run(() => this.refreshSession()),
      takeover: () => this.onTakeover(),
      mark: () => this.run(() => this.refreshSession()).then(() => this.requestValue()),
      evaluation: () => this.addEvaluation(data),
      job: () => this.trackJob({ ...(this.job ?? { kind: "train" }), ...data }),
    };
    handlers[kind]?.(); // unknown kinds are ignored: a newer server may add some
  }

  onEpisode(data) {
    this.history.add(data);
    this.renderEpisodes();
    this.schedule("returns");
    this.requestValue();
  }

  onTakeover() {
    this.messages.info("You took over: the learner watches while you drive.");
    this.run(() => this.refreshSession());
  }

  // ---- drawing ----------------------------------------------------------------------------
  /** Redraw a plot on the next animation frame; several requests in one frame draw once. */
  schedule(name) {
    if (this.drawQueue.size === 0) requestAnimationFrame(() => this.drawQueued());
    this.drawQueue.add(name);
  }

  scheduleAll() {
    for (const name of ["q", "value", "returns", "curve", "episodes"]) this.schedule(name);
  }

  drawQueued() {
    const queue = [...this.drawQueue];
    this.drawQueue.clear();
    const draw = {
      q: () =>
        drawQPlot(byId("q-plot"), this.lastQ, { actionLabel: actionName(this.world) }),
      value: () =>
        drawValueMap(byId("value-plot"), this.valueGrid, { state: this.lastFrame?.observation }),
      returns: () =>
        drawPanels(byId("returns-plot"), returnsPanels(this.history.list(), this.evaluations)),
      episodes: () =>
        this.episodesList.render(this.history.list(), this.session?.discarded ?? []),
      curve: () =>
        drawPanels(byId("curve-plot"), curvePanels(this.evaluations), {
          empty: "press Evaluate to start the curve",
        }),
    };
    for (const name of queue) draw[name]();
  }

  /** The episodes list is redrawn at most once per animation frame (training is fast). */
  renderEpisodes() {
    this.schedule("episodes");
  }

  showCommand({ x, y }) {
    byId("command-text").textContent = `x ${x.toFixed(2)}  y ${y.toFixed(2)}`;
    byId("stick").classList.toggle("driving", x !== 0 || y !== 0);
    byId("gamepad-name").textContent = this.sources?.gamepad.name
      ? `gamepad: ${this.sources.gamepad.name}`
      : "";
  }

  // ---- the value map ----------------------------------------------------------------------
  /** Fetch the value map, at most once per VALUE_REFRESH_MS; a request in between is kept. */
  requestValue() {
    const state = this.valueState;
    if (!this.session) return;
    if (state.inflight) {
      state.again = true;
      return;
    }
    const wait = state.last + VALUE_REFRESH_MS - performance.now();
    if (wait > 0) {
      state.timer ??= setTimeout(() => {
        state.timer = null;
        this.requestValue();
      }, wait);
      return;
    }
    this.fetchValue(state);
  }

  async fetchValue(state) {
    const id = this.session.id;
    state.inflight = true;
    state.last = performance.now();
    try {
      const grid = await api.value(
        id,
        this.valueDims(),
        Number(byId("value-resolution").value) || 32,
      );
      if (this.session?.id !== id) return;
      this.valueGrid = grid;
      state.error = "";
      this.schedule("value");
    } catch (error) {
      // A map that cannot be made (no points yet) would repeat its error every second.
      if (error.message !== state.error) this.messages.error(error);
      state.error = error.message;
    } finally {
      state.inflight = false;
      if (state.again) {
        state.again = false;
        this.requestValue();
      }
    }
  }

  valueDims() {
    const x = Number(byId("value-dim-x").value);
    const y = Number(byId("value-dim-y").value);
    return Number.isInteger(x) && Number.isInteger(y) && x !== y ? [x, y] : null;
  }

  // ---- the dragged place and obstacles ----------------------------------------------------
  setPendingPlace(place) {
    this.pendingPlace = place;
    this.view.setPending(place);
    renderSessionControls(this);
  }

  moveObstacle(index, centre) {
    this.run(async () => {
      const id = this.requireSession();
      const obstacles = (this.scene?.circles ?? []).map(([x, y]) => [x, y]);
      obstacles[index] = centre;
      this.applySession(await api.editWorld(id, { obstacles }));
    });
  }

  // ---- parameters -------------------------------------------------------------------------
  applyParameters(changes) {
    this.run(async () => {
      const id = this.requireSession();
      if (Object.keys(changes).length === 0) {
        this.messages.info("No parameter was changed.");
        return;
      }
      const session = await api.setParameters(id, changes);
      this.params.accepted(session.parameters);
      this.applySession(session);
      this.messages.info(`Applied: ${Object.keys(changes).join(", ")}.`);
    }, byId("params-apply"));
  }

  // ---- training jobs ----------------------------------------------------------------------
  trackJob(job) {
    if (this.job && job.id && this.job.id !== job.id && this.job.state === "running") return;
    const wasRunning = this.job?.state === "running";
    this.job = job;
    renderSessionControls(this);
    if (job.state === "running") {
      this.jobTimer ??= setInterval(() => this.run(() => this.pollJob()), JOB_POLL_MS);
      return;
    }
    clearInterval(this.jobTimer);
    this.jobTimer = null;
    if (wasRunning) this.jobEnded(job);
  }

  async pollJob() {
    if (!this.job || !this.session) return;
    const id = this.session.id;
    const job = await api.getJob(id, this.job.id);
    if (this.session?.id === id) this.trackJob(job);
  }

  jobEnded(job) {
    const text =
      { finished: "finished", cancelled: "cancelled", failed: "failed" }[job.state] ?? job.state;
    const detail = job.error ? `: ${job.error}` : "";
    this.messages.show(
      `Training ${text} after ${job.done} of ${job.runs} runs${detail}`,
      job.state === "failed" ? "error" : "info",
    );
    this.run(() => Promise.all([this.refreshSession(), this.refreshSessions()]));
    this.requestValue();
  }

  // ---- evaluations ------------------------------------------------------------------------
  async refreshEvaluations() {
    if (!this.session) return;
    this.evaluations = await api.listEvaluations(this.session.id);
    this.showEvaluations();
  }

  addEvaluation(evaluation) {
    const same = (e) => e.episode === evaluation.episode && e.steps === evaluation.steps;
    if (!this.evaluations.some(same)) this.evaluations.push(evaluation);
    this.showEvaluations();
  }

  showEvaluations() {
    renderEvaluations(this);
    this.schedule("curve");
    this.schedule("returns");
  }

  // ---- episodes ---------------------------------------------------------------------------
  /** On opening, fetch the last few episodes: rows for the list and trails for the view. */
  async loadRecentEpisodes(session) {
    const numbers = finishedEpisodes(session).slice(-TRACES_ON_OPEN);
    const traces = await Promise.allSettled(numbers.map((n) => api.episode(session.id, n)));
    if (this.session?.id !== session.id) return;
    const found = traces.filter((t) => t.status === "fulfilled").map((t) => t.value);
    for (const trace of found) this.history.add(traceSummary(trace));
    this.view.setTrails(found.map((trace) => trace.places));
    this.renderEpisodes();
    this.schedule("returns");
  }

  async replay(n) {
    const id = this.requireSession();
    const trace = await api.episode(id, n);
    const period = this.world?.period ?? 0.05;
    this.view.playReplay(trace.places, period, this.session.parameters.speed ?? 1);
    this.messages.info(`Replaying episode ${n}: ${trace.actions.length} steps.`);
  }

  async discard(n) {
    const id = this.requireSession();
    this.applySession(await api.discardEpisode(id, n));
    this.messages.info(`Episode ${n} discarded: the learner was rebuilt without it.`);
    this.requestValue();
  }
}

/** The action's name for an axis: "force, -1 (left) to +1 (right)" -> "force". */
const actionName = (world) => (world?.action ?? "action").split(",")[0];

/** What automated tests read: live values, not copies. The app itself is not enumerable. */
function exposeForTests(app) {
  const studio = {
    get session() {
      return app.session;
    },
    get lastFrame() {
      return app.lastFrame;
    },
    get framesReceived() {
      return app.framesReceived;
    },
    get commandsSent() {
      return app.teleop.sent;
    },
    get command() {
      return app.teleop.command;
    },
  };
  Object.defineProperty(studio, "app", { value: app, enumerable: false });
  window.studio = studio;
}

const app = new Studio();
exposeForTests(app);
document.body.dataset.connected = "false";
app.boot().catch((error) => app.messages.error(error));
