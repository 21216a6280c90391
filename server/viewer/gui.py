"""The viewer's control panel: mission selector, operator actions, layers, selection, archive."""

from __future__ import annotations

import html

import numpy as np
from PIL import Image

from server.missions.states import ACTIONS as TRANSITIONS
from server.missions.states import MissionStatus
from server.storage.pointcloud import decode_rgb_png

GROUND_CHOICES = {
    "explored map": None,
    "reward (angle grid)": "angle",
    "reward (occupancy grid)": "occupancy",
}
WALL_COLOURS = {"seen directions": "directions", "best image resolution so far": "quality"}
LEGENDS = {
    "directions": "Wall faces, by the direction they were seen from: "
    "**E** red, **N** green, **W** blue, **S** yellow (the cell in front of the face)",
    "quality": "Walls by their best image so far: **red** under 20 px per 10 cm, "
    "**green** 20 px or more, **grey** unseen",
}
LAYER_LABELS = {
    "angle_marks": "Wall colours",
    "candidates": "Candidate goals",
    "robots": "Robots",
    "paths": "Paths",
    "captures": "Capture points",
}
CLOUD_DETAIL = {"fine (0.08 m voxels)": 0.08, "medium (0.12 m)": 0.12, "coarse (0.16 m)": 0.16}
"""Software-rendered browsers draw about 0.4 M points a second: coarser clouds for them."""
ACTIONS = ("start", "pause", "resume", "stop")
NO_MISSION = "(no missions yet)"
GUI_IMAGE_MAX_WIDTH = 1600
FRONTIER_PLANNERS = ("frontier", "augmented-frontier")
"""Their candidates' reward is the frontier group's size in cells, not CSQMI in nats."""


def html_block(text: str) -> str:
    """A panel's text as one HTML block (text already escaped, <br> between lines): viser
    renders its panels as Markdown with raw HTML, and inside an HTML block nothing is read
    as Markdown, so a name such as "[x](http://...)" or "www.example.org" stays text and
    links nowhere (GFM would link a bare address even with its punctuation escaped). A
    block ends at a blank line; the names shown cannot hold a line break."""
    return f"<div>{text}</div>"


def mission_label(mission_id: int, name: str, status: str) -> str:
    return f"#{mission_id} {name} ({status})"


def mission_id_of(label: str) -> int | None:
    if not label.startswith("#"):
        return None
    return int(label[1:].split(" ", 1)[0])


class ControlPanel:
    """GUI elements of one browser's panel; `viewer` is its server.viewer.scene.MissionView."""

    def __init__(self, gui, viewer):
        self.gui = gui
        self.viewer = viewer
        self._labels: tuple[str, ...] = ()
        self._selected_panorama = None
        with gui.add_folder("Mission"):
            self.mission = gui.add_dropdown("Mission", (NO_MISSION,), visible=not viewer.fixed)
            self.summary = gui.add_markdown("No mission selected.")
            self.actions = {
                a: gui.add_button(a.title(), disabled=True, visible=viewer.actions_allowed)
                for a in ACTIONS
            }
            self.message = gui.add_markdown("")
            self.archive = gui.add_markdown("")
        with gui.add_folder("Layers"):
            self.wall_colours = gui.add_dropdown("Wall colours", tuple(WALL_COLOURS))
            self.legend = gui.add_markdown(LEGENDS["directions"])
            self.ground = gui.add_dropdown("Ground", tuple(GROUND_CHOICES))
            self.toggles = {
                layer: gui.add_checkbox(label, initial_value=True)
                for layer, label in LAYER_LABELS.items()
            }
            self.all_clouds = gui.add_checkbox("Panorama clouds", initial_value=True)
            self.detail = gui.add_dropdown("Cloud detail", tuple(CLOUD_DETAIL))
        with gui.add_folder("Selection"):
            self.selection = gui.add_markdown("Click a capture point or a candidate goal.")
            self.panorama_image = gui.add_image(
                np.zeros((8, 32, 3), dtype=np.uint8), label="Panorama", visible=False
            )
            self.this_cloud = gui.add_checkbox("Its voxels in the cloud", True, visible=False)
            self.solo = gui.add_checkbox("Only this panorama, whole", False, visible=False)
        self._wire()

    def _wire(self) -> None:
        v = self.viewer

        @self.mission.on_update
        def _(_) -> None:
            v.select(mission_id_of(self.mission.value))

        for action, button in self.actions.items():
            button.on_click(lambda _, a=action: self._act(a))

        @self.wall_colours.on_update
        def _(_) -> None:
            mode = WALL_COLOURS[self.wall_colours.value]
            self.legend.content = LEGENDS[mode]
            v.set_wall_colours(mode)

        @self.ground.on_update
        def _(_) -> None:
            v.set_ground(GROUND_CHOICES[self.ground.value])

        for layer, checkbox in self.toggles.items():
            checkbox.on_update(lambda _, layer=layer, box=checkbox: v.set_layer(layer, box.value))

        @self.all_clouds.on_update
        def _(_) -> None:
            v.drawing.set_all_clouds(self.all_clouds.value)
            if self._selected_panorama is not None:
                self.this_cloud.value = self.all_clouds.value

        @self.detail.on_update
        def _(_) -> None:
            v.set_cloud_voxel(CLOUD_DETAIL[self.detail.value])

        @self.this_cloud.on_update
        def _(_) -> None:
            if self._selected_panorama is not None:
                v.drawing.set_cloud(self._selected_panorama.id, self.this_cloud.value)

        @self.solo.on_update
        def _(_) -> None:
            v.drawing.show_solo(self._selected_panorama if self.solo.value else None)

    def show_detail(self, voxel_m: float) -> None:
        label = next((k for k, v in CLOUD_DETAIL.items() if v == voxel_m), None)
        if label is not None and self.detail.value != label:
            self.detail.value = label

    def set_missions(self, missions: list[tuple[int, str, str]], selected: int | None) -> None:
        labels = tuple(mission_label(*m) for m in missions) or (NO_MISSION,)
        if labels != self._labels:
            self._labels = labels
            self.mission.options = labels
        current = next((lab for lab in labels if mission_id_of(lab) == selected), labels[0])
        if self.mission.value != current:
            self.mission.value = current

    def _act(self, action: str) -> None:
        self.message.content = self.viewer.act(action)

    def enable_actions(self, status: str) -> None:
        """Only the buttons the mission's state allows (none once it is over)."""
        for action, button in self.actions.items():
            button.disabled = MissionStatus(status) not in TRANSITIONS[action][0]

    def show_missing(self, mission_id: int) -> None:
        self.summary.content = f"No mission {mission_id} on this server."
        for button in self.actions.values():
            button.disabled = True

    def show_mission(self, snapshot, archive: dict | None) -> None:
        s = snapshot
        self.enable_actions(s.status)
        robots = ", ".join(f"{html.escape(r.name)} {r.state}" for r in s.robots)
        self.summary.content = html_block(
            f"<strong>{html.escape(s.name)}</strong> on {html.escape(s.world)}: {s.status}, "
            f"{len(s.panoramas)} panoramas, {len(s.decisions)} decisions.<br>Robots: {robots}"
        )
        size = ""
        if archive is not None:
            size = f" ({archive['bytes'] / 1e6:.1f} MB{'' if archive['exact'] else ', estimate'})"
        self.archive.content = f"[Download archive](/api/missions/{s.id}/archive){size}"

    def show_candidate(self, info: dict) -> None:
        self._selected_panorama = None
        self.panorama_image.visible = self.this_cloud.visible = self.solo.visible = False
        reward_unit = "cells of frontier" if info.get("planner") in FRONTIER_PLANNERS else "nats"
        self.selection.content = html_block(
            f"<strong>Candidate</strong> of {html.escape(info['robot'])} (decision "
            f"{info.get('decision')}): {info['status']}<br>reward {info['reward']:.1f} "
            f"{reward_unit}, cost {info['cost']:.2f} {info.get('cost_unit', 'm')}, ratio "
            f"{info['ratio']:.1f}<br>at ({info['x']:.2f}, {info['y']:.2f})"
        )

    def show_panorama(self, panorama, robot: str, color_png: bytes, cloud_visible: bool) -> None:
        self._selected_panorama = panorama
        image = Image.fromarray(decode_rgb_png(color_png))
        if image.width > GUI_IMAGE_MAX_WIDTH:
            height = round(image.height * GUI_IMAGE_MAX_WIDTH / image.width)
            image = image.resize((GUI_IMAGE_MAX_WIDTH, height))
        self.panorama_image.image = np.asarray(image)
        self.panorama_image.visible = True
        self.this_cloud.value = cloud_visible
        self.this_cloud.visible = self.solo.visible = True
        if self.solo.value:
            self.viewer.drawing.show_solo(panorama)
        self.selection.content = html_block(
            f"<strong>Panorama</strong> {html.escape(robot)} #{panorama.index}: ({panorama.x:.2f}, "
            f"{panorama.y:.2f}), yaw {panorama.yaw:.2f} rad, {panorama.width}x{panorama.height}"
        )
