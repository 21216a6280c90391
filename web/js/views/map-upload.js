// Upload a ROS map (map_server YAML + PGM/PNG image) from the new-mission form.

import { api } from "../api.js";
import { h } from "../dom.js";
import { showError, showInfo } from "../notices.js";
import { field } from "./fields.js";

/** new MapUpload({onUploaded}); .element is a <details> box; onUploaded(name) after a 201. */
export class MapUpload {
  constructor({ onUploaded }) {
    this.onUploaded = onUploaded;
    this.name = h("input", { id: "upload-name", autocomplete: "off" });
    this.yaml = h("input", { id: "upload-yaml", type: "file", accept: ".yaml,.yml" });
    this.image = h("input", { id: "upload-image", type: "file", accept: ".pgm,.png,image/*" });
    for (const input of [this.yaml, this.image]) {
      input.addEventListener("change", () => this.suggestName(input.files[0]));
    }
    this.button = h(
      "button",
      { type: "button", id: "upload-map", onclick: () => this.upload() },
      "Upload map",
    );
    this.element = h(
      "details",
      { class: "upload", id: "upload-box" },
      h("summary", {}, "Upload a ROS map (map_server YAML + image)"),
      field("Map name", this.name),
      field("YAML file", this.yaml),
      field("Image file (PGM or PNG)", this.image),
      this.button,
    );
  }

  /** The first file chosen names the map, unless a name was typed. */
  suggestName(file) {
    if (file && !this.name.value) this.name.value = file.name.replace(/\.[^.]+$/, "");
  }

  async upload() {
    const name = this.name.value.trim();
    const yamlFile = this.yaml.files[0];
    const imageFile = this.image.files[0];
    if (!name || !yamlFile || !imageFile) {
      showError("Upload", new Error("give a map name, a YAML file and an image file"));
      return;
    }
    this.button.disabled = true;
    try {
      const uploaded = await api.uploadMap(name, yamlFile, imageFile);
      showInfo(`Map ${uploaded.name} uploaded: ${uploaded.cols} × ${uploaded.rows} cells.`);
      await this.onUploaded(uploaded.name);
    } catch (error) {
      showError("The map upload failed", error);
    } finally {
      this.button.disabled = false;
    }
  }
}
