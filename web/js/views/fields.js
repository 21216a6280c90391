// Form building blocks shared by the forms.

import { h } from "../dom.js";

/** A labelled control: <div class=field><label for=id>text</label> control</div>. */
export function field(text, control) {
  return h("div", { class: "field" }, h("label", { for: control.id }, text), control);
}
