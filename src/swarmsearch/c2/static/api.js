// REST and WebSocket access to the C2 server, with the bearer token kept in sessionStorage.
// Everything the page sends to or reads from the server goes through this module, so a
// change of authentication, CSRF header, stream handshake or UAV numbering lands here only.
// Every request carries the same-origin proof header (the server refuses mutating requests
// without it when it has no token); the token goes in a header or the stream's first
// message, never in a URL.

const TOKEN_KEY = "swarmsearch-c2-token";

/** An API error: HTTP status and the server's `detail` text. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
    this.detail = detail;
  }
}

export function getToken() {
  return sessionStorage.getItem(TOKEN_KEY) || "";
}

export function setToken(token) {
  if (token) sessionStorage.setItem(TOKEN_KEY, token);
  else sessionStorage.removeItem(TOKEN_KEY);
}

/** Called with an ApiError of status 401; should resolve once a new token is set. */
let onUnauthorized = null;
export function setUnauthorizedHandler(fn) {
  onUnauthorized = fn;
}

function detailText(body, status, statusText) {
  if (body && typeof body === "object" && "detail" in body) {
    const d = body.detail;
    if (typeof d === "string") return d;
    if (Array.isArray(d)) {
      // FastAPI's own validation errors: [{loc, msg, ...}, ...]
      return d.map((e) => (e.loc ? `${e.loc.join(".")}: ` : "") + (e.msg || JSON.stringify(e))).join("; ");
    }
    return JSON.stringify(d);
  }
  return `${status} ${statusText || "error"}`;
}

/**
 * fetch() an API path; JSON in and out. Throws ApiError with the server's detail text.
 * On 401 asks the unauthorized handler for a token once and retries.
 */
export async function api(path, { method = "GET", body, raw = false, retry = true } = {}) {
  // the same-origin proof mutating requests need on servers that check it (harmless elsewhere)
  const headers = { "X-Swarmsearch-CSRF": "1" };
  const token = getToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  let resp;
  try {
    resp = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (err) {
    throw new ApiError(0, `the server cannot be reached (${err.message})`);
  }
  if (resp.status === 401 && retry && onUnauthorized) {
    const detail = detailText(await resp.json().catch(() => null), 401, resp.statusText);
    await onUnauthorized(new ApiError(401, detail));
    return api(path, { method, body, raw, retry: false });
  }
  if (!resp.ok) {
    const data = await resp.json().catch(() => null);
    throw new ApiError(resp.status, detailText(data, resp.status, resp.statusText));
  }
  if (raw) return resp;
  if (resp.status === 204) return null;
  return resp.json();
}

/** The WebSocket URL of a mission's stream, resuming after sequence `after` if given
 * (the token never goes in the URL: streamHello sends it as the first message). */
export function streamUrl(mid, after) {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const q = Number.isInteger(after) ? `?after=${after}` : "";
  return `${proto}://${location.host}/api/missions/${encodeURIComponent(mid)}/stream${q}`;
}

/**
 * UAV numbering of the mission API (1: it counts UAVs from 1, as the CLI and files). The page
 * keeps UAVs as 0-based indexes internally and shows them to people from 1.
 * The sightings endpoints always count from 1 (they are read by people).
 */
export const API_UAV_BASE = 1;
export const toApiUav = (k) => k + API_UAV_BASE;
export const fromApiUav = (k) => (k === null || k === undefined ? k : k - API_UAV_BASE);

/** Normalise a state message's UAV ids to 0-based indexes (in place). */
export function normaliseState(st) {
  if (API_UAV_BASE && st && Array.isArray(st.uavs)) st.uavs.forEach((u) => { u.uav = fromApiUav(u.uav); });
  return st;
}

/** Every event of a mission, oldest first, paging through the whole history. */
export async function allEvents(mid, after = 0, page = 1000) {
  const out = [];
  for (;;) {
    const got = await api(`/api/missions/${encodeURIComponent(mid)}/events?after=${after}&limit=${page}`);
    got.forEach((e) => { e.uav = fromApiUav(e.uav); });
    out.push(...got);
    if (got.length < page) return out;
    after = got[got.length - 1].id;
  }
}

/** Save a response as a file download (name from Content-Disposition). */
export async function download(path, fallbackName) {
  const resp = await api(path, { raw: true });
  const blob = await resp.blob();
  const cd = resp.headers.get("Content-Disposition") || "";
  const m = /filename="([^"]+)"/.exec(cd);
  saveBlob(blob, m ? m[1] : fallbackName);
}

export function saveBlob(blob, name) {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

/** Called once the stream is open: sends the token as the first message when there is one. */
export function streamHello(ws) {
  const token = getToken();
  if (token) ws.send(JSON.stringify({ type: "auth", token }));
}
