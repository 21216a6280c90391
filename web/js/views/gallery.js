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
      { class: "panorama-dialog", id: "panorama-dialog", "aria-labelledby": "panorama-dialog-title" },
      h(
        "div",
        { class: "dialog-head" },
        h("h2", { id: "panorama-dialog-title" }, "Panorama"),
        h("button", { type: "button", class: "ghost", onclick: () => this.dialog.close() }, "Close"),
      ),
      this.viewerImage,
      this.viewerCaption,
    );
    this.element = h("div", { class: "gallery-panel" }, this.empty, this.grid, this.dialog);
  }

  /** Panoramas as listed by GET /api/missions/{id}/panoramas or carried by panorama events. */
  add(panoramas) {
    for (const panorama of panoramas) {
      if (this.ids.has(panorama.id)) continue;
      this.ids.add(panorama.id);
      this.grid.append(this.thumbnail(panorama));
    }
    this.empty.hidden = this.ids.size > 0;
  }

  clear() {
    this.ids.clear();
    replaceChildren(this.grid);
    this.empty.hidden = false;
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
      { dataset: { panoramaId: panorama.id } },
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
          `${label} · (${panorama.x.toFixed(2)}, ${panorama.y.toFixed(2)}) m · ${formatDuration(time)}`,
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
