"""The viser scene of `vantage serve`: a 3D view per browser, each on its own mission.

The viser server runs in the API's process on the loopback only (settings.viser_port; viser
moves to the next free port when that one is taken, and `.port` is the bound one). Browsers
reach it through the API's /viewer/ proxy (server/api/routes/viewer_proxy.py), which checks
the key. Each connection gets its own scene and panel (viser's per-client API): a frame at
/viewer/missions/<id>/ shows mission <id> whatever other viewers show, and its buttons act
on it. The proxy forwards that path to viser with a token of this process, so a client that
dials the loopback port directly, without it, sees nothing when the server has a key.

A refresh thread polls the database twice a second for each viewed mission's changes
(status, panorama and decision counts) and the live runner for poses, so live and stored
missions are drawn the same way. Only what changed is resent; a panorama's cloud is added
once and then only shown or hidden.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import secrets
import threading
import time
from dataclasses import dataclass, field
from urllib.parse import parse_qs, urlsplit

from server.missions import snapshot as snapshots
from server.missions.states import IllegalTransitionError
from server.settings import Settings
from server.viewer.clouds import CloudCache, CloudOptions
from server.viewer.drawing import MissionDrawing
from server.viewer.gui import ControlPanel
from server.viewer.layers import map_center

log = logging.getLogger("vantage.viewer")
LOOPBACK = "127.0.0.1"


@dataclass(frozen=True)
class ViewerOptions:
    """poll_s: how often each viewed mission is checked; list_s: the mission list;
    clouds_per_tick: panorama clouds built per view between two checks (about 50 ms each)."""

    poll_s: float = 0.5
    list_s: float = 2.0
    clouds_per_tick: int = 8
    clouds: CloudOptions = field(default_factory=CloudOptions)


def mission_of_path(path: str) -> int | None:
    """The mission a viser connection's request path names: /missions/<id>[?...]."""
    parts = [p for p in urlsplit(path).path.split("/") if p]
    if len(parts) == 2 and parts[0] == "missions" and parts[1].isdigit():
        return int(parts[1])
    return None


def _request_path(server, client_id: int) -> str:
    """The HTTP path a client's WebSocket asked for. viser 1.1 keeps it only on its private
    connection table (ClientHandle has no request); without it the view is unbound."""
    try:
        return server._websock_server._live_connections[client_id].request.path
    except (AttributeError, KeyError):
        return "/"


class MissionView:
    """One browser's scene and panel, showing one mission (`selected`)."""

    def __init__(self, viewer: Viewer, client, mission_id: int | None, embedded: bool):
        self.viewer = viewer
        self.client = client
        self.service = viewer.service
        self.options = viewer.options
        self.fixed = mission_id is not None
        """The frame's URL names the mission: the panel has no mission selector."""
        self.selected = mission_id
        self.ground: str | None = None
        self.wall_colours = "directions"
        self._version = None
        self._reward_key = None
        self._quality_key = None
        self._poses = None
        self._listed_at = 0.0
        self.status: str | None = None
        self.drawing = MissionDrawing(
            client.scene, viewer.clouds,
            on_capture=self._capture_clicked, on_candidate=self._candidate_clicked,
        )  # fmt: skip
        client.scene.set_up_direction("+z")
        client.gui.configure_theme(control_width="large", show_share_button=False)
        self.panel = ControlPanel(client.gui, self)
        if viewer.default_voxel_m is not None:
            self.set_cloud_voxel(viewer.default_voxel_m)
        if embedded:
            client.gui.main_panel.minimize()  # the console shows the legend; the scene first

    @property
    def actions_allowed(self) -> bool:
        return self.viewer.actions_allowed

    # -- operator input (viser's callback threads) ----------------------------------------

    def select(self, mission_id: int | None) -> None:
        if mission_id != self.selected:
            self.selected, self._version, self._reward_key = mission_id, None, None
            self._quality_key = None
            self.viewer.wake()

    def set_ground(self, grid: str | None) -> None:
        """None: the explored map; "angle" / "occupancy": that grid's reward heat map."""
        self.ground = grid
        self.drawing.set_layer("explored", grid is None)
        self.drawing.set_layer("reward", grid is not None)
        self._reward_key = None
        self.viewer.wake()

    def set_wall_colours(self, mode: str) -> None:
        """ "directions": the sides each wall was seen from; "quality": its best image so far."""
        if mode not in ("directions", "quality"):
            raise ValueError(f"unknown wall colours {mode!r}: directions or quality")
        self.wall_colours = mode
        self.drawing.set_layer("angle_marks", mode == "directions")
        self.drawing.set_layer("quality", mode == "quality")
        self._quality_key = None
        self.viewer.wake()

    def set_cloud_voxel(self, voxel_m: float) -> None:
        self.drawing.set_voxel(voxel_m)
        self.panel.show_detail(voxel_m)
        self.viewer.wake()

    def set_layer(self, layer: str, visible: bool) -> None:
        self.drawing.set_layer(layer, visible)

    def act(self, action: str) -> str:
        """Start, pause, resume or stop this view's mission; returns a line for the panel."""
        if not self.actions_allowed:
            return "Operator actions need the API key: use the console."
        if self.selected is None:
            return "Select a mission first."
        loop = self.viewer.loop
        if loop is None:
            return "Operator actions need the server's event loop."
        future = asyncio.run_coroutine_threadsafe(self.service.act(self.selected, action), loop)
        try:
            future.result(timeout=30)
        except (IllegalTransitionError, LookupError) as exc:
            return f"Cannot {action}: {exc}"
        self.viewer.wake()
        return f"{action.title()}: done."

    def _capture_clicked(self, index: int) -> None:
        s = self.drawing.snapshot
        if s is None or index >= len(s.panoramas):
            return
        p = s.panoramas[index]
        robot = s.robot_names.get(s.robot_index.get(p.robot_id, 0), "robot")
        png = self.service.blobs.get(p.color_sha256)
        self.panel.show_panorama(p, robot, png, self.drawing.cloud_visible(p.id))

    def _candidate_clicked(self, info: dict) -> None:
        self.panel.show_candidate(info)

    # -- refresh (the viewer's thread) ----------------------------------------------------

    def refresh(self) -> bool:
        """One check of this view; True when it has more clouds to send."""
        now = time.monotonic()
        if not self.fixed and (now - self._listed_at >= self.options.list_s or not self.selected):
            self._listed_at = now
            missions = snapshots.list_missions(self.service)
            if self.selected is None and missions:
                self.select(missions[0][0])
            self.panel.set_missions(missions, self.selected)
        mission_id = self.selected
        if mission_id is None:
            return False
        version = snapshots.mission_version(self.service, mission_id)
        if version is None:
            self.drawing.clear()
            self.panel.show_missing(mission_id)
            return False
        if version != self._version:
            s = snapshots.load_snapshot(self.service, mission_id)
            if self.drawing.mission_id != s.id:
                self._aim_camera(s.grid.geometry)
            self.drawing.show(s)
            self._version = version
            self.status = s.status
            self.panel.show_mission(s, self._archive_size(mission_id, s))
        if self.ground is not None and self._reward_key != (mission_id, self.ground, version):
            self.drawing.show_reward(self.service.reward_map(mission_id, self.ground))
            self._reward_key = (mission_id, self.ground, version)
        if self.wall_colours == "quality" and self._quality_key != (mission_id, version):
            self.drawing.show_quality(self.service.quality.get(mission_id))
            self._quality_key = (mission_id, version)
        poses = snapshots.live_poses(self.service, mission_id)
        if poses and poses != self._poses:
            self._poses = poses
            order = self.drawing.snapshot.robots if self.drawing.snapshot else ()
            self.drawing.show_poses(tuple(poses.get(r.name, r) for r in order))
        for panorama in self.drawing.missing_clouds()[: self.options.clouds_per_tick]:
            if self.viewer.woken() or self.viewer.stopping():
                break  # a new selection or a stop: answer it first
            self.drawing.add_cloud(panorama)
        return bool(self.drawing.missing_clouds())

    def drawn(self) -> bool:
        """Whether the selection is drawn with all its clouds."""
        version = snapshots.mission_version(self.service, self.selected or -1)
        drawn = self.drawing.snapshot is not None and version == self._version
        return drawn and not self.drawing.missing_clouds()

    def _aim_camera(self, geometry) -> None:
        """Look at the whole map from the south, about 50 degrees up."""
        g = geometry
        cx, cy = map_center(g)
        span = max(g.rows, g.cols) * g.resolution_m
        position, look_at = (cx, cy - 0.75 * span, 0.9 * span), (cx, cy, 0.0)
        camera = self.client.camera
        camera.up_direction, camera.position, camera.look_at = (0.0, 0.0, 1.0), position, look_at

    def _archive_size(self, mission_id: int, s) -> dict | None:
        if not self.service.is_final(s.status):
            return None  # an estimate that changes with every panorama; the console shows it
        try:
            return self.service.archive_size(mission_id)
        except Exception:
            log.exception("archive size of mission %s", mission_id)
            return None


class Viewer:
    """The running viewer: `.port` (bound, loopback), `.token` (the proxy's), `.stop()`, and
    `views` (client id -> MissionView)."""

    def __init__(
        self, settings: Settings, service, loop=None, options: ViewerOptions | None = None
    ):
        import viser

        self.service = service
        self.options = options or ViewerOptions()
        self.loop = loop
        self.keyed = bool(settings.api_key)
        self.actions_allowed = True
        """Clients come through the key-checking proxy (or, without a key, anyone may act)."""
        self.token = secrets.token_urlsafe(24)
        """Sent by the /viewer/ proxy with each connection; required when there is a key."""
        self.clouds = CloudCache(service.blobs, self.options.clouds)
        self.default_voxel_m: float | None = None
        """Cloud voxel edge of new views (None: the cache's, 0.08 m); benchmarks set it."""
        self.server = viser.ViserServer(host=LOOPBACK, port=settings.viser_port, verbose=False)
        self.port = self.server.get_port()
        if settings.viser_port and self.port != settings.viser_port:
            log.warning(
                "viser port %d is taken: the 3D view listens on %d (the /viewer/ proxy follows)",
                settings.viser_port,
                self.port,
            )
        self.views: dict[int, MissionView] = {}
        self._views_lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(self._disconnected)
        self._thread = threading.Thread(target=self._run, name="viewer-refresh", daemon=True)
        self._thread.start()

    # -- connections ----------------------------------------------------------------------

    def _connected(self, client) -> None:
        path = _request_path(self.server, client.client_id)
        query = parse_qs(urlsplit(path).query)
        token = (query.get("token") or [""])[0]
        trusted = hmac.compare_digest(token.encode(), self.token.encode())
        if self.keyed and not trusted:
            client.gui.add_markdown("This viewer needs the API key: open it from the console.")
            return
        view = MissionView(self, client, mission_of_path(path), embedded=trusted)
        with self._views_lock:
            self.views[client.client_id] = view
        self.wake()

    def _disconnected(self, client) -> None:
        with self._views_lock:
            self.views.pop(client.client_id, None)

    def views_of(self, mission_id: int) -> list[MissionView]:
        with self._views_lock:
            return [v for v in self.views.values() if v.selected == mission_id]

    # -- refresh thread -------------------------------------------------------------------

    def wake(self) -> None:
        self._wake.set()

    def woken(self) -> bool:
        return self._wake.is_set()

    def stopping(self) -> bool:
        return self._stopping.is_set()

    def _run(self) -> None:
        while not self._stopping.is_set():
            self._wake.wait(self.options.poll_s)
            self._wake.clear()
            if self._stopping.is_set():
                return
            self.refresh()

    def refresh(self) -> None:
        """One check of every view; a view that failed is logged, the others go on."""
        with self._views_lock:
            views = list(self.views.values())
        for view in views:
            try:
                if view.refresh():
                    self._wake.set()
            except Exception:
                log.exception("viewer refresh failed (mission %s)", view.selected)

    def wait_idle(self, mission_id: int, timeout_s: float = 30.0, count: int = 1) -> bool:
        """Block until `count` views show the mission with all its clouds (tests, benchmarks)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            views = self.views_of(mission_id)
            if len(views) >= count and all(v.drawn() for v in views) and not self.woken():
                return True
            time.sleep(0.05)
        return False

    def stop(self) -> None:
        self._stopping.set()
        self._wake.set()
        self._thread.join(timeout=10)
        self.server.stop()


def start_viewer(settings: Settings, service) -> Viewer:
    """Start the viewer for the server's missions; the result has .stop() and .port."""
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:
        loop = None
    return Viewer(settings, service, loop)
