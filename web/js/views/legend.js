// Colour keys of the map layers, the same colours as the server draws them.

import { h } from "../dom.js";

/** Seen from the east, north, west, south: server/viewer/layers.py DIRECTION_COLORS. */
export const DIRECTIONS = [
  ["E", "rgb(230, 60, 50)", "seen from the east"],
  ["N", "rgb(60, 190, 70)", "seen from the north"],
  ["W", "rgb(50, 110, 235)", "seen from the west"],
  ["S", "rgb(245, 200, 30)", "seen from the south"],
];

/** server/missions/quality_map.py: LOW_RGB, GOOD_RGB, UNSEEN_RGB. */
export const QUALITY = [
  ["under", "rgb(220, 40, 40)", "under 20 px per 10 cm"],
  ["good", "rgb(40, 170, 70)", "20 px or more"],
  ["unseen", "rgb(150, 150, 150)", "not seen by any panorama"],
];

export function legend(entries, { id, label }) {
  return h(
    "ul",
    { class: "legend", id, "aria-label": label },
    entries.map(([key, colour, text]) =>
      h(
        "li",
        { dataset: { key } },
        h("span", { class: "swatch", style: `background:${colour}`, "aria-hidden": "true" }),
        key.length === 1 ? `${key}: ${text}` : text,
      ),
    ),
  );
}
