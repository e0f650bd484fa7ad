// joystick.js: keyboard, on-screen stick and gamepad combined into one command {x, y} in
// [-1, 1], and Teleop, which sends it at a fixed rate. Fixed-rate sending (not key repeat)
// with one explicit zero on release is the ROS teleop convention: the server's deadman then
// only has to notice silence, and a lost key-up can never leave the robot driving.

import { makeCommand } from "./protocol.js";

export const SEND_HZ = 20;
export const GAMEPAD_DEADZONE = 0.15;

/** Physical key (KeyboardEvent.code) -> the axis it pushes and which way. */
const KEY_AXES = {
  ArrowUp: ["y", 1],
  KeyW: ["y", 1],
  ArrowDown: ["y", -1],
  KeyS: ["y", -1],
  ArrowLeft: ["x", -1],
  KeyA: ["x", -1],
  ArrowRight: ["x", 1],
  KeyD: ["x", 1],
};

const ZERO = Object.freeze({ x: 0, y: 0 });

export const clampUnit = (v) => Math.max(-1, Math.min(1, Number.isFinite(v) ? v : 0));

/** Sum the sources' commands and clamp each axis, so two sources never exceed full scale. */
export function combine(commands) {
  let x = 0;
  let y = 0;
  for (const command of commands) {
    x += command.x;
    y += command.y;
  }
  return { x: clampUnit(x), y: clampUnit(y) };
}

export const isZero = (command) => command.x === 0 && command.y === 0;

/**
 * Axial deadzone with rescaling: below `zone` reads 0, above it the output rises from 0 to 1,
 * so a worn stick resting at 0.1 does not creep and small pushes still give small commands.
 */
export function applyDeadzone(value, zone = GAMEPAD_DEADZONE) {
  const magnitude = Math.abs(value);
  if (!Number.isFinite(value) || magnitude < zone) return 0;
  return (Math.sign(value) * Math.min(1, magnitude - zone)) / (1 - zone);
}

/** Inputs whose own keys include letters or arrows (a checkbox or a button has neither). */
const TYPED_INPUTS = new Set([
  "text",
  "number",
  "search",
  "email",
  "url",
  "password",
  "tel",
  "date",
  "time",
  "datetime-local",
  "month",
  "week",
  "range",
]);

/**
 * Typing in a field must not drive the robot (nor lose its arrow keys to us). A focused
 * select is not spared: after picking a driver, an arrow key must drive, not change driver.
 */
export function isTextEntry(target) {
  if (!target || !target.tagName) return false;
  const tag = target.tagName.toLowerCase();
  if (tag === "textarea" || target.isContentEditable) return true;
  return tag === "input" && TYPED_INPUTS.has((target.getAttribute("type") || "text").toLowerCase());
}

/** Held arrow and WASD keys, from the page and from same-origin iframes. */
export class KeyboardSource {
  constructor(onChange) {
    this.onChange = onChange;
    this.held = new Set();
    this.onKeyDown = (event) => this.handle(event, true);
    this.onKeyUp = (event) => this.handle(event, false);
  }

  /** Listen on a window (the page's or an iframe's), capturing, so focus never matters. */
  attach(win, { stopInside = false } = {}) {
    const down = (event) => {
      if (this.handle(event, true) && stopInside) event.stopPropagation();
    };
    const up = (event) => {
      if (this.handle(event, false) && stopInside) event.stopPropagation();
    };
    win.addEventListener("keydown", down, true);
    win.addEventListener("keyup", up, true);
    // Key-ups that happen while another window has focus are never delivered: forget all.
    win.addEventListener("blur", () => this.clear());
  }

  /** @returns {boolean} whether the event was a driving key and was consumed */
  handle(event, pressed) {
    if (!(event.code in KEY_AXES)) return false;
    if (pressed) {
      if (event.ctrlKey || event.metaKey || event.altKey || isTextEntry(event.target)) return false;
      this.held.add(event.code);
    } else if (!this.held.delete(event.code)) {
      return false;
    }
    event.preventDefault(); // arrows would scroll the page
    this.onChange();
    return true;
  }

  clear() {
    if (this.held.size === 0) return;
    this.held.clear();
    this.onChange();
  }

  get command() {
    const command = { x: 0, y: 0 };
    for (const code of this.held) {
      const [axis, sign] = KEY_AXES[code];
      command[axis] += sign;
    }
    return { x: clampUnit(command.x), y: clampUnit(command.y) };
  }
}

/** A circular pad with a knob, driven by pointer events (mouse, pen, touch). */
export class StickSource {
  /**
   * @param {HTMLElement} pad   the round pad; its first .knob child is moved
   * @param {function} onChange
   */
  constructor(pad, onChange) {
    this.pad = pad;
    this.knob = pad.querySelector(".knob");
    this.onChange = onChange;
    this.pointerId = null;
    this.value = { ...ZERO };
    pad.addEventListener("pointerdown", (event) => this.grab(event));
    pad.addEventListener("pointermove", (event) => this.move(event));
    for (const type of ["pointerup", "pointercancel", "lostpointercapture"]) {
      pad.addEventListener(type, (event) => {
        if (event.pointerId === this.pointerId) this.release();
      });
    }
  }

  grab(event) {
    if (this.pointerId !== null) return;
    this.pointerId = event.pointerId;
    this.pad.setPointerCapture(event.pointerId);
    this.pad.classList.add("held");
    event.preventDefault();
    this.move(event);
  }

  move(event) {
    if (event.pointerId !== this.pointerId) return;
    const box = this.pad.getBoundingClientRect();
    const radius = box.width / 2;
    let x = (event.clientX - (box.left + radius)) / radius;
    let y = -(event.clientY - (box.top + box.height / 2)) / radius; // screen y points down
    const length = Math.hypot(x, y);
    if (length > 1) {
      x /= length;
      y /= length;
    }
    this.set({ x, y });
  }

  release() {
    this.pointerId = null;
    this.pad.classList.remove("held");
    this.set({ ...ZERO });
  }

  set(value) {
    this.value = value;
    // The knob travels up to 35% of the pad's width from the centre (it stays inside the ring).
    const reach = this.pad.clientWidth * 0.35;
    if (this.knob) {
      this.knob.style.transform = `translate(${value.x * reach}px, ${-value.y * reach}px)`;
    }
    this.onChange();
  }

  clear() {
    if (this.pointerId !== null) this.release();
  }

  get command() {
    return this.value;
  }
}

/** The first connected gamepad's first axis pair, polled every animation frame. */
export class GamepadSource {
  constructor(onChange, nav = globalThis.navigator) {
    this.onChange = onChange;
    this.nav = nav;
    this.value = { ...ZERO };
    this.name = "";
    this.running = false;
  }

  start() {
    if (this.running || !this.nav?.getGamepads) return;
    this.running = true;
    const loop = () => {
      if (!this.running) return;
      this.poll();
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  stop() {
    this.running = false;
  }

  poll() {
    let pads;
    try {
      pads = this.nav.getGamepads() || [];
    } catch {
      this.stop(); // refused outside a secure context (plain http on a LAN address)
      return;
    }
    const pad = Array.from(pads).find((p) => p && p.connected);
    this.name = pad ? pad.id : "";
    const value =
      pad && pad.axes.length >= 2
        ? { x: applyDeadzone(pad.axes[0]), y: -applyDeadzone(pad.axes[1]) } // gamepad y points down
        : { ...ZERO };
    if (value.x !== this.value.x || value.y !== this.value.y) {
      this.value = value;
      this.onChange();
    }
  }

  clear() {
    // A stick still held when the tab comes back is read again on the next poll.
    if (isZero(this.value)) return;
    this.value = { ...ZERO };
    this.onChange();
  }

  get command() {
    return this.value;
  }
}

/**
 * Sends the combined command over a socket at SEND_HZ while it is non-zero, and exactly one
 * zero when it returns to zero.
 */
export class Teleop {
  /**
   * @param {function(object): boolean} send  sends one message; false when not connected
   * @param {object} [options]  {hz, onCommand(command)} onCommand sees every change (for the UI)
   */
  constructor(send, options = {}) {
    this.send = send;
    this.periodMs = 1000 / (options.hz ?? SEND_HZ);
    this.onCommand = options.onCommand ?? (() => {});
    this.sources = [];
    this.seq = 0;
    this.sent = 0;
    this.timer = null;
    this.command = { ...ZERO };
    this.enabled = true;
  }

  /** Register a source: any object with `command` ({x, y}) and `clear()`. */
  add(source) {
    this.sources.push(source);
    return source;
  }

  /** The sources call this when their value changes. */
  update() {
    const command = this.enabled ? combine(this.sources.map((s) => s.command)) : { ...ZERO };
    const wasActive = !isZero(this.command);
    this.command = command;
    this.onCommand(command);
    if (!isZero(command) && this.timer === null) {
      this.transmit(); // the first command goes at once; the timer keeps the rate after it
      this.timer = setInterval(() => this.transmit(), this.periodMs);
    } else if (isZero(command) && wasActive) {
      this.halt();
    }
  }

  transmit() {
    if (this.send(makeCommand(this.seq, this.command.x, this.command.y))) {
      this.seq += 1;
      this.sent += 1;
    }
  }

  /** Stop the timer and send the one explicit zero. */
  halt() {
    clearInterval(this.timer);
    this.timer = null;
    this.command = { ...ZERO };
    this.transmit();
  }

  /** Release every source (blur, hidden tab): what is not seen held must not keep driving. */
  releaseAll() {
    for (const source of this.sources) source.clear();
    this.update();
  }

  /** Stop sending without touching the sources (e.g. while no session is open). */
  setEnabled(enabled) {
    this.enabled = enabled;
    this.update();
  }
}

/**
 * Wire the three sources to a Teleop: the page's keys, the stick element, the gamepad, and the
 * blur/visibility releases.
 * @param {Teleop} teleop
 * @param {HTMLElement|null} pad
 * @returns {{keyboard: KeyboardSource, stick: StickSource|null, gamepad: GamepadSource}}
 */
export function connectSources(teleop, pad) {
  const changed = () => teleop.update();
  const keyboard = teleop.add(new KeyboardSource(changed));
  keyboard.attach(window);
  const stick = pad ? teleop.add(new StickSource(pad, changed)) : null;
  const gamepad = teleop.add(new GamepadSource(changed));
  gamepad.start();
  window.addEventListener("blur", () => teleop.releaseAll());
  document.addEventListener("visibilitychange", () => {
    if (document.visibilityState === "hidden") teleop.releaseAll();
  });
  return { keyboard, stick, gamepad };
}

/**
 * Catch the driving keys inside a same-origin iframe (the viser view): key events there never
 * reach the parent page. They are also kept from viser, whose camera uses the same keys.
 */
export function attachIframeKeys(keyboard, iframe) {
  const hook = () => {
    try {
      const win = iframe.contentWindow;
      if (!win || win.__jaqlKeys) return;
      win.__jaqlKeys = true; // a reload gives a new window; the same one is hooked only once
      keyboard.attach(win, { stopInside: true });
    } catch {
      // Cross-origin (viser on another port): keys typed inside it stay with viser.
    }
  };
  iframe.addEventListener("load", hook);
  hook();
}
