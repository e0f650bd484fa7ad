// controls.js: what each button and form does. Every handler goes through app.run, which shows
// errors in the message area and disables the button while its request is out, so a double
// click cannot start two training jobs.

import * as api from "./api.js";
import { byId, el, setOptions } from "./dom.js";
import { readWorldOptions, renderWorldOptions } from "./panels.js";

const DELETE_CONFIRM_MS = 3000;

/** Attach every control's handler. */
export function bindControls(app) {
  bindSessions(app);
  bindPhase(app);
  bindTraining(app);
  bindShowAndTell(app);
  bindWorld(app);
  bindLog(app);
  bindViews();
  for (const id of ["value-dim-x", "value-dim-y", "value-resolution"]) {
    byId(id).addEventListener("change", () => app.requestValue());
  }
}

const click = (id, handler) => byId(id).addEventListener("click", handler);

/** A number input's value, or an Error naming the field. */
function numberFrom(id, label) {
  const input = byId(id);
  const value = Number(input.value);
  if (input.value.trim() === "" || !Number.isFinite(value) || !input.checkValidity()) {
    throw new Error(
      `${label}: enter a number` +
        `${input.min ? ` from ${input.min}` : ""}${input.max ? ` to ${input.max}` : ""}.`,
    );
  }
  return value;
}

// ---- sessions -------------------------------------------------------------------------------
function bindSessions(app) {
  byId("world-select").addEventListener("change", () => renderWorldOptions(app));
  byId("create-form").addEventListener("submit", (event) => {
    event.preventDefault();
    app.run(() => createSession(app), byId("create-session"));
  });
  byId("session-picker").addEventListener("change", (event) => {
    const id = event.target.value;
    if (id && id !== app.session?.id) app.run(() => app.openSession(id));
  });
}

async function createSession(app) {
  const create = { world: byId("world-select").value, learner: byId("learner-select").value };
  const name = byId("session-name").value.trim();
  if (name) create.name = name;
  const options = readWorldOptions();
  if (Object.keys(options).length) create.parameters = options;
  const session = await api.createSession(create);
  byId("session-name").value = "";
  await app.refreshSessions();
  await app.openSession(session.id);
  app.messages.info(`Session "${session.name}" created.`);
}

/** The session list (left column) and the header's picker. */
export function renderSessions(app, sessions) {
  const picker = byId("session-picker");
  setOptions(picker, [
    ["", sessions.length ? "choose a session\u2026" : "no sessions yet"],
    ...sessions.map((s) => [s.id, s.name]),
  ]);
  picker.value = app.session?.id ?? "";
  byId("session-list").replaceChildren(...sessions.map((s) => sessionRow(app, s)));
}

function sessionRow(app, summary) {
  const current = summary.id === app.session?.id;
  const parts = [summary.world, summary.learner, `phase ${summary.phase}`];
  const info = `${parts.join(" \u00b7 ")} \u00b7 ${summary.episodes} episodes`;
  return el(
    "li",
    { class: current ? "current" : null, dataset: { id: summary.id } },
    el(
      "span",
      { class: "name" },
      summary.name,
      summary.running ? el("span", { class: "dot", title: "running" }) : null,
    ),
    el("span", { class: "info" }, info),
    el(
      "span",
      { class: "actions" },
      el(
        "button",
        {
          type: "button",
          class: "small open",
          onclick: (e) => app.run(() => app.openSession(summary.id), e.currentTarget),
        },
        current ? "Reload" : "Open",
      ),
      el(
        "button",
        {
          type: "button",
          class: "small danger delete",
          onclick: (e) => deleteClicked(app, summary, e.currentTarget),
        },
        "Delete",
      ),
    ),
  );
}

/** Deleting needs a second click within 3 s: no confirm() dialog, and no accidents. */
function deleteClicked(app, summary, button) {
  if (!button.classList.contains("confirm")) {
    button.classList.add("confirm");
    button.textContent = "Really delete?";
    setTimeout(() => {
      button.classList.remove("confirm");
      button.textContent = "Delete";
    }, DELETE_CONFIRM_MS);
    return;
  }
  app.run(async () => {
    await api.deleteSession(summary.id);
    if (app.session?.id === summary.id) {
      app.closeSession();
      history.replaceState(null, "", location.pathname + location.search);
    }
    await app.refreshSessions();
    app.messages.info(`Session "${summary.name}" deleted.`);
  }, button);
}

// ---- phase and running ----------------------------------------------------------------------
function bindPhase(app) {
  const phase = (number, driver) => async () => {
    const id = app.requireSession();
    app.applySession(await api.setPhase(id, number, driver));
  };
  click("phase1", (e) => app.run(phase(1, byId("driver-select").value), e.currentTarget));
  click("phase2", (e) => app.run(phase(2), e.currentTarget));
  byId("driver-select").addEventListener("change", () => {
    // Changing the driver during phase one takes effect at once; otherwise it waits for Phase 1.
    if (app.session?.phase === 1) app.run(phase(1, byId("driver-select").value));
  });
  click("start", (e) =>
    app.run(async () => {
      const id = app.requireSession();
      app.applySession(await api.start(id, byId("learning").checked));
    }, e.currentTarget),
  );
  click("pause", (e) =>
    app.run(async () => app.applySession(await api.stop(app.requireSession())), e.currentTarget),
  );
  click("reset", (e) =>
    app.run(async () => {
      const id = app.requireSession();
      const session = await api.reset(id, app.pendingPlace);
      app.setPendingPlace(null);
      app.applySession(session);
    }, e.currentTarget),
  );
}

// ---- training and evaluation ----------------------------------------------------------------
function bindTraining(app) {
  click("train", (e) =>
    app.run(async () => {
      const id = app.requireSession();
      const runs = numberFrom("train-runs", "Runs");
      app.trackJob(await api.train(id, Math.round(runs)));
    }, e.currentTarget),
  );
  click("train-cancel", (e) =>
    app.run(async () => {
      const id = app.requireSession();
      if (!app.job) return;
      app.trackJob(await api.cancelJob(id, app.job.id));
    }, e.currentTarget),
  );
  click("evaluate", (e) =>
    app.run(async () => {
      const id = app.requireSession();
      const button = byId("evaluate");
      button.textContent = "Evaluating\u2026";
      try {
        app.addEvaluation(await api.evaluate(id));
      } finally {
        button.textContent = "Evaluate";
      }
    }, e.currentTarget),
  );
}

// ---- show-and-tell and rewards --------------------------------------------------------------
function bindShowAndTell(app) {
  const mark = (sign) => async () => {
    const id = app.requireSession();
    const size = Math.abs(numberFrom("mark-reward", "Mark reward"));
    const created = await api.addMark(id, sign * size, app.pendingPlace);
    await app.refreshSession();
    app.requestValue();
    app.messages.info(`Marked ${sign > 0 ? "good" : "bad"} (${created.reward}).`);
  };
  click("mark-good", (e) => app.run(mark(1), e.currentTarget));
  click("mark-bad", (e) => app.run(mark(-1), e.currentTarget));
  click("clear-place", () => app.setPendingPlace(null));
  click("reward-now", (e) =>
    app.run(async () => {
      const id = app.requireSession();
      const value = numberFrom("reward-value", "Reward");
      app.applySession(await api.reward(id, value, byId("reward-end").checked));
      app.messages.info(`Reward ${value} given.`);
    }, e.currentTarget),
  );
}

// ---- world editing --------------------------------------------------------------------------
function bindWorld(app) {
  click("goal-here", (e) =>
    app.run(
      async () => app.applySession(await api.editWorld(app.requireSession(), { goal_here: true })),
      e.currentTarget,
    ),
  );
  click("world-apply", (e) =>
    app.run(async () => {
      const id = app.requireSession();
      const edit = {
        corridor_length: numberFrom("corridor-length", "Corridor length"),
        corridor_width: numberFrom("corridor-width", "Corridor width"),
      };
      app.applySession(await api.editWorld(id, edit));
    }, e.currentTarget),
  );
}

// ---- the session log ------------------------------------------------------------------------
function bindLog(app) {
  byId("download-log").addEventListener("click", (event) => {
    if (!app.session) {
      event.preventDefault();
      app.messages.error("Open a session to download its log.");
    }
  });
  byId("import-form").addEventListener("submit", (event) => {
    event.preventDefault();
    app.run(async () => {
      const file = byId("import-file").files[0];
      if (!file) throw new Error("Choose a session log (.zip) to import.");
      const session = await api.importLog(file, byId("import-mode").value);
      byId("import-file").value = "";
      await app.refreshSessions();
      await app.openSession(session.id);
      app.messages.info(`Imported as session "${session.name}".`);
    }, byId("import"));
  });
}

// ---- 2-D / 3-D / both -----------------------------------------------------------------------
function bindViews() {
  const views = byId("views");
  const show = (mode) => {
    views.dataset.view = mode;
    for (const tab of document.querySelectorAll(".view-tab")) {
      tab.setAttribute("aria-pressed", String(tab.dataset.view === mode));
    }
  };
  for (const tab of document.querySelectorAll(".view-tab")) {
    tab.addEventListener("click", () => show(tab.dataset.view));
  }
  // Side by side only where both views get a useful width.
  show(window.innerWidth >= 1500 ? "both" : "2d");
}
