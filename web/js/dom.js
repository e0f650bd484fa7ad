// dom.js: tiny DOM helpers and the page's non-blocking message area. No framework: the page
// is small, and plain elements keep the ids that automated tests rely on stable.

/** The element with this id; throws so a renamed id is caught at start-up, not on first use. */
export function byId(id) {
  const element = document.getElementById(id);
  if (!element) throw new Error(`the page has no element #${id}`);
  return element;
}

/**
 * Create an element: el("button", {class: "small", onclick: f}, "Remove").
 * Keys starting with "on" become listeners, "dataset" is merged, others are attributes.
 */
export function el(tag, attributes = {}, ...children) {
  const element = document.createElement(tag);
  for (const [key, value] of Object.entries(attributes)) {
    if (value === undefined || value === null || value === false) continue;
    if (key.startsWith("on")) element.addEventListener(key.slice(2), value);
    else if (key === "dataset") Object.assign(element.dataset, value);
    else if (key === "text") element.textContent = value;
    else element.setAttribute(key, value === true ? "" : value);
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined) continue;
    element.append(child instanceof Node ? child : String(child));
  }
  return element;
}

/** Replace a select's options: items are [value, label] pairs; keeps the value if still there. */
export function setOptions(select, items) {
  const previous = select.value;
  select.replaceChildren(...items.map(([value, label]) => el("option", { value }, label)));
  if (items.some(([value]) => value === previous)) select.value = previous;
}

/** A number for the status bar: fixed digits, "—" for missing values. */
export function fmt(value, digits = 2) {
  if (value === null || value === undefined || !Number.isFinite(Number(value))) return "\u2014";
  return Number(value).toFixed(digits);
}

/** Set text only when it changed: status updates arrive at the control rate. */
export function setText(element, text) {
  if (element.textContent !== text) element.textContent = text;
}

const MESSAGE_LIMIT = 5;
const LINGER_MS = { info: 4000, error: 12000 };

/** Messages stacked in #messages: they fade by themselves and close on click; never alert(). */
export class Messages {
  constructor(container) {
    this.container = container;
    this.last = { text: "", at: 0 };
  }

  show(text, level = "info") {
    // The same error repeated within a second (a failing poll) is shown once.
    const now = Date.now();
    if (text === this.last.text && now - this.last.at < 1000) return;
    this.last = { text, at: now };
    const item = el(
      "div",
      { class: `message ${level}`, role: level === "error" ? "alert" : "status" },
      text,
    );
    item.addEventListener("click", () => item.remove());
    this.container.append(item);
    while (this.container.children.length > MESSAGE_LIMIT) this.container.firstChild.remove();
    setTimeout(() => item.remove(), LINGER_MS[level] ?? LINGER_MS.info);
  }

  info(text) {
    this.show(text, "info");
  }

  error(error) {
    this.show(error instanceof Error ? error.message : String(error), "error");
  }
}
