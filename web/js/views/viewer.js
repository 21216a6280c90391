// The embedded viser 3D view, when the server runs one (GET /api/viewer).

import { api } from "../api.js";
import { h, replaceChildren } from "../dom.js";

export class ViewerPanel {
  constructor() {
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
            "(and --viser-port) to see the robots, maps and panoramas in 3D here.",
        ),
      );
      return;
    }
    if (!info.port) {
      const text = "The 3D viewer is on, but the server did not report its port.";
      replaceChildren(this.element, note(text));
      return;
    }
    const url = `http://${window.location.hostname}:${info.port}/`;
    replaceChildren(
      this.element,
      h(
        "p",
        { class: "muted" },
        "Live 3D view (viser). ",
        h("a", { href: url, target: "_blank", rel: "noopener" }, "Open it in its own tab"),
        ".",
      ),
      h("iframe", {
        class: "viewer-frame",
        id: "viewer-frame",
        src: url,
        title: "3D mission viewer (viser)",
      }),
    );
  }
}

function note(text) {
  return h("p", { class: "note", role: "note" }, text);
}
