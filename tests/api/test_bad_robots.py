"""No single robot can fail a mission: a real server, a team, and one robot sending garbage.

Every refused message gets an `error` naming the problem, the connection stays open, nothing
of the message is stored, and the team's mission completes (docs/protocol.md, Validation).
"""

from __future__ import annotations

import asyncio
import io
import json
import struct
import threading
import time

import numpy as np
import pytest
import websockets
import websockets.sync.client
from hypothesis import given, settings
from hypothesis import strategies as st
from live_server import wait_status
from PIL import Image
from pngs import png_of, raw_png

from server.api.routes import sockets
from server.robots import checks, protocol
from server.robots.client import CaptureResult, SimulatedDriver
from server.worlds.world import load_world

OFFICE = load_world("office")
_g = OFFICE.geometry
OFFICE_BOUNDS = checks.MapBounds(
    _g.origin_x_m,
    _g.origin_y_m,
    _g.origin_x_m + _g.cols * _g.resolution_m,
    _g.origin_y_m + _g.rows * _g.resolution_m,
)
WIDTH = 128


def team_mission(name: str, robots: list[dict], max_panoramas: int | None) -> dict:
    return {
        "name": name,
        "world": "office",
        "planner": "frontier",
        "panorama_width": WIDTH,
        "max_panoramas": max_panoramas,
        "robots": robots,
    }


# Messages, well formed or not ----------------------------------------------------------------


def head_of(c: CaptureResult, **changes) -> dict:
    """The panorama header of capture c as a plain dict (any value, valid or not)."""
    return {
        "type": "panorama",
        "index": 0,
        "x": c.x,
        "y": c.y,
        "yaw": c.yaw,
        "width": c.width,
        "height": c.height,
        "vertical_fov_deg": c.vertical_fov_deg,
        "camera_height_m": c.camera_height_m,
        "z_max_m": c.z_max_m,
        **changes,
    }


def raw_frame(head: dict, payloads: dict[str, bytes], parts: list | None = None) -> bytes:
    """A binary frame built by hand, so that it can break every rule (NaN stays NaN)."""
    if parts is None:
        parts = [{"name": k, "bytes": len(v)} for k, v in payloads.items()]
    text = json.dumps({**head, "parts": parts}).encode()
    return protocol.BINARY_MAGIC + struct.pack("<I", len(text)) + text + b"".join(payloads.values())


def upload(c: CaptureResult, head: dict | None = None, **parts) -> bytes:
    """Capture c's upload frame, with any part replaced (None: left out)."""
    payloads = {
        "color": c.color_png,
        "depth": c.depth_png,
        "scan": protocol.encode_scan(c.angles_rad, c.ranges_m),
        **parts,
    }
    return raw_frame(head or head_of(c), {k: v for k, v in payloads.items() if v is not None})


def scan_with(c: CaptureResult, angle=None, range_=None, beam: int = 5) -> bytes:
    angles, ranges = np.array(c.angles_rad), np.array(c.ranges_m)
    if angle is not None:
        angles[beam] = angle
    if range_ is not None:
        ranges[beam] = range_
    return protocol.encode_scan(angles, ranges)


def pose_text(**fields) -> str:
    return json.dumps({"type": "pose", "x": 1.5, "y": 13.0, "yaw": 0.0, **fields})


def bad_messages(c: CaptureResult, token: str) -> list[tuple[str, str | bytes, str]]:
    """(kind, message, what the error must say): each a different way of being wrong."""
    w, h = c.width, c.height
    beyond_x = OFFICE_BOUNDS.x_max_m + checks.POSE_MARGIN_M + 0.5
    rgb = np.asarray(Image.open(io.BytesIO(c.color_png)).convert("RGB"))
    head = head_of(c)
    patch = {"type": "patch", "robot": "field", "index": 0}
    hello = protocol.Hello(protocol=protocol.PROTOCOL_VERSION, token=token)
    return [
        # Text frames.
        ("pose x NaN", pose_text(x=float("nan")), "pose.x: Input should be a finite number"),
        ("pose y inf", pose_text(y=float("inf")), "pose.y: Input should be a finite number"),
        (
            "pose yaw 1e400",
            pose_text()[:-1] + ', "yaw": 1e400}',
            "pose.yaw: Input should be a finite",
        ),
        ("pose x 1e9", pose_text(x=1e9), "pose (1e+09, 13) m is more than 5 m outside the map"),
        ("pose past the margin", pose_text(x=beyond_x), "m is more than 5 m outside the map"),
        ("pose yaw 100 rad", pose_text(yaw=100.0), "pose.yaw: Input should be less than or"),
        ("pose x a string", pose_text(x="1.5"), "pose.x: Input should be a valid number"),
        ("pose without yaw", '{"type": "pose", "x": 1, "y": 13}', "pose.yaw: Field required"),
        ("pose extra field", pose_text(speed=1), "pose.speed: Extra inputs are not permitted"),
        ("bad JSON", '{"type": "pose", "x": 1', "bad message (Invalid JSON"),
        ("JSON not an object", "[1, 2]", "bad message (Input should be an object)"),
        ("unknown type", '{"type": "teleport"}', "'teleport' found using 'type' does not match"),
        (
            "negative seq",
            '{"type": "heartbeat", "seq": -1}',
            "heartbeat.seq: Input should be greater than or equal to 0",
        ),
        (
            "huge seq",
            '{"type": "heartbeat", "seq": ' + str(10**30) + "}",
            "heartbeat.seq: Input should be less than or equal to 2147483647",
        ),
        ("second hello", protocol.encode_text(hello), "unexpected hello: this robot already"),
        # Binary frames: the frame and its header.
        ("no magic", b"JUNK" + upload(c)[4:], "binary frame without the VNT1 magic"),
        ("patch from a robot", raw_frame(patch, {"patch": b"x"}), "robots upload panoramas;"),
        ("skipped index", upload(c, {**head, "index": 1}), "panorama 1 refused: index 1 skips"),
        (
            "negative index",
            upload(c, {**head, "index": -1}),
            "bad panorama header (index: Input should be greater than or equal to 0)",
        ),
        (
            "huge index",
            upload(c, {**head, "index": 10**12}),
            "bad panorama header (index: Input should be less than or equal to 1000000)",
        ),
        (
            "header x NaN",
            upload(c, {**head, "x": float("nan")}),
            "bad panorama header (x: Input should be a finite number)",
        ),
        ("header x 1e9", upload(c, {**head, "x": 1e9}), "panorama 0 refused: pose (1e+09,"),
        (
            "z_max inf",
            upload(c, {**head, "z_max_m": float("inf")}),
            "bad panorama header (z_max_m: Input should be a finite number)",
        ),
        (
            "too many pixels",
            upload(c, {**head, "width": 16384, "height": 8192}),
            "16384 x 8192 px is more than 67108864 pixels",
        ),
        (
            "width a string",
            upload(c, {**head, "width": "128"}),
            "bad panorama header (width: Input should be a valid integer)",
        ),
        (
            "a part twice",
            raw_frame(head, {"color": b"a", "scan": b"b"}, [{"name": "color", "bytes": 1}] * 2),
            "binary frame names a part twice",
        ),
        ("trailing bytes", upload(c) + b"tail", "its parts say"),
        # The parts.
        ("missing part", upload(c, depth=None), "needs parts color, depth, scan, not color, scan"),
        ("extra part", upload(c, thumb=b"x"), "not color, depth, scan, thumb"),
        ("not a PNG", upload(c, color=b"\xff\xd8\xff\xe0JFIF"), "part color is not a PNG"),
        (
            "PNG signature + garbage",
            upload(c, color=checks.PNG_MAGIC + np.random.default_rng(0).bytes(500)),
            "part color is a PNG without its IHDR chunk",
        ),
        (
            "IHDR + garbage",
            upload(c, color=c.color_png[:33] + np.random.default_rng(1).bytes(500)),
            "part color is not a valid PNG",
        ),
        (
            "truncated PNG",
            upload(c, depth=c.depth_png[: len(c.depth_png) // 2]),
            "part depth is not a valid PNG",
        ),
        (
            "colour with rows missing",  # a complete zlib stream of 3 rows
            upload(c, color=raw_png(w, h, 8, 2, rows=bytes((1 + 3 * w) * 3))),
            f"holds {(1 + 3 * w) * 3} bytes of the {(1 + 3 * w) * h} its {w} x {h} px need",
        ),
        (
            "colour of the wrong size",
            upload(c, color=png_of(rgb[:, 1:])),
            f"part color is {w - 1} x {h} px, the header says {w} x {h}",
        ),
        (
            "8-bit depth",
            upload(c, depth=png_of(np.zeros((h, w), np.uint8))),
            "part depth is a 8-bit greyscale PNG, not 16-bit greyscale",
        ),
        (
            "RGB depth",
            upload(c, depth=c.color_png),
            "part depth is a 8-bit RGB PNG, not 16-bit greyscale",
        ),
        (
            "16-bit colour",
            upload(c, color=raw_png(w, h, 16, 2, rows=bytes((1 + 6 * w) * h))),
            "part color is a 16-bit RGB PNG, not 8-bit RGB",
        ),
        (
            "decompression bomb",  # 10.8 GB of pixels in a 10 kB PNG
            upload(c, color=raw_png(60000, 60000, 8, 2, rows=bytes(10_000_000))),
            f"part color is 60000 x 60000 px, the header says {w} x {h}",
        ),
        # The scan.
        ("NaN angle", upload(c, scan=scan_with(c, angle=np.nan)), "scan angles must be finite"),
        ("range past z_max", upload(c, scan=scan_with(c, range_=10.0)), "beyond z_max_m = 4.5 m"),
        ("-inf range", upload(c, scan=scan_with(c, range_=-np.inf)), "scan ranges must be >= 0"),
        ("odd byte count", upload(c, scan=b"\0" * 7), "scan part of 7 bytes is not 1..16384"),
        (
            "too many beams",
            upload(c, scan=protocol.encode_scan(np.zeros(16385), np.ones(16385))),
            "scan part of 131080 bytes is not 1..16384 beams",
        ),
    ]


# The server's side of the conversation --------------------------------------------------------


async def answer(ws) -> protocol.Error | protocol.Ack:
    """The next error or ack (teammates' patches and goals, goals and holds go by)."""
    while True:
        raw = await asyncio.wait_for(ws.recv(), 30)
        if isinstance(raw, str):
            message = protocol.parse_server_text(raw)
            if isinstance(message, protocol.Error | protocol.Ack):
                return message


async def serve(ws, driver: SimulatedDriver, next_index: int) -> str:
    """Drive and capture like a well-behaved robot until the server stops it; its reason."""
    while True:
        try:
            raw = await asyncio.wait_for(ws.recv(), 5)
        except TimeoutError:
            await ws.send(protocol.encode_text(protocol.Heartbeat(seq=1)))
            continue
        if isinstance(raw, bytes):
            continue
        message = protocol.parse_server_text(raw)
        assert not isinstance(message, protocol.Error), message.message
        if isinstance(message, protocol.Stop):
            return message.reason
        if isinstance(message, protocol.Ack):
            next_index = message.index + 1
        if isinstance(message, protocol.Goal):

            async def report(x, y, yaw):
                await ws.send(protocol.encode_text(protocol.Pose(x=x, y=y, yaw=yaw)))

            await driver.drive([tuple(p) for p in message.path], report)
            await ws.send(capture_frame(await driver.capture(), next_index))


def capture_frame(c: CaptureResult, index: int) -> bytes:
    return c.frame(index)


def robot_rows(client, mission_id: int, name: str) -> list[dict]:
    rows = client.get(f"/api/missions/{mission_id}/panoramas").json()
    return [p for p in rows if p["robot"] == name]


def test_a_team_completes_while_one_robot_sends_every_kind_of_bad_message(server, client):
    sims = [{"name": f"sim{k}"} for k in range(1, 5)]
    body = team_mission("bad robot", [*sims, {"name": "field", "kind": "remote"}], 12)
    created = client.post("/api/missions", json=body).json()
    mid = created["id"]
    token = next(r["token"] for r in created["robots"] if r["name"] == "field")
    url = f"{server.ws_url}/api/robots/connect"
    start = f"/api/missions/{mid}/start"

    async def field_robot():
        async with websockets.connect(url, max_size=None) as ws:
            await ws.send(protocol.encode_text(protocol.Hello(protocol=1, token=token)))
            welcome = protocol.parse_server_text(await ws.recv())
            driver = SimulatedDriver(OFFICE, welcome.panorama_width)
            await driver.start(welcome.pose)
            capture = await driver.capture()
            # Its first goal (a capture where it stands) holds one of the 12 panoramas, so
            # the team cannot finish the budget without it.
            (await asyncio.to_thread(client.post, start)).raise_for_status()
            while not isinstance(protocol.parse_server_text(await ws.recv()), protocol.Goal):
                pass
            table = bad_messages(capture, token)
            answers = {}
            for kind, message, _ in table:
                await ws.send(message)
                answers[kind] = await answer(ws)
            during = await asyncio.to_thread(robot_rows, client, mid, "field")
            status = (await asyncio.to_thread(client.get, f"/api/missions/{mid}")).json()
            await ws.send(capture_frame(capture, welcome.next_index))
            first = await answer(ws)
            reason = await serve(ws, driver, 1)
            return table, answers, during, status["status"], first, reason

    table, answers, during, status, first, reason = asyncio.run(
        asyncio.wait_for(field_robot(), 240)
    )
    expected = {kind: reason for kind, _, reason in table}
    assert len(expected) == len(table) >= 30  # distinct kinds
    wrong = {
        kind: getattr(got, "message", got)
        for kind, got in answers.items()
        if not (isinstance(got, protocol.Error) and expected[kind] in got.message)
    }
    assert not wrong, wrong
    assert during == [], "a refused panorama was stored"
    assert status == "running"
    assert isinstance(first, protocol.Ack) and first.index == 0
    assert reason == "panorama budget reached"

    done = wait_status(client, mid, {"completed", "failed"})
    assert done["status"] == "completed" and done["termination"] == "panorama budget reached"
    assert done["panorama_count"] == 12
    field = next(r for r in done["robots"] if r["name"] == "field")
    indices = [p["index"] for p in robot_rows(client, mid, "field")]
    assert indices == list(range(field["panoramas"])) and field["panoramas"] >= 1
    events = asyncio.run(stored_events(server, mid))
    published = [e["data"] for e in events if e["type"] == "panorama"]
    assert len(published) == 12  # the refused panoramas published nothing
    assert [e["index"] for e in published if e["robot"] == "field"] == indices


async def stored_events(server, mission_id: int) -> list[dict]:
    """The mission's events as an operator's stream replays them."""
    events = []
    async with websockets.connect(f"{server.ws_url}/api/missions/{mission_id}/events") as ws:
        try:
            while True:
                events.append(json.loads(await asyncio.wait_for(ws.recv(), 2)))
        except TimeoutError:
            return events


def test_a_binary_frame_before_hello_closes_with_the_reason(server):
    async def attempt():
        async with websockets.connect(f"{server.ws_url}/api/robots/connect") as ws:
            await ws.send(protocol.BINARY_MAGIC + b"\0\0\0\0")
            error = protocol.parse_server_text(await asyncio.wait_for(ws.recv(), 10))
            try:
                await asyncio.wait_for(ws.recv(), 10)
            except websockets.ConnectionClosed as exc:
                return error, exc.rcvd.code, exc.rcvd.reason

    error, code, reason = asyncio.run(attempt())
    assert isinstance(error, protocol.Error)
    assert code == protocol.CLOSE_PROTOCOL_ERROR
    assert reason == error.message == "the first message must be a hello text frame, not binary"


# Arbitrary and mutated messages --------------------------------------------------------------

JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=8,
)
WELL_FORMED = {
    "pose": {"type": "pose", "x": 1.5, "y": 7.0, "yaw": 0.0},
    "heartbeat": {"type": "heartbeat", "seq": 3},
    "hello": {"type": "hello", "protocol": 1, "token": "not-this-robots-token"},
}
KEYS = ("type", "x", "y", "yaw", "seq", "protocol", "token", "index", "width", "height", "extra")
HEADER_KEYS = (*KEYS[1:4], *KEYS[7:], "z_max_m", "vertical_fov_deg", "camera_height_m", "parts")
PARTS = checks.PANORAMA_PARTS
_TEXT = st.text(st.characters(exclude_categories=("Cs",)), max_size=64)
RECIPES = st.one_of(
    st.tuples(st.just("field"), st.sampled_from(sorted(WELL_FORMED)), st.sampled_from(KEYS)),
    st.tuples(st.just("text"), _TEXT),
    st.tuples(st.just("bytes"), st.binary(max_size=64)),
    st.tuples(st.just("header"), st.sampled_from(HEADER_KEYS)),
    st.tuples(
        st.just("flip"),
        st.lists(
            st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)),
            min_size=1,
            max_size=8,
        ),
    ),
    st.tuples(st.just("cut"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("part"), st.sampled_from(PARTS), st.sampled_from(PARTS) | st.binary()),
)
"""What to do to a well-formed message (the field and header recipes draw a JSON value)."""


def build(recipe: tuple, value, c: CaptureResult, next_index: int) -> str | bytes:
    """The message a recipe makes from capture c's well-formed messages."""
    kind, *args = recipe
    frame = capture_frame(c, next_index)
    if kind == "field":
        base, key = args
        return json.dumps({**WELL_FORMED[base], key: value})
    if kind in ("text", "bytes"):
        return args[0]
    if kind == "header":
        (key,) = args
        if key == "parts":
            return raw_frame(head_of(c, index=next_index), _payloads(c), parts=value)
        return raw_frame(head_of(c, **{"index": next_index, key: value}), _payloads(c))
    if kind == "flip":
        mutated = bytearray(frame)
        for where, byte in args[0]:
            mutated[int(where * len(mutated))] = byte
        return bytes(mutated)
    if kind == "cut":
        return frame[: int(args[0] * len(frame))]
    part, replacement = args
    payloads = _payloads(c)
    payloads[part] = payloads[replacement] if isinstance(replacement, str) else replacement
    return raw_frame(head_of(c, index=next_index), payloads)


def _payloads(c: CaptureResult) -> dict[str, bytes]:
    scan = protocol.encode_scan(c.angles_rad, c.ranges_m)
    return {"color": c.color_png, "depth": c.depth_png, "scan": scan}


def verdict(message: str | bytes, next_index: int) -> str:
    """What the server must answer, by the protocol module's own checks: "error", "ack",
    "echo" (a heartbeat) or "nothing" (a pose)."""
    try:
        if isinstance(message, bytes):
            header, payloads = protocol.decode_binary(message)
            if not isinstance(header, protocol.PanoramaUpload) or header.index > next_index:
                return "error"
            checks.check_pose_in_map(header.x, header.y, OFFICE_BOUNDS)
            checks.check_panorama_parts(header, payloads)
            checks.check_panorama_images(header, payloads)
            return "ack"
        parsed = protocol.parse_robot_text(message)
        if isinstance(parsed, protocol.Pose):
            checks.check_pose_in_map(parsed.x, parsed.y, OFFICE_BOUNDS)
            return "nothing"
    except protocol.ProtocolError:
        return "error"
    return "echo" if isinstance(parsed, protocol.Heartbeat) else "error"


BARRIER_SEQ = 1_234_567_000
"""Heartbeats after each message: their echo marks the end of its answer."""


def test_arbitrary_robot_messages_never_fail_the_mission(server, client):
    robots = [{"name": "fuzz", "kind": "remote"}, {"name": "anchor", "kind": "remote"}]
    created = client.post("/api/missions", json=team_mission("fuzz", robots, None)).json()
    mid = created["id"]
    tokens = {r["name"]: r["token"] for r in created["robots"]}
    url = f"{server.ws_url}/api/robots/connect"
    connect = websockets.sync.client.connect
    with connect(url, max_size=None) as ws, connect(url, max_size=None) as anchor:
        for socket, name in ((anchor, "anchor"), (ws, "fuzz")):
            socket.send(protocol.encode_text(protocol.Hello(protocol=1, token=tokens[name])))
            welcome = protocol.parse_server_text(socket.recv(timeout=30))
        driver = SimulatedDriver(OFFICE, WIDTH)
        asyncio.run(driver.start(welcome.pose))
        capture = asyncio.run(driver.capture())
        # The anchor keeps its first goal and never captures: the mission stays running
        # whatever the fuzzed robot's poses make the planner decide for it.
        done = threading.Event()
        keeper = threading.Thread(target=_keep_alive, args=(anchor, done), daemon=True)
        keeper.start()
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        state = {"next_index": 0, "seq": BARRIER_SEQ}

        @settings(max_examples=60, deadline=None)
        @given(recipe=RECIPES, value=JSON_VALUES)
        def answers_every_message(recipe, value):
            message = build(recipe, value, capture, state["next_index"])
            expected = verdict(message, state["next_index"])
            state["seq"] += 1
            ws.send(message)
            ws.send(protocol.encode_text(protocol.Heartbeat(seq=state["seq"])))
            replies = []
            while True:
                raw = ws.recv(timeout=30)
                if isinstance(raw, bytes):
                    assert isinstance(protocol.decode_binary(raw)[0], protocol.PatchHeader)
                    continue
                reply = protocol.parse_server_text(raw)  # every reply is a valid message
                if isinstance(reply, protocol.Heartbeat) and reply.seq == state["seq"]:
                    break
                assert not isinstance(reply, protocol.Stop), reply.reason
                replies.append(reply)
            errors = [r for r in replies if isinstance(r, protocol.Error)]
            acks = [r for r in replies if isinstance(r, protocol.Ack)]
            assert len(errors) == (expected == "error"), (recipe, errors)
            assert len(acks) == (expected == "ack"), (recipe, acks)
            if expected == "echo":
                assert any(isinstance(r, protocol.Heartbeat) for r in replies)
            if acks and acks[0].index == state["next_index"]:
                state["next_index"] += 1

        try:
            answers_every_message()
        finally:
            done.set()
            keeper.join(10)
    mission = client.get(f"/api/missions/{mid}").json()
    assert mission["status"] == "running", mission["termination"]
    indices = [p["index"] for p in robot_rows(client, mid, "fuzz")]
    assert indices == list(range(state["next_index"]))


def _keep_alive(ws, done: threading.Event) -> None:
    """A quiet robot: reads what it is sent and beats every few seconds until done."""
    beat = time.monotonic()
    while not done.is_set():
        try:
            ws.recv(timeout=0.5)
        except TimeoutError:
            pass
        except websockets.ConnectionClosed:
            return
        if time.monotonic() - beat > 3:
            ws.send(protocol.encode_text(protocol.Heartbeat(seq=1)))
            beat = time.monotonic()


def test_a_robot_that_keeps_sending_bad_messages_is_closed_and_its_mission_goes_on(server, client):
    robots = [{"name": "broken", "kind": "remote"}, {"name": "steady", "kind": "remote"}]
    created = client.post("/api/missions", json=team_mission("broken", robots, None)).json()
    mid = created["id"]
    tokens = {r["name"]: r["token"] for r in created["robots"]}
    url = f"{server.ws_url}/api/robots/connect"
    connect = websockets.sync.client.connect
    with connect(url) as ws, connect(url) as steady:
        for socket, name in ((steady, "steady"), (ws, "broken")):
            socket.send(protocol.encode_text(protocol.Hello(protocol=1, token=tokens[name])))
            assert isinstance(protocol.parse_server_text(socket.recv(timeout=30)), protocol.Welcome)
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        off_map = pose_text(x=1e6, y=0.0, yaw=0.0)
        errors = []
        with pytest.raises(websockets.ConnectionClosed) as closed:
            for _ in range(sockets.MAX_REFUSALS + 1):
                ws.send(off_map)
            while True:
                reply = ws.recv(timeout=30)
                if isinstance(reply, str):
                    errors.append(protocol.parse_server_text(reply))
        mission = client.get(f"/api/missions/{mid}").json()
        assert mission["status"] == "running", mission["termination"]
        steady.send(protocol.encode_text(protocol.Heartbeat(seq=7)))
        replies = []
        while not replies or not isinstance(replies[-1], protocol.Heartbeat):
            raw = steady.recv(timeout=30)
            replies += [protocol.parse_server_text(raw)] if isinstance(raw, str) else []
        assert replies[-1].seq == 7  # its teammate is still served
    refusals = [e for e in errors if isinstance(e, protocol.Error)]
    assert len(refusals) == sockets.MAX_REFUSALS + 2  # each one, then the limit's
    assert closed.value.rcvd.code == protocol.CLOSE_PROTOCOL_ERROR
    reason = closed.value.rcvd.reason
    assert reason.startswith(f"{sockets.MAX_REFUSALS + 1} refused messages in 60 s, last: ")
    assert refusals[-1].message.startswith(reason)
    client.post(f"/api/missions/{mid}/stop").raise_for_status()


def test_a_panorama_before_the_mission_starts_is_refused_and_the_team_completes(server, client):
    """An upload before `start` was stored and acknowledged, and one that filled the budget
    ended the mission from `created`, an illegal transition: the mission failed, with its
    simulated teammate's work, and could neither start nor stop."""
    body = team_mission("early", [{"name": "early", "kind": "remote"}, {"name": "sim"}], 3)
    created = client.post("/api/missions", json=body).json()
    mid = created["id"]
    token = next(r["token"] for r in created["robots"] if r["name"] == "early")

    async def early_robot():
        async with websockets.connect(f"{server.ws_url}/api/robots/connect") as ws:
            await ws.send(protocol.encode_text(protocol.Hello(protocol=1, token=token)))
            welcome = protocol.parse_server_text(await ws.recv())
            driver = SimulatedDriver(OFFICE, welcome.panorama_width)
            await driver.start(welcome.pose)
            capture = await driver.capture()
            await ws.send(capture_frame(capture, welcome.next_index))
            refused = await answer(ws)
            stored = await asyncio.to_thread(robot_rows, client, mid, "early")
            status = (await asyncio.to_thread(client.get, f"/api/missions/{mid}")).json()
            (await asyncio.to_thread(client.post, f"/api/missions/{mid}/start")).raise_for_status()
            return refused, stored, status["status"], await serve(ws, driver, 0)

    refused, stored, status, reason = asyncio.run(asyncio.wait_for(early_robot(), 240))
    assert isinstance(refused, protocol.Error)
    assert refused.message == (
        "panorama 0 refused: the mission has not started: panoramas are taken only once it runs"
    )
    assert stored == [] and status == "created"
    assert reason == "panorama budget reached"
    done = wait_status(client, mid, {"completed", "failed"})
    assert done["status"] == "completed" and done["panorama_count"] == 3


def test_a_robot_that_cannot_take_its_first_panorama_is_stopped_not_sent_it_forever(server, client):
    """goal_failed on the first goal (the robot's own place) sent the same goal back at
    once, without end (200 goals in half a second, each one a stored event)."""
    body = team_mission("stuck", [{"name": "stuck", "kind": "remote"}], None)
    created = client.post("/api/missions", json=body).json()
    mid, token = created["id"], created["robots"][0]["token"]

    async def stuck_robot():
        goals = []
        async with websockets.connect(f"{server.ws_url}/api/robots/connect") as ws:
            await ws.send(protocol.encode_text(protocol.Hello(protocol=1, token=token)))
            welcome = protocol.parse_server_text(await ws.recv())
            (await asyncio.to_thread(client.post, f"/api/missions/{mid}/start")).raise_for_status()
            while True:
                raw = await asyncio.wait_for(ws.recv(), 30)
                message = protocol.parse_server_text(raw) if isinstance(raw, str) else None
                if isinstance(message, protocol.Goal):
                    goals.append((message.x, message.y))
                    failed = protocol.GoalFailed(goal_id=message.goal_id, reason="cannot turn")
                    await ws.send(protocol.encode_text(failed))
                elif isinstance(message, protocol.Hold | protocol.Stop):
                    return welcome, goals, message

    welcome, goals, last = asyncio.run(asyncio.wait_for(stuck_robot(), 120))
    from server.missions.core import FAILED_GOAL_TRIES

    assert goals == [tuple(welcome.pose[:2])] * FAILED_GOAL_TRIES
    assert last.reason.startswith(
        f"its first panorama, where it stands, failed {FAILED_GOAL_TRIES} times"
    )
    done = wait_status(client, mid, {"completed", "failed"})
    assert done["status"] == "completed" and done["termination"] == last.reason


@pytest.mark.parametrize("when", ["before start", "while running"])
def test_a_robot_replaced_by_its_newer_connection_is_not_lost_and_gets_a_goal(server, client, when):
    """The old connection's end used to mark the robot lost under its new connection (5 of
    6 tries before start), so starting the mission gave it no goal."""
    body = team_mission("twice", [{"name": "twice", "kind": "remote"}], None)
    created = client.post("/api/missions", json=body).json()
    mid, token = created["id"], created["robots"][0]["token"]
    url = f"{server.ws_url}/api/robots/connect"
    hello = protocol.encode_text(protocol.Hello(protocol=1, token=token))
    connect = websockets.sync.client.connect
    with connect(url) as first:
        first.send(hello)
        assert isinstance(protocol.parse_server_text(first.recv(timeout=30)), protocol.Welcome)
        if when == "while running":
            client.post(f"/api/missions/{mid}/start").raise_for_status()
        with connect(url) as second:
            second.send(hello)
            with pytest.raises(websockets.ConnectionClosed) as closed:
                while True:
                    first.recv(timeout=30)
            assert closed.value.rcvd.code == protocol.CLOSE_REPLACED
            replies = [protocol.parse_server_text(second.recv(timeout=30))]
            time.sleep(0.5)  # the old connection's end has been handled by now
            robot = client.get(f"/api/missions/{mid}").json()["robots"][0]
            assert robot["state"] != "lost", robot
            if when == "before start":
                client.post(f"/api/missions/{mid}/start").raise_for_status()
            while not isinstance(replies[-1], protocol.Goal):
                raw = second.recv(timeout=30)
                if isinstance(raw, str):
                    replies.append(protocol.parse_server_text(raw))
    assert isinstance(replies[0], protocol.Welcome)
    client.post(f"/api/missions/{mid}/stop").raise_for_status()
