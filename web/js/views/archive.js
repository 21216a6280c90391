// The archive download (a streamed zip) with its size.

import { api, apiKey, paths } from "../api.js";
import { h } from "../dom.js";
import { formatBytes } from "../format.js";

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
    this.element = this.link;
  }

  async refresh() {
    try {
      const { bytes, exact } = await api.archiveSize(this.missionId);
      this.size.textContent = `(${exact ? "" : "about "}${formatBytes(bytes)})`;
      this.link.dataset.bytes = bytes;
    } catch {
      this.size.textContent = "";
    }
  }

  /** A plain link cannot send the header, so with an API key the link carries it (reads
   * accept ?access_token=) and the browser streams the zip to disk itself. */
  clicked() {
    const key = apiKey();
    const base = paths.archive(this.missionId);
    this.link.href = key ? `${base}?access_token=${encodeURIComponent(key)}` : base;
  }
}
