// REST and WebSocket access to the C2 server, with the bearer token kept in sessionStorage.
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

/** The WebSocket URL of a mission's stream, resuming after sequence `after` if given. */
export function streamUrl(mid, after) {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const q = Number.isInteger(after) ? `?after=${after}` : "";
  return `${proto}://${location.host}/api/missions/${encodeURIComponent(mid)}/stream${q}`;
}

/** The stream's first message: the token, if there is one (null: nothing to send). */
export function streamHello() {
  const token = getToken();
  return token ? JSON.stringify({ type: "auth", token }) : null;
}
