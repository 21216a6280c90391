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
  listedOnce: false,
};

/** The page an address names: {page: "welcome" | "new" | "mission" | "unknown", id?, missing?}. */
function pageOf(hash) {
  if (hash === "" || hash === "#/") return { page: "welcome" };
  if (hash === "#/new") return { page: "new" };
  const mission = hash.match(/^#\/missions\/(.*)$/);
  if (!mission) return { page: "unknown" };
  const id = /^\d+$/.test(mission[1]) ? Number(mission[1]) : NaN;
  // A mission id is a whole number; a larger one than JavaScript counts exactly is no id.
  return Number.isSafeInteger(id)
    ? { page: "mission", id }
    : { page: "unknown", missing: mission[1] };
}

function route() {
  const hash = window.location.hash;
  const where = pageOf(hash);
  const content = byId("content");
  state.page?.close?.();
  state.page = null;
  clearErrors(); // a failure on the last page (a 422 from the form) is not this page's
  state.selectedId = null;
  if (where.page === "mission") {
    state.selectedId = where.id;
    state.page = new MissionPage(content, where.id, {
      onChange: missionChanged,
      tokens: state.createdTokens.get(where.id),
    });
    state.createdTokens.delete(where.id);
  } else if (where.page === "new") {
    state.page = new MissionForm(content, {
      onCreated(mission) {
        state.createdTokens.set(mission.id, mission.robots);
        refreshMissions();
        window.location.hash = `#/missions/${mission.id}`;
      },
    });
  } else if (where.page === "welcome") {
    replaceChildren(content, welcome());
  } else {
    replaceChildren(content, notFound(hash, where.missing));
  }
  renderMissionList(byId("mission-list"), state.missions, state.selectedId);
  document.title = titleFor(where);
}

function titleFor(where) {
  if (where.page === "new") return "New mission · Vantage";
  if (where.page === "mission") return `Mission ${where.id} · Vantage`;
  if (where.page === "unknown") return "Not found · Vantage";
  return "Vantage mission console";
}

function onWelcome() {
  return pageOf(window.location.hash).page === "welcome";
}

/** A mistyped address says what is not there; the welcome would seem to say the server
 * has no missions. missing is the text after #/missions/ that is no mission id. */
function notFound(hash, missing) {
  return h(
    "section",
    { class: "panel", id: "not-found" },
    h("h2", {}, missing === undefined ? `No such page: ${hash}` : `No mission ${missing}`),
    h(
      "p",
      {},
      missing === undefined
        ? "The console's pages are #/, #/new and the missions, #/missions/<number>. "
        : "A mission's address is #/missions/ and its number, as in the list. ",
      h("a", { href: "#/" }, "Back to the welcome page."),
    ),
  );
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
  return h(
    "section",
    { class: "panel welcome", id: "welcome" },
    h("h2", {}, "Welcome"),
    h("p", {}, welcomeText()),
  );
}

/** The welcome's words: the list's count once it has arrived (unknown before, not zero;
 * refreshMissions renders the welcome again). */
function welcomeText() {
  if (!state.listedOnce) return "Loading the missions…";
  if (state.missions.length === 0) {
    return ["There are no missions yet. ", h("a", { href: "#/new" }, "Create the first mission.")];
  }
  const running = state.missions.filter((m) => m.status === "running").length;
  return (
    `${running ? `${running} running now. ` : ""}` +
    "Choose a mission on the left to follow it live, or create a new one."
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
    state.listedOnce = true;
    setServerState("connected", "Server connected");
    if (onWelcome()) replaceChildren(byId("content"), welcome()); // counts stay current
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
