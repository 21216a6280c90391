// Accessible tabs (WAI-ARIA tabs pattern): arrow keys, Home and End move between tabs.

import { h } from "../dom.js";

/**
 * tabs([{id, label, panel}], {onShow}) -> element. Panels are plain elements; onShow(id) runs
 * whenever a tab is shown (the first time included), so views can load lazily.
 */
export function tabs(entries, { onShow }) {
  const buttons = entries.map((entry, index) =>
    h(
      "button",
      {
        type: "button",
        role: "tab",
        id: `tab-${entry.id}`,
        "aria-controls": `panel-${entry.id}`,
        "aria-selected": String(index === 0),
        tabindex: index === 0 ? "0" : "-1",
        onclick: () => select(index),
        onkeydown: (event) => keyed(event, index),
      },
      entry.label,
    ),
  );
  const panels = entries.map((entry, index) => {
    Object.assign(entry.panel, { id: `panel-${entry.id}`, hidden: index !== 0 });
    entry.panel.setAttribute("role", "tabpanel");
    entry.panel.setAttribute("aria-labelledby", `tab-${entry.id}`);
    entry.panel.setAttribute("tabindex", "0");
    return entry.panel;
  });

  function select(index, focus = false) {
    buttons.forEach((button, i) => {
      button.setAttribute("aria-selected", String(i === index));
      button.tabIndex = i === index ? 0 : -1;
      panels[i].hidden = i !== index;
    });
    if (focus) buttons[index].focus();
    onShow(entries[index].id);
  }

  function keyed(event, index) {
    const last = entries.length - 1;
    const target = {
      ArrowRight: index === last ? 0 : index + 1,
      ArrowLeft: index === 0 ? last : index - 1,
      Home: 0,
      End: last,
    }[event.key];
    if (target === undefined) return;
    event.preventDefault();
    select(target, true);
  }

  const element = h(
    "div",
    { class: "tabs" },
    h("div", { role: "tablist", "aria-label": "Mission results", class: "tab-list" }, buttons),
    panels,
  );
  queueMicrotask(() => onShow(entries[0].id));
  return element;
}
