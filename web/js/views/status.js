// Mission status badges and progress figures, shared by the list and the mission page.

import { h } from "../dom.js";
import { elapsedSeconds, formatArea, formatDuration } from "../format.js";

export const FINAL_STATUSES = new Set(["completed", "stopped", "failed"]);

export function statusBadge(status) {
  return h("span", { class: `badge status-${status}`, dataset: { status } }, status);
}

export function panoramaProgress(mission) {
  const budget = mission.max_panoramas ? ` / ${mission.max_panoramas}` : "";
  return `${mission.panorama_count}${budget}`;
}

/** Known free area as text, or null when the server does not report it. */
export function areaCovered(mission) {
  const m2 = mission.area_covered_m2;
  return m2 === undefined || m2 === null ? null : formatArea(m2);
}

/** The run time, pauses excluded when the mission's pauses are known (mission.pauses). */
export function elapsedText(mission) {
  return formatDuration(elapsedSeconds(mission, Date.now(), mission.pauses ?? null));
}
