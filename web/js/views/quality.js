// The live image-quality map: each known wall by the best image any panorama gave it so far.

import { api, imageSource, paths } from "../api.js";
import { h, replaceChildren } from "../dom.js";
import { croppedCanvas, interestingRegion, unlikeCorner } from "../image-crop.js";
import { legend, QUALITY } from "./legend.js";

export class QualityView {
  constructor(missionId) {
    this.missionId = missionId;
    this.image = h("img", { id: "quality-source", alt: "", hidden: true });
    this.view = h("div", { class: "quality-view", id: "quality-view" });
    this.note = h("p", { class: "muted", "aria-live": "polite" }, "Loading the quality map…");
    this.url = null;
    this.element = h(
      "div",
      { class: "quality-panel" },
      h(
        "p",
        { class: "muted" },
        "Pixels per 10 cm of wall in the best panorama so far (the paper's metric, on the " +
          "map the robots have built, no ground truth). Dark cells are known walls with no " +
          "face seen yet from the free side.",
      ),
      legend(QUALITY, { id: "quality-legend", label: "Wall image quality" }),
      this.note,
      this.view,
      this.image,
    );
  }

  async refresh() {
    try {
      const { url, response } = await imageSource(paths.quality(this.missionId));
      if (this.url) URL.revokeObjectURL(this.url);
      this.url = url;
      this.image.src = url;
      await this.image.decode();
      const region = interestingRegion(this.image, unlikeCorner);
      const canvas = croppedCanvas(this.image, region);
      canvas.className = "quality-image";
      canvas.id = "quality-image";
      canvas.setAttribute("role", "img");
      canvas.setAttribute("aria-label", "Image quality of the known walls");
      replaceChildren(this.view, canvas);
      const panoramas = response.headers.get("X-Panoramas");
      this.note.textContent = `After ${panoramas} panoramas; as of ${new Date().toLocaleTimeString()}.`;
      this.view.dataset.panoramas = panoramas;
    } catch (error) {
      replaceChildren(this.view);
      this.note.textContent = `No quality map yet: ${error.message}`;
    }
  }
}

/** The live figure: "12.3 %" of known wall under 20 px (of the segments seen), or "–". */
export async function qualityFigure(missionId) {
  const q = await api.quality(missionId);
  if (q.share_seen_under_threshold === null) return { text: "–", summary: q };
  return { text: `${(100 * q.share_seen_under_threshold).toFixed(1)} %`, summary: q };
}
