// The panorama gallery: thumbnails as they arrive, the full image in a dialog on click.

import { paths, showApiImage } from "../api.js";
import { h, replaceChildren } from "../dom.js";
import { formatDuration } from "../format.js";
import { showError } from "../notices.js";

export class Gallery {
  constructor() {
    this.ids = new Set();
    this.grid = h("ol", { class: "gallery", id: "gallery", "aria-label": "Panoramas" });
    this.empty = h("p", { class: "muted" }, "No panoramas yet.");
    this.viewerImage = h("img", { class: "panorama-full", alt: "" });
    this.viewerCaption = h("p", { class: "muted" });
    this.dialog = h(
      "dialog",
      {
        class: "panorama-dialog",
        id: "panorama-dialog",
        "aria-labelledby": "panorama-dialog-title",
      },
      h(
        "div",
        { class: "dialog-head" },
        h("h2", { id: "panorama-dialog-title" }, "Panorama"),
        h(
          "button",
          { type: "button", class: "ghost", onclick: () => this.dialog.close() },
          "Close",
        ),
      ),
      this.viewerImage,
      this.viewerCaption,
    );
    this.filter = h(
      "select",
      { id: "gallery-robot", onchange: () => this.applyFilter() },
      h("option", { value: "" }, "all robots"),
    );
    this.count = h("span", { class: "muted", id: "gallery-count", "aria-live": "polite" });
    this.element = h(
      "div",
      { class: "gallery-panel" },
      h(
        "div",
        { class: "toolbar" },
        h("label", { for: "gallery-robot" }, "Show"),
        this.filter,
        this.count,
      ),
      this.empty,
      this.grid,
      this.dialog,
    );
  }

  /** The robots the filter offers (the mission's, in order). */
  setRobots(names) {
    const current = this.filter.value;
    replaceChildren(
      this.filter,
      h("option", { value: "" }, "all robots"),
      names.map((name) => h("option", { value: name, selected: name === current }, name)),
    );
  }

  applyFilter() {
    const robot = this.filter.value;
    let shown = 0;
    for (const item of this.grid.children) {
      item.hidden = robot !== "" && item.dataset.robot !== robot;
      if (!item.hidden) shown += 1;
    }
    const total = this.ids.size;
    this.count.textContent =
      robot === "" ? `${total} panoramas` : `${shown} of ${total} panoramas (${robot})`;
  }

  /** Panoramas as listed by GET /api/missions/{id}/panoramas (oldest first) or carried by
   * panorama events; the gallery shows the newest first. */
  add(panoramas) {
    for (const panorama of panoramas) {
      if (this.ids.has(panorama.id)) continue;
      this.ids.add(panorama.id);
      this.grid.prepend(this.thumbnail(panorama));
    }
    this.empty.hidden = this.ids.size > 0;
    this.applyFilter();
  }

  clear() {
    this.ids.clear();
    replaceChildren(this.grid);
    this.empty.hidden = false;
    this.applyFilter();
  }

  thumbnail(panorama) {
    const label = `${panorama.robot} #${panorama.index}`;
    const image = h("img", {
      class: "thumbnail",
      alt: `Panorama ${label}`,
      loading: "lazy",
      width: panorama.width,
      height: panorama.height,
    });
    showApiImage(image, paths.panoramaColor(panorama.id)).catch((error) =>
      showError(`Panorama ${label}`, error),
    );
    const time = panorama.time ?? panorama.t;
    return h(
      "li",
      { dataset: { panoramaId: panorama.id, robot: panorama.robot } },
      h(
        "button",
        {
          type: "button",
          class: "thumbnail-button",
          "aria-label": `Open panorama ${label}`,
          onclick: () => this.open(panorama, label, image),
        },
        image,
        h(
          "span",
          { class: "thumbnail-caption" },
          `${label} · (${panorama.x.toFixed(2)}, ${panorama.y.toFixed(2)}) m · ` +
            formatDuration(time),
        ),
      ),
    );
  }

  open(panorama, label, thumbnail) {
    this.dialog.querySelector("h2").textContent = `Panorama ${label}`;
    this.viewerImage.src = thumbnail.src;
    this.viewerImage.alt = `Panorama ${label}, ${panorama.width} × ${panorama.height} px`;
    this.viewerCaption.textContent =
      `${panorama.width} × ${panorama.height} px, taken at x ${panorama.x.toFixed(2)} m, ` +
      `y ${panorama.y.toFixed(2)} m, yaw ${((panorama.yaw * 180) / Math.PI).toFixed(0)}°.`;
    this.dialog.showModal();
  }
}
