// The archive download (a streamed zip) with its size.

import { api, apiKey, paths, send } from "../api.js";
import { h } from "../dom.js";
import { formatBytes } from "../format.js";
import { showError } from "../notices.js";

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
        onclick: (event) => this.clicked(event),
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

  /** With an API key the browser cannot add the header to a plain link: fetch, then save. */
  async clicked(event) {
    if (!apiKey()) return;
    event.preventDefault();
    try {
      const blob = await (await send(paths.archive(this.missionId))).blob();
      const url = URL.createObjectURL(blob);
      const save = h("a", { href: url, download: `mission-${this.missionId}.zip` });
      document.body.append(save);
      save.click();
      save.remove();
      setTimeout(() => URL.revokeObjectURL(url), 60_000);
    } catch (error) {
      showError("The archive download failed", error);
    }
  }
}
