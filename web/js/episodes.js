// episodes.js: the episodes seen in this page (from "episode" events and fetched traces), the
// list with replay and discard buttons, and the series the returns and learning-curve plots
// draw. Pure functions are exported so they can be checked with node.

import { el, fmt } from "./dom.js";

const ROWS_SHOWN = 100; // a 1000-run training job must not build 1000 rows

/** Whether the greedy action's value was confident: the sample nearest the greedy action. */
export function greedyConfident(q) {
  if (!q || !q.actions?.length) return null;
  let best = 0;
  for (let i = 1; i < q.actions.length; i += 1) {
    if (Math.abs(q.actions[i] - q.greedy) < Math.abs(q.actions[best] - q.greedy)) best = i;
  }
  return Boolean(q.confident[best]);
}

/** Steps and return of an EpisodeTrace (places holds the start too, so steps = actions). */
export function traceSummary(trace) {
  const total = trace.rewards.reduce((sum, r) => sum + r, 0);
  return { episode: trace.episode, steps: trace.actions.length, return: total, success: null };
}

/**
 * The finished episodes' numbers, assuming consecutive numbering: counters.episodes of them
 * end just below the current episode's number, whether numbering starts at 0 or 1.
 */
export function finishedEpisodes(session) {
  const last = session.episode - 1;
  const first = Math.max(0, session.episode - session.counters.episodes);
  const out = [];
  for (let n = first; n <= last; n += 1) out.push(n);
  return out;
}

export class EpisodeHistory {
  constructor() {
    this.records = new Map(); // episode number -> {episode, steps, return, success, sure, seen}
    this.live = { episode: null, sure: 0, seen: 0 }; // confident greedy values in frames seen
  }

  /** An "episode" event's data, or a trace summary; the confident share seen is kept. */
  add(data) {
    const old = this.records.get(data.episode) ?? {};
    const record = { sure: 0, seen: 0, ...old, ...pick(data) };
    if (this.live.episode === data.episode) {
      record.sure = this.live.sure;
      record.seen = this.live.seen;
    }
    this.records.set(data.episode, record);
    return record;
  }

  /** Count each state frame's greedy confidence towards its episode's share. */
  countFrame(frame) {
    if (frame.episode !== this.live.episode)
      this.live = { episode: frame.episode, sure: 0, seen: 0 };
    const sure = greedyConfident(frame.q);
    if (sure === null) return;
    this.live.seen += 1;
    if (sure) this.live.sure += 1;
  }

  /** Oldest first. */
  list() {
    return [...this.records.values()].sort((a, b) => a.episode - b.episode);
  }
}

function pick(data) {
  return {
    episode: data.episode,
    steps: data.steps,
    return: data.return,
    success: data.success ?? null,
    reason: data.reason ?? null, // why it ended: goal, reset, time limit... (server's words)
  };
}

/** Panels for the returns plot: return per episode, and confident shares in percent. */
export function returnsPanels(records, evaluations) {
  const seen = records.filter((r) => r.seen > 0).map((r) => [r.episode, (100 * r.sure) / r.seen]);
  return [
    {
      label: "episode return",
      series: [
        { name: "return", colour: "#2563eb", points: records.map((r) => [r.episode, r.return]) },
      ],
    },
    {
      label: "confident %",
      yDomain: [0, 100],
      series: [
        { name: "steps watched", colour: "#9ca3af", points: seen },
        {
          name: "evaluations",
          colour: "#16a34a",
          dots: true,
          points: evaluations.map((e) => [e.episode, e.non_default]),
        },
      ],
    },
  ];
}

/** Panels for the learning curve (Smart 2002, figures 7.1-7.5): success, steps, reward. */
export function curvePanels(evaluations) {
  const series = (name, colour, key) => ({
    name,
    colour,
    dots: true,
    points: evaluations.map((e) => [e.episode, e[key] ?? NaN]),
  });
  return [
    { label: "success %", yDomain: [0, 100], series: [series("success", "#16a34a", "success")] },
    { label: "mean steps", series: [series("steps", "#2563eb", "mean_steps")] },
    { label: "mean reward", series: [series("reward", "#d97706", "mean_reward")] },
  ];
}

/** The #episodes-list: newest first, each with replay and discard. */
export class EpisodesList {
  /** @param {HTMLElement} list  @param {{onReplay(n), onDiscard(n)}} actions */
  constructor(list, actions) {
    this.list = list;
    this.actions = actions;
  }

  render(records, discarded = []) {
    const gone = new Set(discarded);
    const rows = records
      .slice(-ROWS_SHOWN)
      .reverse()
      .map((r) => this.row(r, gone.has(r.episode)));
    this.list.replaceChildren(...rows);
  }

  row(record, isDiscarded) {
    const outcome = isDiscarded
      ? "discarded"
      : record.success === true
        ? "goal"
        : (record.reason ?? "");
    return el(
      "li",
      { class: isDiscarded ? "discarded" : null, dataset: { episode: String(record.episode) } },
      el("span", { class: "n" }, `#${record.episode}`),
      el(
        "span",
        { class: "steps" },
        record.steps === undefined ? "\u2014" : `${record.steps} steps`,
      ),
      el("span", { class: "ret", title: "episode return" }, fmt(record.return, 2)),
      el("span", { class: record.success === true ? "outcome goal" : "outcome" }, outcome),
      el(
        "button",
        {
          type: "button",
          class: "small replay",
          onclick: () => this.actions.onReplay(record.episode),
        },
        "Replay",
      ),
      el(
        "button",
        {
          type: "button",
          class: "small discard",
          disabled: isDiscarded,
          onclick: () => this.actions.onDiscard(record.episode),
        },
        "Discard",
      ),
    );
  }
}
