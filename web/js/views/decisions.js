// The decision log: every planner decision (goal, reward, cost, ratio, top candidates).

import { api } from "../api.js";
import { h, replaceChildren } from "../dom.js";
import { formatClock, formatNumber } from "../format.js";

const SHOWN_CANDIDATES = 3;
const COLUMNS = [
  "Time",
  "Robot",
  "Goal (m)",
  "Reward",
  "Cost",
  "Ratio",
  "Top candidates",
  "Note",
];

export class DecisionLog {
  constructor(missionId) {
    this.missionId = missionId;
    this.body = h("tbody", {});
    this.status = h("p", { class: "muted", "aria-live": "polite" }, "Loading decisions…");
    this.element = h(
      "div",
      { class: "decision-panel" },
      this.status,
      h(
        "div",
        { class: "table-scroll" },
        h(
          "table",
          { class: "decisions", id: "decision-log" },
          h("caption", { class: "visually-hidden" }, "Planner decisions, newest first"),
          h(
            "thead",
            {},
            h(
              "tr",
              {},
              COLUMNS.map((text) => h("th", { scope: "col" }, text)),
            ),
          ),
          this.body,
        ),
      ),
    );
    this.loading = null;
  }

  /** Fetch the whole log again (coalesces calls made while a fetch is running). */
  refresh() {
    if (this.loading) {
      this.again = true;
      return this.loading;
    }
    this.loading = api
      .decisions(this.missionId)
      .then((decisions) => this.render(decisions))
      .catch((error) => {
        this.status.textContent = `Could not load the decisions: ${error.message}`;
      })
      .finally(() => {
        this.loading = null;
        if (this.again) {
          this.again = false;
          this.refresh();
        }
      });
    return this.loading;
  }

  render(decisions) {
    this.status.textContent =
      decisions.length === 0
        ? "No decisions yet: a robot's first panorama is taken where it stands."
        : `${decisions.length} decisions.`;
    replaceChildren(this.body, [...decisions].reverse().map(row));
  }
}

function xyText([x, y]) {
  return `${x.toFixed(2)}, ${y.toFixed(2)}`;
}

function row(decision) {
  const goal = decision.goal ? xyText(decision.goal) : "none";
  const candidates = (decision.candidates ?? [])
    .filter((c) => !c.excluded)
    .slice(0, SHOWN_CANDIDATES)
    .map((c) => `(${c.x.toFixed(2)}, ${c.y.toFixed(2)}) ${formatNumber(c.ratio, 1)}`)
    .join("; ");
  const excluded = decision.excluded_count ? `, ${decision.excluded_count} excluded` : "";
  const counted =
    decision.candidate_count !== undefined ? ` of ${decision.candidate_count}${excluded}` : "";
  return h(
    "tr",
    { dataset: { decisionId: decision.id } },
    h("td", {}, formatClock(decision.time)),
    h("td", {}, decision.robot),
    h("td", {}, goal),
    h("td", { class: "number" }, `${formatNumber(decision.reward, 1)} ${rewardUnit(decision)}`),
    h("td", { class: "number" }, `${formatNumber(decision.cost, 2)} ${decision.cost_unit ?? "m"}`),
    h("td", { class: "number" }, formatNumber(decision.ratio, 1)),
    h("td", { class: "candidates" }, candidates ? `${candidates}${counted}` : counted || "–"),
    h("td", { class: "note-cell" }, note(decision)),
  );
}

/** Frontier's reward is its goal group's size; the CSQMI planners' is information. */
function rewardUnit(decision) {
  return decision.planner === "frontier" || decision.planner === "augmented-frontier"
    ? "cells"
    : "nats";
}

/** Why the planner chose this goal, or why it stopped, with its numbers. */
function note(decision) {
  if (decision.termination) {
    const stop = decision.stop_detail
      ? `${decision.termination}: ${decision.stop_detail}`
      : decision.termination;
    return decision.ground_detail ? `${stop} (${decision.ground_detail})` : stop;
  }
  const parts = [];
  if (decision.phase) parts.push(decision.phase);
  if (decision.threshold != null) parts.push(`worth ≥ ${formatNumber(decision.threshold, 0)} nats`);
  if (decision.lift != null) parts.push(`lifts ${decision.lift} poorly imaged wall segments to 20 px`);
  if (decision.order_detail) parts.push(decision.order_detail);
  if (decision.choice_detail) parts.push(decision.choice_detail);
  if (decision.ground_detail) parts.push(decision.ground_detail);
  if (decision.retry) parts.push("tries a goal it failed to reach again: nothing else is worth a panorama");
  return parts.join(", ");
}
