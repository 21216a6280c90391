// The new-mission form: world (built-in or an uploaded ROS map), planner, robots and their starts.

import { api } from "../api.js";
import { h, replaceChildren } from "../dom.js";
import { showError, showInfo } from "../notices.js";
import { field } from "./fields.js";
import { MapPicker, robotColour } from "./map-picker.js";
import { MapUpload } from "./map-upload.js";

const ROBOT_NAMES = ["alpha", "bravo", "charlie", "delta", "echo", "foxtrot", "golf", "hotel"];

/** A new row's robot: the next name, simulated, its start blank. */
function newRobot(index) {
  return { name: ROBOT_NAMES[index] ?? `robot${index + 1}`, kind: "sim", ...startOf(null) };
}

/** A robot's start fields: xy [x, y] in metres, or null for a blank (auto) start. */
function startOf(xy) {
  return { xy: xy ? [xy[0], xy[1]] : null, typed: xy ? [xy[0], xy[1]] : [null, null] };
}

/** Builds the form into container; onCreated(mission) runs after a 201. */
export class MissionForm {
  constructor(container, { onCreated }) {
    this.container = container;
    this.onCreated = onCreated;
    this.worlds = [];
    this.robots = [];
    this.activeRobot = 0;
    this.picker = new MapPicker({
      onPick: (xy) => this.placeActive(xy, { advance: true }),
      onNudge: ([dx, dy]) => this.nudgeActive(dx, dy),
    });
    this.robotsEdited = false;
    this.build();
    this.addRobot({ edited: false });
    this.activeRobot = 0;
    this.renderRobots();
    this.loadWorlds();
    this.loadPlanners();
  }

  build() {
    this.worldSelect = h("select", {
      id: "world-select",
      name: "world",
      required: true,
      onchange: () => this.worldChanged(),
    });
    this.robotRows = h("div", { class: "robot-rows", id: "robot-rows" });
    // Whole numbers in the server's ranges (MissionCreate): the browser refuses the rest.
    this.widthInput = h("input", {
      id: "panorama-width",
      name: "panorama_width",
      type: "number",
      min: "64",
      max: "8229",
      step: "1",
      placeholder: "server default",
    });
    this.budgetInput = h("input", {
      id: "max-panoramas",
      name: "max_panoramas",
      type: "number",
      min: "1",
      max: "100000",
      step: "1",
      placeholder: "until done",
    });
    this.plannerChoice = h(
      "fieldset",
      { class: "planner-choice", id: "planner-choice" },
      h("legend", {}, "Planner"),
      h("p", { class: "muted" }, "Loading the planners…"),
    );
    this.form = h(
      "form",
      { class: "mission-form", id: "mission-form", onsubmit: (event) => this.submit(event) },
      h(
        "div",
        { class: "form-columns" },
        h(
          "div",
          { class: "form-main" },
          field("Mission name", h("input", {
            id: "mission-name",
            name: "name",
            required: true,
            maxlength: "200",
            value: `mission ${new Date().toISOString().slice(0, 16).replace("T", " ")}`,
          })),
          h(
            "fieldset",
            {},
            h("legend", {}, "World"),
            field("World", this.worldSelect),
            new MapUpload({ onUploaded: (name) => this.loadWorlds(name) }).element,
          ),
          this.plannerChoice,
          h(
            "fieldset",
            {},
            h("legend", {}, "Robots"),
            h(
              "p",
              { class: "muted" },
              "A start left blank (auto) takes the world's next default start (dashed circles).",
            ),
            this.robotRows,
            h(
              "button",
              { type: "button", class: "ghost", id: "add-robot", onclick: () => this.addRobot() },
              "Add robot",
            ),
          ),
          h(
            "fieldset",
            { class: "capture-fields" },
            h("legend", {}, "Capture"),
            field("Panorama width (px)", this.widthInput),
            field("Panorama budget", this.budgetInput),
          ),
          h(
            "div",
            { class: "form-actions" },
            h(
              "button",
              { type: "submit", class: "primary", id: "create-mission" },
              "Create mission",
            ),
          ),
        ),
        h("div", { class: "form-map" }, h("h3", {}, "Starts"), this.picker.element),
      ),
    );
    replaceChildren(
      this.container,
      h("section", { class: "panel" }, h("h2", {}, "New mission"), this.form),
    );
  }

  async loadWorlds(selectName) {
    try {
      this.worlds = await api.worlds();
    } catch (error) {
      showError("Could not list the worlds", error);
      return;
    }
    const current = selectName ?? this.worldSelect.value;
    const group = (kind, label) =>
      h(
        "optgroup",
        { label },
        this.worlds
          .filter((w) => w.kind === kind)
          .map((w) => h("option", { value: w.name, selected: w.name === current }, w.name)),
      );
    replaceChildren(
      this.worldSelect,
      group("builtin", "Built-in"),
      group("uploaded", "Uploaded maps"),
    );
    this.worldChanged();
  }

  /** The planner choices: the live planners of GET /api/planners, the first one checked. */
  async loadPlanners() {
    let planners;
    try {
      planners = (await api.planners()).filter((planner) => planner.live);
    } catch (error) {
      showError("Could not list the planners", error);
      return;
    }
    replaceChildren(
      this.plannerChoice,
      h("legend", {}, "Planner"),
      planners.map((planner, i) =>
        h(
          "label",
          { class: "inline" },
          h("input", {
            type: "radio",
            name: "planner",
            value: planner.name,
            required: true,
            checked: i === 0,
          }),
          h("span", {}, planner.label, h("span", { class: "muted" }, ` – ${planner.summary}`)),
        ),
      ),
    );
  }

  get world() {
    return this.worlds.find((w) => w.name === this.worldSelect.value) ?? null;
  }

  worldChanged() {
    this.robotsFromWorld();
    this.picker.load(this.world).then(() => this.redrawStarts());
    this.redrawStarts();
  }

  /** The rows for a newly chosen world. A start belongs to the world it was set on, so none
   * is kept; the robots' names and kinds are. Until the operator adds or removes a row,
   * there is one row per default start of the world, on its start (a plain Create then
   * fits the world); a world without default starts keeps the rows, each to be placed. */
  robotsFromWorld() {
    const starts = this.robotsEdited ? [] : (this.world?.starts ?? []);
    const count = starts.length || this.robots.length;
    this.robots = Array.from({ length: count }, (_, index) => ({
      ...(this.robots[index] ?? newRobot(index)),
      ...startOf(starts[index] ?? null),
    }));
    this.activeRobot = 0;
    this.renderRobots();
  }

  addRobot({ edited = true } = {}) {
    if (edited) this.robotsEdited = true;
    const index = this.robots.length;
    this.robots.push(newRobot(index));
    this.activeRobot = index;
    this.renderRobots();
  }

  removeRobot(index) {
    this.robotsEdited = true;
    this.robots.splice(index, 1);
    this.activeRobot = Math.min(this.activeRobot, this.robots.length - 1);
    this.renderRobots();
  }

  /** Place the selected robot's start; with advance, select the next robot without one. */
  placeActive(xy, { advance = false } = {}) {
    const robot = this.robots[this.activeRobot];
    if (!robot) return;
    robot.xy = xy;
    robot.typed = [...xy];
    const next = this.robots.findIndex((r) => r.xy === null);
    if (advance && next >= 0) this.activeRobot = next;
    this.renderRobots();
  }

  nudgeActive(dx, dy) {
    const robot = this.robots[this.activeRobot];
    if (!robot?.xy) return;
    const round = (m) => Math.round(m * 100) / 100;
    this.placeActive([round(robot.xy[0] + dx), round(robot.xy[1] + dy)]);
  }

  renderRobots() {
    const focused = document.activeElement;
    const focusedId = this.robotRows.contains(focused) ? focused.id : null;
    const rows = this.robots.map((robot, index) => this.robotRow(robot, index));
    replaceChildren(this.robotRows, rows);
    if (focusedId) this.robotRows.querySelector(`#${focusedId}`)?.focus();
    this.redrawStarts();
  }

  robotRow(robot, index) {
    const id = (what) => `robot-${index}-${what}`;
    const number = (axis, i) =>
      h("input", {
        id: id(axis),
        type: "number",
        step: "0.01",
        inputmode: "decimal",
        placeholder: "auto",
        value: robot.typed[i] === null ? "" : String(robot.typed[i]),
        onchange: (event) => this.typedStart(index, i, event.target.value),
      });
    return h(
      "div",
      { class: "robot-row", dataset: { index } },
      h(
        "span",
        { class: "swatch", style: `background:${robotColour(index)}`, "aria-hidden": "true" },
        String(index + 1),
      ),
      field("Name", h("input", {
        id: id("name"),
        required: true,
        pattern: "[A-Za-z0-9_.\\-]{1,64}",
        value: robot.name,
        onchange: (event) => {
          robot.name = event.target.value.trim();
          this.redrawStarts();
        },
      })),
      field("Kind", h(
        "select",
        { id: id("kind"), onchange: (event) => { robot.kind = event.target.value; } },
        h("option", { value: "sim", selected: robot.kind === "sim" }, "sim"),
        h("option", { value: "remote", selected: robot.kind === "remote" }, "remote"),
      )),
      field("x (m)", number("x", 0)),
      field("y (m)", number("y", 1)),
      h(
        "button",
        {
          type: "button",
          class: "ghost place",
          id: id("place"),
          "aria-pressed": String(index === this.activeRobot),
          onclick: () => {
            this.activeRobot = index;
            this.renderRobots();
          },
        },
        index === this.activeRobot ? "Placing on map" : "Place on map",
      ),
      h(
        "button",
        {
          type: "button",
          class: "ghost danger",
          "aria-label": `Remove robot ${robot.name}`,
          disabled: this.robots.length === 1,
          onclick: () => this.removeRobot(index),
        },
        "Remove",
      ),
    );
  }

  /** A typed coordinate; the start counts once both x and y are numbers. */
  typedStart(index, axis, text) {
    const robot = this.robots[index];
    const value = Number.parseFloat(text);
    robot.typed[axis] = text.trim() === "" || !Number.isFinite(value) ? null : value;
    robot.xy = robot.typed.every((v) => v !== null) ? [...robot.typed] : null;
    // Half a start is a mistake: the form asks for the other coordinate.
    const half = robot.typed.some((v) => v !== null);
    for (const axis of ["x", "y"]) {
      this.robotRows.querySelector(`#robot-${index}-${axis}`).required = half;
    }
    this.redrawStarts();
  }

  redrawStarts() {
    const starts = this.robots.map((robot, index) => ({
      label: robot.name,
      colour: robotColour(index),
      xy: robot.xy,
      active: index === this.activeRobot,
    }));
    this.picker.draw(starts, this.world?.starts ?? []);
  }

  requestBody() {
    const data = new FormData(this.form);
    // The number the input holds (Chromium takes "1e3" as 1000; parseInt read it as 1).
    const optionalNumber = (input) => (input.value === "" ? undefined : input.valueAsNumber);
    return {
      name: data.get("name").trim(),
      world: this.worldSelect.value,
      planner: data.get("planner"),
      robots: this.robots.map((robot) => ({
        name: robot.name,
        kind: robot.kind,
        ...(robot.xy ? { start: robot.xy } : {}),
      })),
      panorama_width: optionalNumber(this.widthInput),
      max_panoramas: optionalNumber(this.budgetInput),
    };
  }

  async submit(event) {
    event.preventDefault();
    const button = this.form.querySelector("#create-mission");
    button.disabled = true;
    try {
      const mission = await api.createMission(this.requestBody());
      showInfo(`Mission ${mission.name} created.`);
      this.onCreated(mission);
    } catch (error) {
      showError("The mission was not created", error);
    } finally {
      button.disabled = false;
    }
  }
}
