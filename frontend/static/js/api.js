// The REST API client: bearer token from the signed-in session, errors as ApiError with per-field messages.

const TOKEN_KEY = "sonospine.session";
export const API = "/api/v1";

export class ApiError extends Error {
  constructor(status, body) {
    super(body && body.detail ? body.detail : `request failed (HTTP ${status})`);
    this.status = status;
    this.code = body && body.code;
    // 422 bodies list the fields: {loc: ["body", "height_cm"], msg}. Keyed by the last part of loc.
    this.fields = {};
    for (const e of (body && body.errors) || []) {
      const loc = (e.loc || []).filter((p) => p !== "body" && p !== "query" && p !== "path");
      const name = loc.length ? String(loc[loc.length - 1]) : "";
      if (name) this.fields[name] = e.msg.replace(/^Value error, /, "");
    }
  }
}

// The signed-in session, kept in this tab's sessionStorage: a short-lived access token (15 min) and the refresh
// token that renews it (each works once; the server ends the session if one is replayed). Nothing is in a cookie,
// so there is nothing for another site to ride on (no CSRF); the Content-Security-Policy keeps foreign scripts out.
export const session = {
  load() {
    try {
      const value = JSON.parse(sessionStorage.getItem(TOKEN_KEY) || "null");
      const alive = value && (value.expires_at > Date.now() || (value.refresh_token && value.refresh_expires_at > Date.now()));
      if (alive) return value;
    } catch (_) {
      /* a malformed entry is the same as none */
    }
    return null;
  },
  save(token, user) {
    const previous = this.load() || {};
    const value = {
      token: token.access_token,
      role: user.role,
      username: user.username ?? previous.username,
      full_name: user.full_name ?? previous.full_name,
      expires_at: Date.now() + 1000 * token.expires_in,
      refresh_token: token.refresh_token || null,
      refresh_expires_at: token.refresh_token ? Date.now() + 1000 * (token.refresh_expires_in || 0) : 0,
    };
    sessionStorage.setItem(TOKEN_KEY, JSON.stringify(value));
    return value;
  },
  clear() {
    sessionStorage.removeItem(TOKEN_KEY);
  },
  /** The access token if it is still valid now (see accessToken() for one that is refreshed when needed). */
  get token() {
    const s = this.load();
    return s && s.expires_at > Date.now() ? s.token : null;
  },
};

const REFRESH_MARGIN_MS = 30_000; // renew an access token this long before it expires
let refreshing = null; // one refresh at a time: parallel requests wait for the same one

async function refresh(s) {
  const body = new URLSearchParams({ grant_type: "refresh_token", refresh_token: s.refresh_token }).toString();
  const response = await fetch(`${API}/auth/token`, {
    method: "POST",
    headers: { Accept: "application/json", "Content-Type": "application/x-www-form-urlencoded" },
    body,
  });
  if (!response.ok) {
    session.clear();
    return null;
  }
  const token = await response.json();
  return session.save(token, { role: token.role }).token;
}

/** A valid access token, renewed with the refresh token when it is about to expire; null when signed out. */
export async function accessToken() {
  const s = session.load();
  if (!s) return null;
  if (s.expires_at - Date.now() > REFRESH_MARGIN_MS) return s.token;
  if (!s.refresh_token) return s.expires_at > Date.now() ? s.token : null;
  refreshing ??= refresh(s).finally(() => {
    refreshing = null;
  });
  return refreshing;
}

export function onUnauthorized(handler) {
  unauthorizedHandler = handler;
}
/** @type {(error: ApiError) => void} */
let unauthorizedHandler = () => {};

/**
 * Call the API. `json` sends a JSON body, `form` an urlencoded one; returns parsed JSON (or null for 204).
 * @param {string} method
 * @param {string} path
 * @param {{json?: any, form?: Record<string, string>, signal?: AbortSignal, redirectOn401?: boolean}} [options]
 * @returns {Promise<any>}
 */
export async function api(method, path, { json, form, signal, redirectOn401 = true } = {}) {
  const headers = { Accept: "application/json" };
  const token = path === "/auth/token" ? null : await accessToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  let body;
  if (json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(json);
  } else if (form !== undefined) {
    headers["Content-Type"] = "application/x-www-form-urlencoded";
    body = new URLSearchParams(form).toString();
  }
  const response = await fetch(API + path, { method, headers, body, signal });
  if (response.status === 204) return null;
  const type = response.headers.get("Content-Type") || "";
  const data = type.includes("json") ? await response.json() : await response.text();
  if (!response.ok) {
    const error = new ApiError(response.status, typeof data === "object" ? data : { detail: data });
    if (response.status === 401 && path !== "/auth/token" && redirectOn401) unauthorizedHandler(error);
    throw error;
  }
  return data;
}

export const get = (path, options) => api("GET", path, options);
export const post = (path, json, options) => api("POST", path, { ...options, json });
export const patch = (path, json, options) => api("PATCH", path, { ...options, json });

/** Fetch a protected file (exports need the bearer token) and hand it to the browser as a download. */
export async function download(path, filename) {
  const response = await fetch(API + path, { headers: { Authorization: `Bearer ${await accessToken()}` } });
  if (!response.ok) {
    let body = null;
    try {
      body = await response.json();
    } catch (_) {
      /* not JSON */
    }
    throw new ApiError(response.status, body);
  }
  const blob = await response.blob();
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}

/** A protected image as an object URL (the <img> tag can't send the bearer token). */
export async function imageUrl(path) {
  const response = await fetch(API + path, { headers: { Authorization: `Bearer ${await accessToken()}` } });
  if (!response.ok) throw new ApiError(response.status, null);
  return URL.createObjectURL(await response.blob());
}

export function wsUrl(path) {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${location.host}${path}`;
}

/**
 * The URL of one WebSocket, authenticated by a single-use ticket (valid for a few seconds): browsers cannot send
 * the bearer header on a WebSocket, and a token must never be put in a URL (logs, history, proxies).
 */
export async function ticketedWsUrl(path) {
  const { ticket } = await post("/auth/ws-ticket");
  const sep = path.includes("?") ? "&" : "?";
  return wsUrl(`${path}${sep}ticket=${encodeURIComponent(ticket)}`);
}

/** viser's client page for the shared 3D scene, connected through the authenticated relay. */
/**
 * The 3D scene's page URL: its WebSocket carries a single-use ticket (never the token); ``fps`` > 0 throttles it.
 * @param {number} [fps]
 */
export async function sceneSrc(fps = 0) {
  const page = `/scene/?websocket=${encodeURIComponent(await ticketedWsUrl("/scene/ws"))}`;
  return fps ? `${page}&fps=${fps}` : page;
}

/** Exchange user name and password for tokens (password grant), then remember who signed in. */
export async function signIn(username, password) {
  const token = await api("POST", "/auth/token", { form: { grant_type: "password", username, password } });
  session.save(token, { role: token.role, username, full_name: username });
  const me = await get("/auth/me");
  return session.save(token, me);
}

/** End the session on the server (its tokens stop working at once), then forget it here. */
export async function signOut() {
  try {
    if (session.load()) await api("POST", "/auth/logout", { redirectOn401: false });
  } catch (_) {
    /* already ended or unreachable: forgetting it here is what matters to this tab */
  }
  session.clear();
}
