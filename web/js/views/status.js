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

/** Known free area, when the server reports it (the mission API may not yet). */
export function areaCovered(mission) {
  return formatArea(mission.area_covered_m2 ?? null);
}

export function elapsedText(mission) {
  return formatDuration(elapsedSeconds(mission));
}
