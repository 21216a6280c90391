// The map preview of the new-mission form: shows robot starts and places one on a click.

import { imageSource, paths } from "../api.js";
import { h } from "../dom.js";
import { interestingRegion } from "../image-crop.js";
import { pixelFromWorld, previewFrame, worldFromPixel } from "../map-frame.js";

const CANVAS_TARGET_PX = 640;
const ROBOT_COLOURS = ["#e4572e", "#2e86ab", "#76b041", "#a23b72", "#f1a208", "#5d2e8c"];
const ROBOT_RADIUS_M = 0.3;
const FREE_LEVEL = 160; // preview pixels brighter than this are free space
const VIEW_MARGIN = 0.06; // of the free region's size, around it

export function robotColour(index) {
  return ROBOT_COLOURS[index % ROBOT_COLOURS.length];
}

/**
 * new MapPicker({onPick}); .element goes in the page; .load(world) fetches the preview;
 * .draw(starts, defaults) marks [{label, colour, xy, active}] and the world's default starts.
 * onPick([x, y]) is called with metres when the map is clicked; with the keyboard, Enter
 * places the start at the view's centre and the arrows call onNudge([dx, dy]) in metres.
 */
export class MapPicker {
  constructor({ onPick, onNudge }) {
    this.onPick = onPick;
    this.onNudge = onNudge;
    this.frame = null;
    this.image = null;
    this.starts = [];
    this.defaults = [];
    this.canvas = h("canvas", {
      class: "map-canvas",
      role: "img",
      "aria-label":
        "Map preview: click to place the selected robot's start; or Enter, then the arrow keys " +
        "(Shift for 1 m steps)",
      tabindex: "0",
      hidden: true,
      onclick: (event) => this.clicked(event),
      onkeydown: (event) => this.keyed(event),
    });
    this.note = h("p", { class: "muted map-note" }, "Choose a world to see its map.");
    this.readout = h("p", { class: "map-readout muted", "aria-live": "polite" });
    this.element = h(
      "figure",
      { class: "map-picker" },
      this.canvas,
      h("figcaption", {}, this.note, this.readout),
    );
    this.canvas.addEventListener("mousemove", (event) => this.hover(event));
  }

  async load(world) {
    this.frame = null;
    this.image = null;
    this.canvas.hidden = true;
    this.world = world;
    if (!world) return;
    this.note.textContent = `Loading the map of ${world.name}…`;
    try {
      const { url, response } = await imageSource(paths.worldPreview(world.name));
      const image = await loadImage(url);
      if (this.world !== world) return;
      this.image = image;
      this.frame = previewFrame(
        world,
        image.naturalWidth,
        image.naturalHeight,
        response.headers.get("X-Pixel-Metres"),
      );
      this.view = interestingRegion(image, (r) => r > FREE_LEVEL, VIEW_MARGIN);
      Object.assign(this.canvas.dataset, {
        viewX: this.view.x,
        viewY: this.view.y,
        viewWidth: this.view.width,
        viewHeight: this.view.height,
      });
      const longest = Math.max(this.view.width, this.view.height);
      const scale = Math.max(1, Math.ceil(CANVAS_TARGET_PX / longest));
      this.canvas.width = this.view.width * scale;
      this.canvas.height = this.view.height * scale;
      this.canvas.hidden = false;
      const metres = (cells) => (cells * world.resolution_m).toFixed(1);
      this.note.textContent =
        `${world.name}: ${metres(world.cols)} × ${metres(world.rows)} m. ` +
        (world.starts.length
          ? ""
          : "It has no default start: place a robot, and the blank ones are set beside it. ") +
        "Select a robot's “Place on map”, then click the map.";
      this.redraw();
    } catch (error) {
      if (this.world !== world) return;
      this.note.textContent =
        `No map preview (${error.message}). Type starts in metres, ` +
        "or leave them blank for the world's default starts.";
    }
  }

  draw(starts, defaults) {
    this.starts = starts;
    this.defaults = defaults;
    this.redraw();
  }

  redraw() {
    if (!this.frame) return;
    const context = this.canvas.getContext("2d");
    const view = this.view;
    const scale = this.canvas.width / view.width;
    context.imageSmoothingEnabled = false;
    const { width, height } = this.canvas;
    context.drawImage(this.image, view.x, view.y, view.width, view.height, 0, 0, width, height);
    const toCanvas = (xy) => {
      const [u, v] = pixelFromWorld(this.frame, xy[0], xy[1]);
      return [(u - view.x) * scale, (v - view.y) * scale];
    };
    // Canvas pixels per CSS pixel: markers and numbers keep their on-screen size.
    const cssScale = this.canvas.width / (this.canvas.clientWidth || this.canvas.width);
    const radiusPx = Math.max(9 * cssScale, (ROBOT_RADIUS_M / this.frame.metresPerPixel) * scale);
    for (const xy of this.defaults) {
      const [cx, cy] = toCanvas(xy);
      context.setLineDash([3 * cssScale, 3 * cssScale]);
      context.strokeStyle = "#333";
      context.lineWidth = 1.5 * cssScale;
      circle(context, cx, cy, radiusPx);
      context.stroke();
    }
    context.setLineDash([]);
    context.textAlign = "center";
    context.textBaseline = "middle";
    context.font = `700 ${Math.round(11 * cssScale)}px system-ui, sans-serif`;
    this.starts.forEach((start, index) => {
      if (!start.xy) return;
      const [cx, cy] = toCanvas(start.xy);
      context.fillStyle = start.colour;
      context.strokeStyle = start.active ? "#000" : "#fff";
      context.lineWidth = (start.active ? 3 : 2) * cssScale;
      circle(context, cx, cy, radiusPx);
      context.fill();
      context.stroke();
      context.fillStyle = "#fff";
      context.fillText(String(index + 1), cx, cy + 0.5 * cssScale);
    });
  }

  metresAt(event) {
    const rect = this.canvas.getBoundingClientRect();
    const u = this.view.x + ((event.clientX - rect.left) / rect.width) * this.view.width;
    const v = this.view.y + ((event.clientY - rect.top) / rect.height) * this.view.height;
    return worldFromPixel(this.frame, u, v);
  }

  clicked(event) {
    if (!this.frame) return;
    this.onPick(this.metresAt(event).map((m) => Math.round(m * 100) / 100));
  }

  keyed(event) {
    if (!this.frame) return;
    const step = event.shiftKey ? 1 : 0.1;
    const moves = {
      ArrowLeft: [-step, 0],
      ArrowRight: [step, 0],
      ArrowUp: [0, step],
      ArrowDown: [0, -step],
    };
    if (moves[event.key]) {
      event.preventDefault();
      this.onNudge(moves[event.key]);
    } else if (event.key === "Enter" || event.key === " ") {
      event.preventDefault();
      const { x, y, width, height } = this.view;
      const centre = worldFromPixel(this.frame, x + width / 2, y + height / 2);
      this.onPick(centre.map((m) => Math.round(m * 100) / 100));
    }
  }

  hover(event) {
    if (!this.frame) return;
    const [x, y] = this.metresAt(event);
    this.readout.textContent = `x ${x.toFixed(2)} m, y ${y.toFixed(2)} m`;
  }
}

function circle(context, x, y, radius) {
  context.beginPath();
  context.arc(x, y, radius, 0, 2 * Math.PI);
}

function loadImage(url) {
  return new Promise((resolve, reject) => {
    const image = new Image();
    image.onload = () => resolve(image);
    image.onerror = () => reject(new Error("the preview is not an image"));
    image.src = url;
  });
}
