// The console's entry point: routes (#/, #/new, #/missions/<id>), the mission list, the API key.

import { api, needsKey, onUnauthorized } from "./api.js";
import { byId, h, replaceChildren } from "./dom.js";
import { askForApiKey, installKeyDialog } from "./key-dialog.js";
import { clearErrors, showError } from "./notices.js";
import { MissionForm } from "./views/mission-form.js";
import { renderMissionList } from "./views/mission-list.js";
import { MissionPage } from "./views/mission-page.js";

const LIST_REFRESH_MS = 3000;

const state = {
  missions: [],
  page: null,
  selectedId: null,
  createdTokens: new Map(),
  listTimer: null,
};

function route() {
  const hash = window.location.hash || "#/";
  const content = byId("content");
  state.page?.close?.();
  state.page = null;
  clearErrors(); // a failure on the last page (a 422 from the form) is not this page's
  state.selectedId = null;
  const missionMatch = hash.match(/^#\/missions\/(\d+)$/);
  if (missionMatch) {
    const id = Number(missionMatch[1]);
    state.selectedId = id;
    state.page = new MissionPage(content, id, {
      onChange: missionChanged,
      tokens: state.createdTokens.get(id),
    });
    state.createdTokens.delete(id);
  } else if (hash === "#/new") {
    state.page = new MissionForm(content, {
      onCreated(mission) {
        state.createdTokens.set(mission.id, mission.robots);
        refreshMissions();
        window.location.hash = `#/missions/${mission.id}`;
      },
    });
  } else {
    replaceChildren(content, welcome());
  }
  renderMissionList(byId("mission-list"), state.missions, state.selectedId);
  document.title = titleFor(hash);
}

function titleFor(hash) {
  if (hash === "#/new") return "New mission · Vantage";
  if (hash.startsWith("#/missions/")) return `Mission ${hash.split("/")[2]} · Vantage`;
  return "Vantage mission console";
}

function onWelcome() {
  return !window.location.hash || window.location.hash === "#/";
}

/** The screen for a visitor without the key: nothing of the missions, and a way in. */
function keyScreen() {
  return h(
    "section",
    { class: "panel welcome key-screen", id: "key-screen" },
    h("h2", {}, "This server needs an API key"),
    h(
      "p",
      {},
      "Missions, maps and the 3D view are shown only with the server's key " +
        "(VANTAGE_API_KEY). Ask the server's operator for it.",
    ),
    h(
      "button",
      {
        type: "button",
        class: "primary",
        id: "key-screen-button",
        onclick: () => askForApiKey(null, { force: true }),
      },
      "Enter the API key",
    ),
  );
}

function welcome() {
  if (needsKey()) return keyScreen();
  const running = state.missions.filter((m) => m.status === "running").length;
  return h(
    "section",
    { class: "panel welcome", id: "welcome" },
    h("h2", {}, "Welcome"),
    h(
      "p",
      {},
      state.missions.length
        ? `${running ? `${running} running now. ` : ""}` +
            "Choose a mission on the left to follow it live, or create a new one."
        : "There are no missions yet. ",
      state.missions.length ? null : h("a", { href: "#/new" }, "Create the first mission."),
    ),
  );
}

/** A mission page saw a change (status, panorama): update its entry in the list at once. */
function missionChanged(mission, { unauthorized } = {}) {
  if (unauthorized) {
    askForApiKey("the event stream needs the API key").then((entered) => {
      if (entered) state.page?.retryStream?.();
    });
    return;
  }
  const index = state.missions.findIndex((m) => m.id === mission.id);
  if (index >= 0) state.missions[index] = { ...state.missions[index], ...mission };
  else state.missions.push(mission);
  renderMissionList(byId("mission-list"), state.missions, state.selectedId);
}

async function refreshMissions() {
  clearTimeout(state.listTimer);
  try {
    state.missions = await api.missions();
    renderMissionList(byId("mission-list"), state.missions, state.selectedId);
    if (!state.listedOnce) performance.mark("vantage:missions-listed"); // server/bench/console.py
    setServerState("connected", "Server connected");
    if (onWelcome()) replaceChildren(byId("content"), welcome()); // counts stay current
    state.listedOnce = true;
  } catch (error) {
    if (error.status === 401) {
      setServerState("locked", "This server needs an API key");
      replaceChildren(
        byId("mission-list"),
        h("li", { class: "muted", id: "mission-list-locked" }, "Enter the API key to list missions."),
      );
      if (onWelcome()) replaceChildren(byId("content"), keyScreen());
    } else {
      setServerState("error", `Server: ${error.message}`);
    }
  } finally {
    state.listTimer = setTimeout(refreshMissions, LIST_REFRESH_MS);
  }
}

function setServerState(kind, text) {
  const element = byId("server-state");
  element.textContent = text;
  element.dataset.state = kind;
}

function main() {
  onUnauthorized((message) => askForApiKey(message));
  installKeyDialog(() => {
    clearErrors();
    refreshMissions();
    route();
  });
  window.addEventListener("hashchange", route);
  window.addEventListener("unhandledrejection", (event) => {
    showError("Unexpected error", event.reason);
  });
  route();
  refreshMissions();
}

main();
