// The HTTP API client: JSON in and out, errors as ApiError with the server's words, the API key.

const KEY_NAME = "vantage.apiKey";

/** An API failure; `message` is the server's {"detail"} (or a description of what went wrong). */
export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.name = "ApiError";
    this.status = status;
  }
}

// -- API key: sessionStorage by default, localStorage when the operator asks to remember it --

export function apiKey() {
  return sessionStorage.getItem(KEY_NAME) ?? localStorage.getItem(KEY_NAME);
}

export function saveApiKey(key, remember) {
  forgetApiKey();
  if (!key) return;
  (remember ? localStorage : sessionStorage).setItem(KEY_NAME, key);
}

export function forgetApiKey() {
  sessionStorage.removeItem(KEY_NAME);
  localStorage.removeItem(KEY_NAME);
}

/**
 * POST /api/session: the server checks the key and sets it as an HttpOnly, SameSite=Strict
 * cookie, so plain links, images and the embedded 3D view need no key in their URL.
 * Resolves true when the server took the key.
 */
export async function login(key, remember) {
  const response = await fetch("/api/session", {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ key, remember }),
  });
  return response.ok;
}

export async function logout() {
  await fetch("/api/session", { method: "DELETE" });
}

let askForKey = async () => false;
let keyNeeded = false;

/** Whether the server has refused a request for want of the key (since the last key). */
export function needsKey() {
  return keyNeeded;
}

export function keyAccepted() {
  keyNeeded = false;
}

/** ask(message) -> Promise<boolean>: shows the key dialog; true when a new key was entered. */
export function onUnauthorized(ask) {
  askForKey = ask;
}

function authHeaders() {
  const key = apiKey();
  return key ? { Authorization: `Bearer ${key}` } : {};
}

async function errorFrom(response) {
  let detail = "";
  try {
    const body = await response.json();
    detail = typeof body.detail === "string" ? body.detail : JSON.stringify(body.detail);
  } catch {
    detail = response.statusText;
  }
  return new ApiError(response.status, detail || `HTTP ${response.status}`);
}

/**
 * fetch() with the key, retried once after a 401 if the operator enters a key.
 * Resolves to the Response when it is ok; rejects with ApiError otherwise.
 */
export async function send(path, { method = "GET", json, form, signal } = {}) {
  for (let attempt = 0; ; attempt += 1) {
    const usedKey = apiKey();
    const headers = authHeaders();
    let body;
    if (json !== undefined) {
      headers["Content-Type"] = "application/json";
      body = JSON.stringify(json);
    } else if (form !== undefined) {
      body = form;
    }
    let response;
    try {
      response = await fetch(path, { method, headers, body, signal });
    } catch (error) {
      if (error.name === "AbortError") throw error;
      throw new ApiError(0, `cannot reach the server (${error.message})`);
    }
    if (response.ok) return response;
    const error = await errorFrom(response);
    if (response.status === 401) {
      keyNeeded = true;
      if (attempt < 3 && apiKey() !== usedKey) continue; // the key changed meanwhile
      if (attempt === 0 && (await askForKey(error.message))) continue;
    }
    throw error;
  }
}

async function getJson(path, options) {
  return (await send(path, options)).json();
}

export const api = {
  health: () => getJson("/api/health"),
  worlds: () => getJson("/api/worlds"),
  planners: () => getJson("/api/planners"),
  viewer: () => getJson("/api/viewer"),
  missions: () => getJson("/api/missions"),
  mission: (id) => getJson(`/api/missions/${id}`),
  createMission: (body) => getJson("/api/missions", { method: "POST", json: body }),
  act: (id, action) => getJson(`/api/missions/${id}/${action}`, { method: "POST" }),
  panoramas: (id) => getJson(`/api/missions/${id}/panoramas`),
  decisions: (id) => getJson(`/api/missions/${id}/decisions`),
  /** The archive's size with the extras in include ("mcap", "e57"). */
  archiveSize: (id, include = []) =>
    getJson(
      include.length
        ? `/api/missions/${id}/archive/size?include=${include.map(encodeURIComponent).join(",")}`
        : `/api/missions/${id}/archive/size`,
    ),
  quality: (id) => getJson(`/api/missions/${id}/quality`),
  uploadMap(name, yamlFile, imageFile) {
    const form = new FormData();
    form.append("name", name);
    form.append("yaml", yamlFile);
    form.append("image", imageFile);
    return getJson("/api/maps", { method: "POST", form });
  },
};

export const paths = {
  worldPreview: (name) => `/api/worlds/${encodeURIComponent(name)}/preview.png`,
  reward: (id, grid) => `/api/missions/${id}/reward.png?grid=${grid}`,
  /** The archive; include: optional extras ("mcap", "e57") the server adds to the zip. */
  archive: (id, include = []) =>
    include.length
      ? `/api/missions/${id}/archive?include=${include.map(encodeURIComponent).join(",")}`
      : `/api/missions/${id}/archive`,
  quality: (id) => `/api/missions/${id}/quality.png`,
  viewer: (id) => `/viewer/missions/${id}/`,
  panoramaColor: (id) => `/api/panoramas/${id}/color.png`,
};

/**
 * A URL an <img> can load. Without a key it is the path itself (cached by the browser);
 * with a key the image is fetched with the header and shown from a blob URL.
 * Resolves to {url, response}; the response's headers (e.g. X-Pixel-Metres) stay readable.
 */
export async function imageSource(path) {
  const response = await send(path);
  const blob = await response.blob();
  return { url: URL.createObjectURL(blob), response };
}

/** ws:// URL of an API socket; the key travels as ?access_token= (browsers cannot set headers). */
export function socketUrl(path, query = {}) {
  const url = new URL(path, window.location.href);
  url.protocol = url.protocol === "https:" ? "wss:" : "ws:";
  for (const [name, value] of Object.entries(query)) url.searchParams.set(name, value);
  const key = apiKey();
  if (key) url.searchParams.set("access_token", key);
  return url.toString();
}

/** Point img at an API image: directly without a key (lazy, cached), via a blob URL with one. */
export async function showApiImage(img, path) {
  if (!apiKey()) {
    img.src = path;
    return;
  }
  const { url } = await imageSource(path);
  img.src = url;
}
