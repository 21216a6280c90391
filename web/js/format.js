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

/** Wall-clock seconds since the mission started (to its end when it has finished). */
export function elapsedSeconds(mission, nowMs = Date.now()) {
  const started = parseServerTime(mission.started_at);
  if (started === null) return null;
  const finished = parseServerTime(mission.finished_at);
  return ((finished ?? nowMs) - started) / 1000;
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
