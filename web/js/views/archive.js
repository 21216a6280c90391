// The archive download (a streamed zip) with its live size, and its optional extras.

import { api, apiKey, paths } from "../api.js";
import { h } from "../dom.js";
import { formatBytes } from "../format.js";

const EXTRAS = [
  ["mcap", "MCAP (ROS 2)"],
  ["e57", "E57 point cloud"],
];

export class ArchiveLink {
  constructor(missionId) {
    this.missionId = missionId;
    this.size = h("span", { class: "archive-size", id: "archive-size" });
    this.link = h(
      "a",
      {
        class: "button",
        id: "archive-link",
        href: paths.archive(missionId),
        download: `mission-${missionId}.zip`,
        onclick: () => this.clicked(),
      },
      "Download archive ",
      this.size,
    );
    this.extras = EXTRAS.map(([value, label]) =>
      h(
        "label",
        { class: "inline" },
        h("input", {
          type: "checkbox",
          id: `archive-include-${value}`,
          value,
          onchange: () => {
            this.clicked();
            this.refresh();
          },
        }),
        ` ${label}`,
      ),
    );
    this.element = h(
      "span",
      { class: "download-extras" },
      this.link,
      h("span", { class: "muted" }, "add:"),
      this.extras,
    );
  }

  /** The size, with the extras ticked, as the server counts it now; the page calls this
   * after each panorama. Resolves to whether the size is exact. */
  async refresh() {
    try {
      const include = this.included().map((box) => box.value);
      const { bytes, exact } = await api.archiveSize(this.missionId, include);
      this.size.textContent = `(${exact ? "" : "about "}${formatBytes(bytes)})`;
      this.link.dataset.bytes = bytes;
      this.link.dataset.exact = String(exact);
      return exact;
    } catch {
      this.size.textContent = "";
      return false;
    }
  }

  /** After the mission's end: ask until the server has counted the archive exactly. */
  async refreshUntilExact(tries = 20, delayMs = 1500) {
    clearTimeout(this.timer);
    if ((await this.refresh()) || tries <= 1) return;
    this.timer = setTimeout(() => this.refreshUntilExact(tries - 1, delayMs), delayMs);
  }

  included() {
    return this.extras.map((label) => label.querySelector("input")).filter((box) => box.checked);
  }

  /** The link's URL: the extras ticked (?include=mcap,e57) and, with a key kept in this tab
   * (not only as the cookie), ?access_token= since a plain link cannot send the header. */
  clicked() {
    const key = apiKey();
    const url = new URL(
      paths.archive(this.missionId, this.included().map((box) => box.value)),
      window.location.href,
    );
    if (key) url.searchParams.set("access_token", key);
    this.link.href = url.pathname + url.search;
  }
}
