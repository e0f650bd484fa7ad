// params.js: the parameters form. It is filled from Session.parameters (every field resolved)
// and Apply sends only what the person changed: learner settings rebuild the learner from the
// log, so resending unchanged values would cost a rebuild for nothing.

import { el } from "./dom.js";

/**
 * The editable fields, with the ranges of server/schemas.py's Parameters (open bounds such as
 * alpha > 0 are left to the server). LearnerInfo's ParameterInfo, when it lists a field,
 * supplies the description and may narrow the range.
 */
export const FIELDS = [
  { name: "alpha", label: "alpha (learning rate)", kind: "float", min: 0, max: 1 },
  { name: "gamma", label: "gamma (discount)", kind: "float", min: 0, max: 0.9999 },
  { name: "epsilon", label: "epsilon (explore)", kind: "float", min: 0, max: 1 },
  { name: "sigma", label: "sigma (action noise)", kind: "float", min: 0, max: 10 },
  { name: "explore_hold", label: "exploration hold [steps]", kind: "int", min: 1, max: 100 },
  { name: "k", label: "k (neighbours)", kind: "int", min: 2, max: 200 },
  { name: "bandwidth", label: "bandwidth", kind: "float", min: 0, max: 10 },
  { name: "speed", label: "speed factor", kind: "float", min: 0.05, max: 16, id: "speed" },
  { name: "deadman", label: "deadman [s]", kind: "float", min: 0.05, max: 10 },
  { name: "use_hull", label: "hull", kind: "bool" },
  { name: "use_lwa", label: "LWA when unsure", kind: "bool" },
  { name: "smoothing", label: "region smoothing", kind: "bool" },
  { name: "auto_bandwidth", label: "auto bandwidth", kind: "bool" },
  { name: "prefer_confident", label: "confident values first", kind: "bool" },
  { name: "lwa_ranks_unknown", label: "LWA ranks unknown actions", kind: "bool" },
  { name: "reverse_cache", label: "reverse cache", kind: "bool" },
  { name: "trace_decay", label: "lambda (cache returns)", kind: "float", min: 0, max: 1 },
  { name: "fallback", label: "supplied-policy fallback", kind: "bool" },
  { name: "human_rewards_only", label: "human rewards only", kind: "bool" },
];

/** Settings that apply at once; the rest rebuild the learner (the Apply hint says so). */
const IMMEDIATE = new Set(["speed", "deadman", "epsilon", "sigma", "explore_hold"]);

export const fieldId = (field) => field.id ?? `param-${field.name.replace(/_/g, "-")}`;

/** Read an input as the field's kind; undefined when empty or not a number. */
export function readField(field, input) {
  if (field.kind === "bool") return input.checked;
  if (input.value.trim() === "") return undefined;
  const number = Number(input.value);
  if (!Number.isFinite(number)) return undefined;
  return field.kind === "int" ? Math.round(number) : number;
}

/** The fields whose form value differs from the session's; {} when nothing changed. */
export function changedValues(current, read) {
  const out = {};
  for (const [name, value] of Object.entries(read)) {
    if (value !== undefined && value !== current[name]) out[name] = value;
  }
  return out;
}

export class ParamsForm {
  /**
   * @param {HTMLFormElement} form  holds a #params-fields box and the #params-apply button
   * @param {function(object)} onApply  called with the changed fields
   */
  constructor(form, onApply) {
    this.form = form;
    this.box = form.querySelector("#params-fields");
    this.current = {};
    this.inputs = new Map();
    this.dirty = new Set(); // fields edited since the last fill: an update must not undo them
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      this.apply(onApply);
    });
  }

  /** Build the inputs; info: LearnerInfo.parameters, for descriptions and ranges. */
  build(info = []) {
    const byName = new Map(info.map((p) => [p.name, p]));
    this.inputs.clear();
    this.dirty.clear();
    const rows = FIELDS.map((field) => this.row(field, byName.get(field.name)));
    this.box.replaceChildren(...rows);
  }

  row(field, info) {
    const input = el("input", {
      id: fieldId(field),
      name: field.name,
      type: field.kind === "bool" ? "checkbox" : "number",
      min: field.kind === "bool" ? null : (info?.minimum ?? field.min),
      max: field.kind === "bool" ? null : (info?.maximum ?? field.max),
      // "any": a step of 0.01 would make 0.995 invalid, and the base would be the minimum.
      step: field.kind === "int" ? 1 : field.kind === "float" ? "any" : null,
      title: info?.description ?? null,
    });
    input.addEventListener("input", () => {
      this.dirty.add(field.name);
      input.closest("label").classList.add("changed");
    });
    this.inputs.set(field.name, { field, input });
    const note = IMMEDIATE.has(field.name)
      ? null
      : el(
          "span",
          { class: "rebuild", title: "changing it rebuilds the learner from the log" },
          "\u21bb",
        );
    const title = info?.description ?? null;
    if (field.kind === "bool")
      return el("label", { class: "switch", title }, input, field.label, note);
    return el("label", { class: "number", title }, el("span", {}, field.label, note), input);
  }

  /** Show the session's values; fields the person is editing keep their text unless forced. */
  fill(parameters, { force = false } = {}) {
    this.current = { ...parameters };
    for (const [name, { field, input }] of this.inputs) {
      if (!force && this.dirty.has(name)) continue;
      const value = parameters[name];
      if (field.kind === "bool") input.checked = Boolean(value);
      else input.value = value === null || value === undefined ? "" : String(value);
      input.closest("label").classList.remove("changed");
    }
    if (force) this.dirty.clear();
  }

  read() {
    const out = {};
    for (const [name, { field, input }] of this.inputs) out[name] = readField(field, input);
    return out;
  }

  apply(onApply) {
    const invalid = [...this.inputs.values()].find(({ input }) => !input.checkValidity());
    if (invalid) {
      invalid.input.reportValidity();
      return;
    }
    const changes = changedValues(this.current, this.read());
    onApply(changes);
  }

  /** After a successful Apply the server's answer is the truth: drop the edit marks. */
  accepted(parameters) {
    this.fill(parameters, { force: true });
  }
}
