// The sidebar: every mission with its live status, progress and termination reason.

import { h, replaceChildren } from "../dom.js";
import { areaCovered, elapsedText, panoramaProgress, statusBadge } from "./status.js";

/** Render missions (newest first) into the list; selectedId is marked as the current page. */
export function renderMissionList(list, missions, selectedId) {
  if (missions.length === 0) {
    replaceChildren(list, h("li", { class: "muted" }, "No missions yet."));
    return;
  }
  const items = [...missions]
    .sort((a, b) => b.id - a.id)
    .map((mission) => missionItem(mission, mission.id === selectedId));
  replaceChildren(list, items);
}

function missionItem(mission, selected) {
  const figures = [
    `${panoramaProgress(mission)} panoramas`,
    areaCovered(mission),
    elapsedText(mission),
  ].filter(Boolean);
  return h(
    "li",
    { dataset: { missionId: mission.id, status: mission.status } },
    h(
      "a",
      {
        class: "mission-link",
        href: `#/missions/${mission.id}`,
        "aria-current": selected ? "page" : null,
      },
      h(
        "span",
        { class: "mission-link-head" },
        h("span", { class: "mission-name", title: mission.name }, mission.name),
        statusBadge(mission.status),
      ),
      h("span", { class: "mission-meta" }, `${mission.world} · ${mission.planner}`),
      h("span", { class: "mission-progress" }, figures.join(" · ")),
      mission.termination
        ? h("span", { class: "mission-termination" }, mission.termination)
        : null,
    ),
  );
}
