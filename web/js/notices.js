// Messages for the operator: errors in words (from the API's {"detail"}) and short confirmations.

import { byId, h } from "./dom.js";

const INFO_SECONDS = 6;

/** Show an error message until the operator dismisses it (or the same message replaces it). */
export function showError(what, error) {
  const detail = error instanceof Error ? error.message : String(error);
  return notice("error", what ? `${what}: ${detail}` : detail);
}

export function showInfo(text) {
  const element = notice("info", text);
  setTimeout(() => element.remove(), INFO_SECONDS * 1000);
  return element;
}

function notice(kind, text) {
  const list = byId("notices");
  for (const old of list.querySelectorAll(".notice")) {
    if (old.dataset.text === text) old.remove();
  }
  const element = h(
    "div",
    { class: `notice ${kind}`, dataset: { text } },
    h("span", { class: "notice-text" }, text),
    h(
      "button",
      {
        type: "button",
        class: "ghost small",
        "aria-label": "Dismiss message",
        onclick: () => element.remove(),
      },
      "×",
    ),
  );
  list.append(element);
  return element;
}

export function clearErrors() {
  for (const element of byId("notices").querySelectorAll(".notice.error")) element.remove();
}
