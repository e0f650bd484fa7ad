// protocol.js: the studio's websocket messages, mirroring server/schemas.py.
// Bump PROTOCOL_VERSION together with the server's; parseServerMessage refuses other versions
// so that a page cached from an older build fails loudly instead of misreading frames.

/** Must equal PROTOCOL_VERSION in server/schemas.py. */
export const PROTOCOL_VERSION = 1;

/** The `type` values the server may send (ServerMessage's discriminator). */
export const SERVER_TYPES = Object.freeze(["state", "scene", "event", "error"]);

/**
 * Client -> server (CommandMessage): sent at 20 Hz while a stick is held, one zero on release.
 * @typedef {object} CommandMessage
 * @property {"command"} type
 * @property {1} v
 * @property {number} seq  integer >= 0, increasing; the server reports the newest as command_seq
 * @property {number} x    left (-1) to right (+1)
 * @property {number} y    back (-1) to forward (+1)
 */

/**
 * Client -> server (PingMessage): answered by an Event of kind "pong" with data {seq}.
 * @typedef {object} PingMessage
 * @property {"ping"} type
 * @property {1} v
 * @property {number} seq  integer >= 0
 */

/**
 * Q over the action range at the current state (QCurve).
 * @typedef {object} QCurve
 * @property {number[]} actions    sampled over the action range (first action component)
 * @property {number[]} values
 * @property {boolean[]} confident whether each value was a confident prediction
 * @property {number} greedy       the greedy action
 * @property {number} greedy_value
 */

/**
 * What the robot sees (Sight): features, not the pose (appendix C). World coordinates [m].
 * @typedef {object} Sight
 * @property {number[][]} points        laser hits [[x, y], ...]
 * @property {number[][][]} walls       fitted wall segments [[[x0, y0], [x1, y1]], ...]
 * @property {number[][]|null} centre   fitted centre line segment [[x0, y0], [x1, y1]]
 * @property {number[][]} obstacles     detected obstacle centres [[x, y], ...]
 * @property {boolean} found            the features were found in the scan
 */

/**
 * Step counts (Counters).
 * @typedef {object} Counters
 * @property {number} episodes  episodes finished
 * @property {number} steps     steps taken, all episodes
 * @property {number} points    points the value function stores
 * @property {number} backups   experiences learned from
 * @property {number} pending   experiences waiting in the reverse cache
 * @property {number} overruns  real-time steps whose computation overran the period
 */

/**
 * Server -> client after every step and once on connecting (StateFrame).
 * @typedef {object} StateFrame
 * @property {"state"} type
 * @property {1} v
 * @property {string} session
 * @property {number} episode
 * @property {number} step
 * @property {number} time            [s] simulated time in the episode
 * @property {1|2} phase
 * @property {string} actor           human, supplied policy, learner, exploration, fallback, idle
 * @property {boolean} running
 * @property {number[]} place         mountain-car/line-car: state [x, v]; robot: pose [x, y, theta]
 * @property {number[]} observation
 * @property {number[]} action
 * @property {number} reward
 * @property {number} episode_return
 * @property {boolean} done           this step ended the episode
 * @property {QCurve|null} q
 * @property {Sight|null} sight
 * @property {Counters} counters
 * @property {number} rate            [Hz] control rate achieved over the last few seconds
 * @property {number} latency         [ms] from the step reading the newest command to this frame
 *                                    being ready
 * @property {number} command_age     [ms] how long that command had waited for the step
 *                                    (bounded by the control period)
 * @property {number} command_seq     newest joystick command seen (-1: none)
 * @property {boolean} deadman        the stick was released or silent: the zero action applies
 */

/**
 * Server -> client on connecting and whenever the layout changes (Scene).
 * @typedef {object} Scene
 * @property {"scene"} type
 * @property {1} v
 * @property {"mountain-car"|"line-car"|"corridor"|"obstacles"} world
 * @property {number[]} bounds        [xmin, xmax, ymin, ymax] (mountain-car: position and height)
 * @property {number[][][]} walls     segments [[[x0, y0], [x1, y1]], ...]
 * @property {number[][]} circles     obstacles [[x, y, r], ...]
 * @property {number[]} goal          obstacles: [x, y, r]; corridor: [x_from, x_to];
 *                                    mountain-car: [x]
 * @property {number[][]} hill        mountain-car: [[x, height], ...]; else empty
 * @property {number} robot_radius
 */

/**
 * Server -> client: something happened (Event). Kinds: "episode" {episode, steps, return,
 * success}, "backup" {count}, "phase", "mark", "evaluation" (Evaluation fields),
 * "job" {id, runs, done, state}, "takeover", "parameters", "rebuilt", and "pong" {seq}, the
 * answer to a PingMessage.
 * @typedef {object} Event
 * @property {"event"} type
 * @property {1} v
 * @property {string} kind
 * @property {Object<string, *>} data
 */

/**
 * Server -> client: a message from this client was refused; the socket stays open.
 * @typedef {object} ErrorMessage
 * @property {"error"} type
 * @property {1} v
 * @property {string} detail
 */

/** Clamp to [-1, 1]; anything not finite becomes 0 so a glitch never sends full throttle. */
function unit(value) {
  const number = Number(value);
  if (!Number.isFinite(number)) return 0;
  return Math.max(-1, Math.min(1, number));
}

function checkSeq(seq) {
  if (!Number.isInteger(seq) || seq < 0) {
    throw new Error(`seq must be an integer >= 0, got ${seq}`);
  }
  return seq;
}

/**
 * A joystick command.
 * @param {number} seq
 * @param {number} x
 * @param {number} y
 * @returns {CommandMessage}
 */
export function makeCommand(seq, x, y = 0) {
  return { type: "command", v: PROTOCOL_VERSION, seq: checkSeq(seq), x: unit(x), y: unit(y) };
}

/**
 * A ping.
 * @param {number} seq
 * @returns {PingMessage}
 */
export function makePing(seq = 0) {
  return { type: "ping", v: PROTOCOL_VERSION, seq: checkSeq(seq) };
}

/**
 * Parse one websocket text message from the server.
 * @param {string} text
 * @returns {StateFrame|Scene|Event|ErrorMessage}
 * @throws {Error} naming the problem: not JSON, not an object, unknown type, wrong version
 */
export function parseServerMessage(text) {
  let message;
  try {
    message = JSON.parse(text);
  } catch (error) {
    throw new Error(`server message is not JSON: ${error.message}`);
  }
  if (message === null || typeof message !== "object" || Array.isArray(message)) {
    throw new Error("server message is not a JSON object");
  }
  if (!SERVER_TYPES.includes(message.type)) {
    throw new Error(
      `server message has unknown type ${JSON.stringify(message.type)}; ` +
        `expected one of ${SERVER_TYPES.join(", ")}`,
    );
  }
  if (message.v !== PROTOCOL_VERSION) {
    throw new Error(
      `server message "${message.type}" has protocol version ${JSON.stringify(message.v)}, ` +
        `this page speaks ${PROTOCOL_VERSION}: reload the page`,
    );
  }
  return message;
}
