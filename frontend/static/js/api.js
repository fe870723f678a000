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

export const session = {
  load() {
    try {
      const value = JSON.parse(sessionStorage.getItem(TOKEN_KEY) || "null");
      if (value && value.expires_at > Date.now()) return value;
    } catch (_) {
      /* a malformed entry is the same as none */
    }
    return null;
  },
  save(token, user) {
    const value = {
      token: token.access_token,
      role: user.role,
      username: user.username,
      full_name: user.full_name,
      expires_at: Date.now() + 1000 * token.expires_in,
    };
    sessionStorage.setItem(TOKEN_KEY, JSON.stringify(value));
    return value;
  },
  clear() {
    sessionStorage.removeItem(TOKEN_KEY);
  },
  get token() {
    const s = this.load();
    return s ? s.token : null;
  },
};

export function onUnauthorized(handler) {
  unauthorizedHandler = handler;
}
let unauthorizedHandler = () => {};

/** Call the API. `json` sends a JSON body, `form` an urlencoded one; returns parsed JSON (or null for 204). */
export async function api(method, path, { json, form, signal, redirectOn401 = true } = {}) {
  const headers = { Accept: "application/json" };
  const token = session.token;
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
  const response = await fetch(API + path, { headers: { Authorization: `Bearer ${session.token}` } });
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
  const response = await fetch(API + path, { headers: { Authorization: `Bearer ${session.token}` } });
  if (!response.ok) throw new ApiError(response.status, null);
  return URL.createObjectURL(await response.blob());
}

export function wsUrl(path) {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${location.host}${path}`;
}

/** Exchange user name and password for a token, then remember who signed in. */
export async function signIn(username, password) {
  const token = await api("POST", "/auth/token", { form: { username, password } });
  session.save(token, { role: token.role, username, full_name: username });
  const me = await get("/auth/me");
  return session.save(token, me);
}
