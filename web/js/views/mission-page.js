// One mission: status, controls, progress, robots, and the tabs with its results, kept live.

import { api } from "../api.js";
import { h, replaceChildren } from "../dom.js";
import { MissionEvents, StreamState } from "../events.js";
import { formatBytes, formatNumber, notePause } from "../format.js";
import { showError, showInfo } from "../notices.js";
import { ArchiveLink } from "./archive.js";
import { DecisionLog } from "./decisions.js";
import { QualityView, qualityFigure } from "./quality.js";
import { Gallery } from "./gallery.js";
import { RewardView } from "./reward.js";
import {
  areaCovered,
  elapsedText,
  FINAL_STATUSES,
  panoramaProgress,
  statusBadge,
} from "./status.js";
import { tabs } from "./tabs.js";
import { ViewerPanel } from "./viewer.js";

const ACTIONS = {
  start: ["created"],
  pause: ["running"],
  resume: ["paused"],
  stop: ["created", "running", "paused"],
};
const REFRESH_DELAY_MS = 400;
const ROBOT_COLUMNS = [
  "Robot",
  "Kind",
  "State",
  "Pose (x, y, yaw)",
  "Goal",
  "Panoramas",
  "Travelled",
];
const AREA_NOTE = "Known free area; shown when the server reports area_covered_m2 for the mission.";
const QUALITY_NOTE =
  "Of the known walls the panoramas see, the share imaged under 20 px per 10 cm so far " +
  "(the paper's threshold), on the map the robots have built.";

/** new MissionPage(container, id, {onChange, tokens}); .close() when leaving the page. */
export class MissionPage {
  constructor(container, missionId, { onChange, tokens }) {
    this.container = container;
    this.id = missionId;
    this.onChange = onChange;
    this.tokens = tokens;
    this.mission = null;
    this.timers = {};
    this.gallery = new Gallery();
    this.decisions = new DecisionLog(missionId);
    this.viewer = new ViewerPanel(missionId);
    this.quality = new QualityView(missionId);
    this.qualityText = "–";
    this.pauses = { totalMs: 0, sinceMs: null };
    this.archive = new ArchiveLink(missionId);
    this.visibleTab = "panoramas";
    this.stream = new MissionEvents(missionId, {
      onEvent: (event) => this.onEvent(event),
      onState: (state, detail) => this.onStreamState(state, detail),
    });
    this.ticker = setInterval(() => this.renderProgress(), 1000);
    this.load();
  }

  async load() {
    replaceChildren(this.container, h("p", { class: "muted" }, "Loading the mission…"));
    try {
      const [mission, panoramas] = await Promise.all([
        api.mission(this.id),
        api.panoramas(this.id),
      ]);
      if (this.closed) return; // the operator left (or the page was rebuilt) meanwhile
      mission.pauses = this.pauses;
      this.mission = mission;
      this.build();
      this.gallery.setRobots(mission.robots.map((robot) => robot.name));
      this.gallery.add(panoramas);
      this.render();
      if (FINAL_STATUSES.has(mission.status)) this.archive.refreshUntilExact();
      else this.archive.refresh();
      this.refreshQuality();
      this.stream.open();
    } catch (error) {
      if (this.closed) return;
      replaceChildren(
        this.container,
        h(
          "section",
          { class: "panel" },
          h("h2", {}, `Mission ${this.id}`),
          h(
            "p",
            { class: "note", id: "mission-error" },
            error.status === 401
              ? "This server needs an API key: enter it with the API key button above."
              : error.message,
          ),
        ),
      );
    }
  }

  build() {
    const mission = this.mission;
    this.reward = new RewardView(this.id, mission.planner);
    this.title = h("h2", { id: "mission-title" });
    this.badge = h("span", { id: "mission-status", role: "status", "aria-live": "polite" });
    this.termination = h("p", { class: "termination", id: "mission-termination" });
    this.buttons = Object.keys(ACTIONS).map((action) =>
      h(
        "button",
        {
          type: "button",
          id: `action-${action}`,
          class: action === "stop" ? "danger" : action === "start" ? "primary" : "",
          onclick: () => this.act(action),
        },
        action[0].toUpperCase() + action.slice(1),
      ),
    );
    this.figures = h("dl", { class: "figures", id: "mission-figures" });
    this.robotsBody = h("tbody", {});
    this.streamState = h("span", { class: "stream-state", id: "stream-state" });
    replaceChildren(
      this.container,
      h(
        "section",
        { class: "panel mission-head", "aria-labelledby": "mission-title" },
        h(
          "div",
          { class: "mission-title-row" },
          this.title,
          this.badge,
          this.streamState,
        ),
        h(
          "p",
          { class: "muted" },
          `World ${mission.world} · planner ${mission.planner} · ` +
            `W = ${mission.panorama_width} px`,
        ),
        this.termination,
        h(
          "div",
          { class: "controls", role: "group", "aria-label": "Mission controls" },
          this.buttons,
          this.archive.element,
        ),
        this.figures,
        this.tokenNotice(),
        h(
          "div",
          { class: "table-scroll" },
          h(
            "table",
            { class: "robots", id: "robots-table" },
            h("caption", { class: "visually-hidden" }, "Robots"),
            h(
              "thead",
              {},
              h(
                "tr",
                {},
                ROBOT_COLUMNS.map((text) => h("th", { scope: "col" }, text)),
              ),
            ),
            this.robotsBody,
          ),
        ),
      ),
      h(
        "section",
        { class: "panel results" },
        tabs(
          [
            { id: "panoramas", label: "Panoramas", panel: this.gallery.element },
            { id: "decisions", label: "Decision log", panel: this.decisions.element },
            { id: "reward", label: "Reward surface", panel: this.reward.element },
            { id: "quality", label: "Image quality", panel: this.quality.element },
            { id: "viewer", label: "3D view", panel: this.viewer.element },
          ],
          { onShow: (id) => this.showTab(id) },
        ),
      ),
    );
  }

  tokenNotice() {
    const remote = (this.tokens ?? []).filter((robot) => robot.kind === "remote");
    if (remote.length === 0) return null;
    return h(
      "div",
      { class: "note tokens" },
      h("p", {}, "Robot tokens, shown only now: give each remote robot its token."),
      h(
        "ul",
        {},
        remote.map((robot) => h("li", {}, `${robot.name}: `, h("code", {}, robot.token))),
      ),
    );
  }

  showTab(id) {
    this.visibleTab = id;
    if (id === "decisions") this.decisions.refresh();
    if (id === "reward") this.reward.refresh();
    if (id === "quality") this.quality.refresh();
    if (id === "viewer") this.viewer.show();
  }

  render() {
    const mission = this.mission;
    this.title.textContent = mission.name;
    replaceChildren(this.badge, statusBadge(mission.status));
    this.termination.textContent = mission.termination ? `Ended: ${mission.termination}` : "";
    this.termination.hidden = !mission.termination;
    for (const button of this.buttons) {
      const action = button.id.replace("action-", "");
      button.disabled = !ACTIONS[action].includes(mission.status);
    }
    this.renderProgress();
    replaceChildren(this.robotsBody, mission.robots.map(robotRow));
  }

  renderProgress() {
    if (!this.mission || !this.figures) return;
    const mission = this.mission;
    const figure = (name, value, id, title) =>
      h("div", { class: "figure", title }, h("dt", {}, name), h("dd", { id }, value));
    replaceChildren(
      this.figures,
      figure("Panoramas", panoramaProgress(mission), "figure-panoramas"),
      figure("Area covered", areaCovered(mission) ?? "–", "figure-area", AREA_NOTE),
      figure("Elapsed", elapsedText(mission), "figure-elapsed", "Run time, pauses excluded"),
      figure("Known wall under 20 px", this.qualityText, "figure-quality", QUALITY_NOTE),
      figure("Shared", formatBytes(mission.bytes_shared), "figure-shared"),
    );
  }

  async act(action) {
    try {
      const result = await api.act(this.id, action);
      // A live stream brings the change itself (with its reason, in order); without one the
      // answer is all the page will hear.
      if (this.streamState?.dataset.state !== StreamState.LIVE) this.setStatus(result.status, null);
      this.later("mission", () => this.reload());
    } catch (error) {
      showError(`Could not ${action} the mission`, error);
    }
  }

  setStatus(status, reason) {
    if (!this.mission) return;
    const newReason = Boolean(reason) && this.mission.termination !== reason;
    if (this.mission.status === status && !newReason) return;
    this.mission.status = status;
    if (reason) this.mission.termination = reason;
    this.render();
    this.onChange(this.mission);
  }

  onEvent(event) {
    const data = event.data ?? {};
    switch (event.type) {
      case "status":
        this.pauses = notePause(this.pauses, data.status, event.time);
        if (this.mission) this.mission.pauses = this.pauses;
        this.setStatus(data.status, data.reason);
        this.later("mission", () => this.reload());
        if (FINAL_STATUSES.has(data.status)) {
          this.later("archive-final", () => this.archive.refreshUntilExact(), 1000);
        }
        break;
      case "panorama":
        this.addPanorama(data);
        break;
      case "decision":
        if (this.visibleTab === "decisions") {
          this.later("decisions", () => this.decisions.refresh());
        }
        break;
      case "pose":
        this.movedRobot(data);
        break;
      default:
        this.later("mission", () => this.reload());
    }
  }

  addPanorama(panorama) {
    if (this.gallery.ids.has(panorama.id)) return;
    this.gallery.add([panorama]);
    const robot = this.mission.robots.find((r) => r.name === panorama.robot);
    if (robot) {
      robot.panoramas += 1;
      robot.pose = { x: panorama.x, y: panorama.y, yaw: panorama.yaw };
    }
    this.mission.panorama_count = Math.max(this.mission.panorama_count + 1, this.gallery.ids.size);
    this.render();
    this.onChange(this.mission);
    if (this.visibleTab === "reward") this.later("reward", () => this.reward.refresh(), 1500);
    this.later("mission", () => this.reload(), 1000);
    // Live figures: the quality map within a second of the panorama, the archive's size.
    this.later("quality", () => this.refreshQuality(), 150);
    this.later("archive", () => this.archive.refresh(), 1000);
  }

  async refreshQuality() {
    try {
      const { text } = await qualityFigure(this.id);
      if (this.closed) return;
      this.qualityText = text;
      this.renderProgress();
      if (this.visibleTab === "quality") await this.quality.refresh();
      performance.mark(`vantage:quality-${this.gallery.ids.size}`);
    } catch {
      // Before the first panorama there is nothing to show; the figure stays "–".
    }
  }

  movedRobot(pose) {
    const robot = this.mission.robots.find((r) => r.name === pose.robot);
    if (!robot) return;
    robot.pose = { x: pose.x, y: pose.y, yaw: pose.yaw };
    const redraw = () => replaceChildren(this.robotsBody, this.mission.robots.map(robotRow));
    this.later("robots", redraw, 100);
  }

  async reload() {
    try {
      const mission = await api.mission(this.id);
      if (this.closed) return;
      mission.panorama_count = Math.max(mission.panorama_count, this.gallery.ids.size);
      mission.pauses = this.pauses;
      this.mission = mission;
      this.render();
      this.onChange(mission);
    } catch (error) {
      showError("Could not refresh the mission", error);
    }
  }

  onStreamState(state, detail) {
    if (!this.streamState) return;
    const text = {
      [StreamState.CONNECTING]: "connecting…",
      [StreamState.LIVE]: "live",
      [StreamState.WAITING]: `connection lost, retrying in ${seconds(detail.delayMs)} s`,
      [StreamState.UNAUTHORIZED]: "needs the API key",
      [StreamState.CLOSED]: detail.reason ? `closed: ${detail.reason}` : "closed",
    }[state];
    this.streamState.textContent = text;
    this.streamState.dataset.state = state;
    if (state === StreamState.LIVE && this.wasLost) {
      this.wasLost = false;
      showInfo("Live updates are back.");
      this.reload();
    }
    if (state === StreamState.WAITING) this.wasLost = true;
    if (state === StreamState.UNAUTHORIZED) this.onChange(this.mission, { unauthorized: true });
  }

  /** Run fn once after delayMs, however often it is asked for meanwhile. */
  later(name, fn, delayMs = REFRESH_DELAY_MS) {
    if (this.timers[name]) return;
    this.timers[name] = setTimeout(() => {
      delete this.timers[name];
      fn();
    }, delayMs);
  }

  /** Reconnect the event stream (after a new API key). */
  retryStream() {
    this.stream.retry();
  }

  close() {
    this.closed = true;
    this.stream.close();
    clearInterval(this.ticker);
    clearTimeout(this.archive.timer);
    for (const timer of Object.values(this.timers)) clearTimeout(timer);
  }
}

function seconds(ms) {
  return ((ms ?? 0) / 1000).toFixed(1);
}

function degrees(radians) {
  return ((radians * 180) / Math.PI).toFixed(0);
}

function robotRow(robot) {
  const travelled = robot.travelled_m?.toFixed(1);
  const pose = robot.pose
    ? `${formatNumber(robot.pose.x)}, ${formatNumber(robot.pose.y)}, ${degrees(robot.pose.yaw)}°`
    : "–";
  const goal = robot.goal ? robot.goal.map((m) => formatNumber(m)).join(", ") : "–";
  return h(
    "tr",
    { dataset: { robot: robot.name } },
    h("th", { scope: "row" }, robot.name),
    h("td", {}, robot.kind),
    h("td", {}, robot.state),
    h("td", {}, pose),
    h("td", {}, goal),
    h("td", { class: "number" }, String(robot.panoramas)),
    h("td", { class: "number" }, robot.travelled_m === undefined ? "–" : `${travelled} m`),
  );
}
