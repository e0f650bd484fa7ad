// api.js: one small function per REST route of the studio (see /api docs, server/schemas.py).
// Every call resolves to the parsed JSON body (or null for 204) and rejects with an Error
// carrying the server's `detail`, so callers can show it as it is.

const JSON_HEADERS = { "Content-Type": "application/json", Accept: "application/json" };

/**
 * Turn a FastAPI error body into one readable line. 422 details are lists of
 * {loc, msg, type}: each becomes "loc.path: msg".
 * @param {*} detail
 * @returns {string}
 */
export function formatDetail(detail) {
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail.map(formatValidationItem).join("; ");
  }
  if (detail === undefined || detail === null) return "";
  return JSON.stringify(detail);
}

function formatValidationItem(item) {
  if (item === null || typeof item !== "object") return String(item);
  // "body" is always the first loc element for a JSON body: it says nothing to a person.
  const loc = Array.isArray(item.loc) ? item.loc.filter((part) => part !== "body") : [];
  const msg = item.msg ?? JSON.stringify(item);
  return loc.length ? `${loc.join(".")}: ${msg}` : msg;
}

/** Build the Error for a failed response, preferring the server's detail over the status. */
async function responseError(response, method, path) {
  let detail = "";
  try {
    const body = await response.json();
    detail = formatDetail(body?.detail);
  } catch {
    // Not JSON (a proxy page, an empty body): fall back to the status line below.
  }
  const error = new Error(
    detail || `${method} ${path} failed: ${response.status} ${response.statusText}`,
  );
  error.status = response.status;
  return error;
}

/**
 * Send one request and return the parsed body.
 * @param {string} method
 * @param {string} path    starting with /api
 * @param {object} [options]  {json: body to send as JSON, body: raw body, headers}
 */
export async function request(method, path, options = {}) {
  const init = { method, headers: { Accept: "application/json" } };
  if (options.json !== undefined) {
    init.headers = JSON_HEADERS;
    init.body = JSON.stringify(options.json);
  } else if (options.body !== undefined) {
    init.headers = { ...init.headers, ...options.headers };
    init.body = options.body;
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (error) {
    throw new Error(`${method} ${path}: the server cannot be reached (${error.message})`);
  }
  if (!response.ok) throw await responseError(response, method, path);
  if (response.status === 204) return null;
  const text = await response.text();
  return text ? JSON.parse(text) : null;
}

const enc = encodeURIComponent;
const sessionPath = (id) => `/api/sessions/${enc(id)}`;

// ---- catalogue ----------------------------------------------------------------------------
export const worlds = () => request("GET", "/api/worlds");
export const learners = () => request("GET", "/api/learners");

// ---- sessions -----------------------------------------------------------------------------
/** @param {{world: string, learner?: string, parameters?: object, name?: string}} create */
export const createSession = (create) => request("POST", "/api/sessions", { json: create });
export const listSessions = () => request("GET", "/api/sessions");
export const getSession = (id) => request("GET", sessionPath(id));
export const deleteSession = (id) => request("DELETE", sessionPath(id));

/** @param {boolean} [learning]  false: the world runs, nothing is learned */
export const start = (id, learning = true) =>
  request("POST", `${sessionPath(id)}/start`, { json: { learning } });
export const stop = (id) => request("POST", `${sessionPath(id)}/stop`);
/** @param {string} [driver]  phase one: "human" or a WorldInfo.drivers name */
export function setPhase(id, phase, driver = undefined) {
  const json = driver === undefined ? { phase } : { phase, driver };
  return request("POST", `${sessionPath(id)}/phase`, { json });
}

/** @param {number[]|null} [place]  start the new episode here (state or pose) */
export function reset(id, place = null, endEpisode = true) {
  const json = { end_episode: endEpisode };
  if (place) json.place = place;
  return request("POST", `${sessionPath(id)}/reset`, { json });
}

/** @param {object} parameters  only the fields to change (a Parameters subset) */
export const setParameters = (id, parameters) =>
  request("PUT", `${sessionPath(id)}/parameters`, { json: { parameters } });

/** @param {object} edit  a WorldEdit: goal, goal_here, obstacles, corridor_length/width */
export const editWorld = (id, edit) => request("POST", `${sessionPath(id)}/world`, { json: edit });

// ---- training and evaluation --------------------------------------------------------------
export const train = (id, runs) => request("POST", `${sessionPath(id)}/train`, { json: { runs } });
export const getJob = (id, jobId) => request("GET", `${sessionPath(id)}/jobs/${enc(jobId)}`);
export const cancelJob = (id, jobId) => request("DELETE", `${sessionPath(id)}/jobs/${enc(jobId)}`);
export const evaluate = (id) => request("POST", `${sessionPath(id)}/evaluate`);
export const listEvaluations = (id) => request("GET", `${sessionPath(id)}/evaluations`);

// ---- show-and-tell and rewards ------------------------------------------------------------
/** @param {number[]|null} [place]  null: the robot's current state or pose */
export function addMark(id, reward, place = null) {
  const json = { reward };
  if (place) json.place = place;
  return request("POST", `${sessionPath(id)}/marks`, { json });
}
export const listMarks = (id) => request("GET", `${sessionPath(id)}/marks`);
export const deleteMark = (id, markId) =>
  request("DELETE", `${sessionPath(id)}/marks/${enc(markId)}`);
export const reward = (id, value, endEpisode = false) =>
  request("POST", `${sessionPath(id)}/reward`, {
    json: { reward: value, end_episode: endEpisode },
  });

// ---- value map, episodes, logs ------------------------------------------------------------
/**
 * @param {number[]} [dims]       two observation dimensions, e.g. [0, 1]; default: the world's
 * @param {number} [resolution]   grid cells per dimension
 */
export function value(id, dims = null, resolution = 32) {
  const query = new URLSearchParams({ resolution: String(resolution) });
  if (dims) query.set("dims", dims.join(","));
  return request("GET", `${sessionPath(id)}/value?${query}`);
}
export const episode = (id, n) => request("GET", `${sessionPath(id)}/episodes/${enc(n)}`);
export const discardEpisode = (id, n) =>
  request("POST", `${sessionPath(id)}/episodes/${enc(n)}/discard`);
export const logUrl = (id) => `${sessionPath(id)}/log`;

/**
 * Upload a session log (a zip) as a new session.
 * @param {Blob} file
 * @param {"restore"|"examples"} mode
 */
export function importLog(file, mode = "restore") {
  const query = new URLSearchParams({ mode });
  return request("POST", `/api/sessions/import?${query}`, {
    body: file,
    headers: { "Content-Type": "application/zip" },
  });
}
