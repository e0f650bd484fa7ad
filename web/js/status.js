// status.js: the always-visible status bar. It is written from each StateFrame (at most once
// per animation frame, since frames can outpace the screen) and from the Session in between.

import { byId, fmt, setText } from "./dom.js";

const FIELDS = [
  "phase",
  "actor",
  "episode",
  "step",
  "reward",
  "return",
  "points",
  "rate",
  "latency",
  "deadman",
  "overruns",
];

/**
 * Control latency: the command's trip to the server (half the ping round trip), its wait for
 * the step (command_age), the step and frame (latency), and the frame's trip back.
 * @returns {number|null} [ms], null before any command
 */
export function controlLatency(frame, rttMs = null) {
  // With the stick released there is no command in flight: only the step itself counts.
  if (frame.command_seq < 0 || frame.deadman) return frame.running ? frame.latency : null;
  return (rttMs ?? 0) + (frame.command_age ?? 0) + frame.latency;
}

/** The texts the status bar shows for a frame; pure, so it can be checked with node. */
export function frameTexts(frame, driver = "", rttMs = null) {
  const latency = controlLatency(frame, rttMs);
  const phase = frame.phase === 1 ? `1 \u00b7 ${driver || "demonstration"}` : "2 \u00b7 learner";
  return {
    phase: `${phase}${frame.running ? "" : " (paused)"}`,
    actor: frame.actor,
    episode: String(frame.episode),
    step: String(frame.step),
    reward: fmt(frame.reward, 3),
    return: fmt(frame.episode_return, 2),
    points: String(frame.counters.points),
    rate: `${fmt(frame.rate, 1)} Hz`,
    latency: latency === null ? "\u2014" : `${fmt(latency, 0)} ms`,
    latencyDetail:
      `round trip ${fmt(rttMs, 0)} ms + command waited ${fmt(frame.command_age, 0)} ms ` +
      `+ step to frame ${fmt(frame.latency, 0)} ms`,
    deadman: frame.deadman ? "stopped" : "live",
    overruns: String(frame.counters.overruns),
  };
}

/** The texts before any frame has arrived: what the Session knows. */
export function sessionTexts(session) {
  const phase = session.phase === 1 ? `1 \u00b7 ${session.driver}` : "2 \u00b7 learner";
  return {
    phase: `${phase}${session.running ? "" : " (paused)"}`,
    actor: "\u2014",
    episode: String(session.episode),
    step: String(session.step),
    reward: "\u2014",
    return: "\u2014",
    points: String(session.counters.points),
    rate: "\u2014",
    latency: "\u2014",
    deadman: "stopped",
    overruns: String(session.counters.overruns),
  };
}

export class StatusBar {
  constructor() {
    this.cells = Object.fromEntries(FIELDS.map((name) => [name, byId(`status-${name}`)]));
    this.pending = null;
  }

  /** Queue texts; the DOM is written once per animation frame with the newest. */
  show(texts) {
    const first = this.pending === null;
    this.pending = texts;
    if (first) requestAnimationFrame(() => this.flush());
  }

  flush() {
    const texts = this.pending;
    this.pending = null;
    for (const [name, cell] of Object.entries(this.cells)) setText(cell, texts[name] ?? "\u2014");
    // The deadman cell is coloured: green while a person's command is live.
    this.cells.deadman.classList.toggle("live", texts.deadman === "live");
    this.cells.actor.dataset.actor = texts.actor;
    this.cells.latency.title = texts.latencyDetail ?? "";
  }

  clear() {
    this.show(Object.fromEntries(FIELDS.map((name) => [name, "\u2014"])));
  }
}
