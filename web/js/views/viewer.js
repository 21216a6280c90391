// The embedded viser 3D view of this page's mission, through the API's /viewer/ proxy.

import { api, paths } from "../api.js";
import { h, replaceChildren } from "../dom.js";
import { DIRECTIONS, legend, QUALITY } from "./legend.js";

export class ViewerPanel {
  constructor(missionId) {
    this.missionId = missionId;
    this.element = h("div", { class: "viewer-panel" }, h("p", { class: "muted" }, "Loading…"));
    this.loaded = false;
  }

  async show() {
    if (this.loaded) return;
    this.loaded = true;
    let info;
    try {
      info = await api.viewer();
    } catch (error) {
      this.loaded = false;
      const text = `Could not ask the server about its 3D viewer: ${error.message}`;
      replaceChildren(this.element, note(text));
      return;
    }
    if (!info.enabled) {
      replaceChildren(
        this.element,
        note(
          "The 3D viewer is off on this server. Start the server with VANTAGE_ENABLE_VISER=1 " +
            "to see the robots, maps and panoramas in 3D here.",
        ),
      );
      return;
    }
    // Same origin as the console: the key cookie opens it, and the frame's URL names the
    // mission, so this view shows this page's mission whatever other viewers show.
    const url = paths.viewer(this.missionId);
    replaceChildren(
      this.element,
      h(
        "p",
        { class: "muted" },
        `Live 3D view of mission ${this.missionId} (viser; its panel is folded at the top ` +
          "right, with the wall colour toggle). ",
        h("a", { href: url, target: "_blank", rel: "noopener" }, "Open it in its own tab"),
        ".",
      ),
      h("p", { class: "legend-title" }, "Wall colours, seen directions (the default):"),
      legend(DIRECTIONS, { id: "viewer-legend-directions", label: "Seen directions" }),
      h("p", { class: "legend-title" }, "Wall colours, best image resolution so far:"),
      legend(QUALITY, { id: "viewer-legend-quality", label: "Best image resolution" }),
      h("iframe", {
        class: "viewer-frame",
        id: "viewer-frame",
        src: url,
        title: `3D view of mission ${this.missionId} (viser)`,
      }),
    );
  }
}

function note(text) {
  return h("p", { class: "note", role: "note" }, text);
}
