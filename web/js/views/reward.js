// The reward surface: the server's heat map of candidate rewards on the angle or occupancy grid.

import { imageSource, paths } from "../api.js";
import { h, replaceChildren } from "../dom.js";
import { croppedCanvas, interestingRegion, unlikeCorner } from "../image-crop.js";

export class RewardView {
  constructor(missionId, planner) {
    this.missionId = missionId;
    this.grid = h(
      "select",
      { id: "reward-grid", onchange: () => this.refresh() },
      h("option", { value: "angle", selected: planner !== "occupancy" }, "angle grid"),
      h("option", { value: "occupancy", selected: planner === "occupancy" }, "occupancy grid"),
    );
    // The server's PNG (whole map) is kept as the source; the page shows its explored part.
    this.image = h("img", { id: "reward-image", alt: "", hidden: true });
    this.view = h("div", { class: "reward-view", id: "reward-view" });
    this.note = h("p", { class: "muted", "aria-live": "polite" }, "Loading the reward surface…");
    this.url = null;
    this.element = h(
      "div",
      { class: "reward-panel" },
      h(
        "div",
        { class: "toolbar" },
        h("label", { for: "reward-grid" }, "Grid"),
        this.grid,
        h("button", { type: "button", class: "ghost", onclick: () => this.refresh() }, "Refresh"),
      ),
      this.note,
      this.view,
      this.image,
    );
  }

  async refresh() {
    const grid = this.grid.value;
    try {
      const { url, response } = await imageSource(paths.reward(this.missionId, grid));
      if (this.url) URL.revokeObjectURL(this.url);
      this.url = url;
      this.image.src = url;
      await this.image.decode();
      const region = interestingRegion(this.image, unlikeCorner);
      const canvas = croppedCanvas(this.image, region);
      canvas.className = "reward-image";
      canvas.setAttribute("role", "img");
      canvas.setAttribute("aria-label", `Reward surface on the ${grid} grid`);
      replaceChildren(this.view, canvas);
      this.note.textContent = legend(grid, response.headers, region, this.image);
    } catch (error) {
      replaceChildren(this.view);
      this.note.textContent = `No reward surface yet: ${error.message}`;
    }
  }
}

function legend(grid, headers, region, image) {
  const max = Number.parseFloat(headers.get("X-Reward-Max"));
  const candidates = headers.get("X-Reward-Candidates");
  const panoramas = headers.get("X-Panoramas");
  const scale = Number.isFinite(max)
    ? `blue 0 to red ${max.toFixed(0)} nats`
    : "blue low, red high";
  const counts = [
    candidates ? `${candidates} candidate poses` : null,
    panoramas ? `after ${panoramas} panoramas` : null,
  ].filter(Boolean);
  const time = new Date().toLocaleTimeString();
  const cropped = region.width < image.naturalWidth || region.height < image.naturalHeight;
  if (cropped) counts.push("cropped to the explored part");
  const details = counts.map((text) => `, ${text}`).join("");
  return `CSQMI reward on the ${grid} grid (${scale})${details}; as of ${time}.`;
}
