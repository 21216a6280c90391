// Formatting of times, sizes and numbers for display.

/** The server's ISO times are UTC without a zone designator; read them as UTC. */
export function parseServerTime(text) {
  if (!text) return null;
  const zoned = /[zZ]|[+-]\d\d:?\d\d$/.test(text) ? text : `${text}Z`;
  const ms = Date.parse(zoned);
  return Number.isNaN(ms) ? null : ms;
}

/** Seconds as "1 h 02 min", "3 min 05 s" or "12 s". */
export function formatDuration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "–";
  const total = Math.max(0, Math.round(seconds));
  const h = Math.floor(total / 3600);
  const m = Math.floor((total % 3600) / 60);
  const s = total % 60;
  if (h > 0) return `${h} h ${String(m).padStart(2, "0")} min`;
  if (m > 0) return `${m} min ${String(s).padStart(2, "0")} s`;
  return `${s} s`;
}

/**
 * Seconds the mission has run: from its start to its end (or now), less its pauses.
 * pauses: {totalMs, sinceMs} from its status events (sinceMs: paused since, or null).
 */
export function elapsedSeconds(mission, nowMs = Date.now(), pauses = null) {
  const started = parseServerTime(mission.started_at);
  if (started === null) return null;
  const end = parseServerTime(mission.finished_at) ?? nowMs;
  const open = pauses?.sinceMs != null ? Math.max(0, end - pauses.sinceMs) : 0;
  return Math.max(0, end - started - (pauses?.totalMs ?? 0) - open) / 1000;
}

/** Fold one status event ({status}, its ISO time) into pauses ({totalMs, sinceMs}). */
export function notePause(pauses, status, timeText) {
  const at = parseServerTime(timeText);
  if (at === null) return pauses;
  if (status === "paused") {
    return pauses.sinceMs == null ? { ...pauses, sinceMs: at } : pauses;
  }
  if (pauses.sinceMs != null) {
    return { totalMs: pauses.totalMs + Math.max(0, at - pauses.sinceMs), sinceMs: null };
  }
  return pauses;
}

export function formatBytes(bytes) {
  if (bytes === null || bytes === undefined) return "–";
  const units = ["B", "kB", "MB", "GB"];
  let value = bytes;
  let unit = 0;
  while (value >= 1000 && unit < units.length - 1) {
    value /= 1000;
    unit += 1;
  }
  return `${value.toFixed(unit === 0 || value >= 100 ? 0 : 1)} ${units[unit]}`;
}

export function formatNumber(value, digits = 2) {
  return value === null || value === undefined || !Number.isFinite(value)
    ? "–"
    : value.toFixed(digits);
}

export function formatArea(m2) {
  return m2 === null || m2 === undefined ? "–" : `${m2.toFixed(1)} m²`;
}

export function formatClock(text) {
  const ms = parseServerTime(text);
  return ms === null ? "–" : new Date(ms).toLocaleTimeString();
}

export function titleCase(text) {
  return text ? text[0].toUpperCase() + text.slice(1) : "";
}
