// socket.js: the session's websocket, reconnected with exponential backoff when it closes, so
// a server restart or a network blip costs a second or two, not a page reload.

import { makePing, parseServerMessage } from "./protocol.js";

const BACKOFF_START_MS = 500;
/** Close codes after which retrying cannot help (server/ws.py, server/security.py). */
const FATAL_CLOSES = {
  4404: "this session no longer exists on the server",
  4401: "the server wants an access token: open the page with ?token=<token> (from jaql serve)",
};
const BACKOFF_MAX_MS = 10000;
const PING_MS = 2000; // pings measure the round trip (answered by a "pong" event)

/** ws:// or wss:// to match the page, on the page's own host and port. */
export function sessionSocketUrl(id, loc = globalThis.location) {
  const scheme = loc.protocol === "https:" ? "wss" : "ws";
  return `${scheme}://${loc.host}/api/sessions/${encodeURIComponent(id)}/ws`;
}

/** The next wait after a failed connection: doubled, capped. */
export const nextBackoff = (ms) => Math.min(BACKOFF_MAX_MS, Math.max(BACKOFF_START_MS, ms * 2));

export class SessionSocket {
  /**
   * @param {string} id  the session
   * @param {object} handlers  {onMessage(message), onBadMessage(error), onConnected(bool),
   *   onFatal(reason)}: onFatal when the server refused the socket for good
   */
  constructor(id, handlers) {
    this.id = id;
    this.handlers = handlers;
    this.ws = null;
    this.backoff = BACKOFF_START_MS;
    this.retryTimer = null;
    this.pingTimer = null;
    this.pingSeq = 0;
    this.pingSent = new Map(); // seq -> performance.now() when sent
    this.rtt = null; // [ms] newest ping round trip
    this.closed = false;
    this.opened = false; // a connection was made at least once
    this.reconnected = false; // the newest connection followed a lost one
    this.open();
  }

  open() {
    if (this.closed) return;
    const ws = new WebSocket(sessionSocketUrl(this.id));
    this.ws = ws;
    ws.addEventListener("open", () => {
      this.backoff = BACKOFF_START_MS;
      this.reconnected = this.opened === true; // not the first connection
      this.opened = true;
      this.ping();
      this.pingTimer = setInterval(() => this.ping(), PING_MS);
      this.handlers.onConnected?.(true);
    });
    ws.addEventListener("message", (event) => this.receive(event.data));
    ws.addEventListener("close", (event) => this.lost(ws, event.code));
    // An "error" is always followed by "close", which does the retrying.
  }

  ping() {
    const seq = this.pingSeq++;
    if (this.send(makePing(seq))) this.pingSent.set(seq, performance.now());
    // An unanswered ping must not be remembered for ever.
    for (const old of this.pingSent.keys()) if (old < seq - 5) this.pingSent.delete(old);
  }

  receive(text) {
    let message;
    try {
      message = parseServerMessage(text);
    } catch (error) {
      this.handlers.onBadMessage?.(error);
      return;
    }
    if (message.type === "event" && message.kind === "pong") {
      this.pong(message.data.seq);
      return;
    }
    this.handlers.onMessage(message);
  }

  pong(seq) {
    const sent = this.pingSent.get(seq);
    if (sent === undefined) return;
    this.pingSent.delete(seq);
    this.rtt = performance.now() - sent;
  }

  lost(ws, code) {
    if (ws !== this.ws) return;
    clearInterval(this.pingTimer);
    this.ws = null;
    this.handlers.onConnected?.(false);
    if (this.closed) return;
    if (code in FATAL_CLOSES) {
      this.closed = true;
      this.handlers.onFatal?.(FATAL_CLOSES[code]);
      return;
    }
    this.retryTimer = setTimeout(() => this.open(), this.backoff);
    this.backoff = nextBackoff(this.backoff);
  }

  /** @returns {boolean} whether the message went out (false while disconnected) */
  send(message) {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return false;
    this.ws.send(JSON.stringify(message));
    return true;
  }

  /** Close for good (another session was opened): no reconnecting. */
  close() {
    this.closed = true;
    clearTimeout(this.retryTimer);
    clearInterval(this.pingTimer);
    const ws = this.ws;
    this.ws = null;
    if (ws) ws.close();
    this.handlers.onConnected?.(false);
  }
}
