"""WebSockets: the robot protocol (/api/robots/connect) and operator event streams."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections import deque

from fastapi import APIRouter, WebSocket
from sqlalchemy.exc import DBAPIError
from starlette.websockets import WebSocketDisconnect

from server.api.deps import accept_with_key
from server.missions.states import MissionStatus
from server.robots import protocol
from server.robots.fleet import RobotLink
from server.storage import crud
from server.storage.db import driver_reason

log = logging.getLogger("vantage.api")
router = APIRouter(prefix="/api", tags=["sockets"])
CLOSE_BAD_QUERY = 4400
"""An event stream's query is not one (the stream's 422)."""
MAX_EVENT_ID = 2**63 - 1
MAX_REFUSALS = 100
REFUSAL_WINDOW_S = 60.0
"""A robot with more than MAX_REFUSALS refused messages within REFUSAL_WINDOW_S is closed
(4003, with the count and the last reason): it is broken, and every refusal costs the
server a parse and a reply. Its mission goes on; it may connect again."""


def _sim_robot(service, token: str):
    """A simulated robot of a live mission, by the token the server gave it when it
    started it (API tokens are in the database)."""
    for runner in list(service.runners.values()):
        robot_id = runner.sims.robot_for(token)
        if robot_id is not None:
            return robot_id, runner.id, runner.status.value
    return None


def _robot_row(sessions, token: str):
    with sessions() as session:
        robot = crud.robot_by_token(session, token=token)
        if robot is None:
            return None
        return robot.id, robot.mission_id, robot.mission.status


@router.websocket("/robots/connect")
async def robot_connect(websocket: WebSocket) -> None:
    """One robot's connection: hello, then its messages until it leaves or the mission ends.

    A refused message (ProtocolError) gets an `error` with the reason and the connection
    stays open; nothing of it reaches the database or the mission core. Only a refused
    hello closes (4003): without it the stream means nothing. Any other exception is the
    server's own fault, and fails the mission.
    """
    app = websocket.app
    service = app.state.service
    if not await accept_with_key(websocket):
        return
    link = RobotLink(websocket)
    runner = robot = None
    close_code, close_reason = protocol.CLOSE_NORMAL, ""
    try:
        hello = await _receive_hello(websocket)
        if hello.protocol not in protocol.SUPPORTED_VERSIONS:
            supported = ", ".join(map(str, sorted(protocol.SUPPORTED_VERSIONS)))
            await link.close(
                protocol.CLOSE_BAD_VERSION,
                f"protocol {hello.protocol} unsupported (server speaks {supported})",
            )
            return
        found = _sim_robot(service, hello.token) or await asyncio.to_thread(
            _robot_row, app.state.sessions, hello.token
        )
        if found is None:
            await link.close(protocol.CLOSE_BAD_TOKEN, "unknown robot token")
            return
        robot_id, mission_id, status = found
        if service.is_final(status):
            await link.send(protocol.Stop(reason=f"mission is {status}"))
            await link.close(protocol.CLOSE_NORMAL, f"mission is {status}")
            return
        async with service.lock(mission_id):
            runner = await service.runner(mission_id)
            robot = await runner.attach(robot_id, link)
        if robot is None:
            return
        timeout = 3 * service.settings.heartbeat_seconds
        refused: deque[float] = deque()
        while link.open:
            message = await asyncio.wait_for(websocket.receive(), timeout)
            if message["type"] == "websocket.disconnect":
                break
            try:
                await _on_robot_message(runner, robot, link, message)
            except protocol.ProtocolError as exc:
                await link.send(protocol.Error(message=str(exc)))
                now = time.monotonic()
                refused.append(now)
                while refused[0] < now - REFUSAL_WINDOW_S:
                    refused.popleft()
                if len(refused) > MAX_REFUSALS:
                    raise protocol.ProtocolError(
                        f"{len(refused)} refused messages in {REFUSAL_WINDOW_S:g} s, last: {exc}"
                    ) from None
    except protocol.ProtocolError as exc:
        await link.send(protocol.Error(message=str(exc)))
        # A close reason is at most 123 bytes of UTF-8; the robot's own text may be in it.
        reason = str(exc).encode()[:120].decode(errors="ignore")
        close_code, close_reason = protocol.CLOSE_PROTOCOL_ERROR, reason
    except TimeoutError:
        close_code, close_reason = protocol.CLOSE_PROTOCOL_ERROR, "no message within 3 heartbeats"
    except (WebSocketDisconnect, RuntimeError):
        pass
    except DBAPIError as exc:  # the database is down a moment: not the mission's failure
        log.warning("robot connection closed, the database is unreachable: %s", driver_reason(exc))
        close_code, close_reason = protocol.CLOSE_RECONNECT, DATABASE_UNREACHABLE
    except Exception as exc:  # a server bug while handling this robot: the mission fails
        log.exception("robot connection failed")
        if runner is not None:
            await runner.finish(MissionStatus.FAILED, f"internal error: {exc!r}")
    finally:
        # The robot is lost before it is told: one that sees the close (or an operator
        # reading the mission just after) finds the mission already without it.
        if runner is not None and robot is not None:
            try:
                await runner.detach(robot, link)
            except DBAPIError as exc:  # its lost event is not stored; it is lost all the same
                log.warning("robot %s lost while the database is unreachable: %s",
                            robot.name, driver_reason(exc))  # fmt: skip
        await link.close(close_code, close_reason)


DATABASE_UNREACHABLE = "the server cannot reach its database: reconnect"
"""The close reason (1012, come back) when a robot's message could not be stored: the
robot sends its unacknowledged panorama again once it is back, so nothing is lost."""


async def _receive_hello(websocket: WebSocket) -> protocol.Hello:
    """The connection's first message, which must be a hello text frame."""
    message = await asyncio.wait_for(websocket.receive(), 15)
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", 1000))
    if message.get("text") is None:
        raise protocol.ProtocolError("the first message must be a hello text frame, not binary")
    hello = protocol.parse_robot_text(message["text"])
    if not isinstance(hello, protocol.Hello):
        raise protocol.ProtocolError(f"the first message must be hello, not {hello.type}")
    return hello


async def _on_robot_message(runner, robot, link: RobotLink, message: dict) -> None:
    """Route one message of an attached robot; ProtocolError refuses it."""
    data = message.get("bytes")
    if data is not None:
        header, payloads = protocol.decode_binary(data)
        if not isinstance(header, protocol.PanoramaUpload):
            raise protocol.ProtocolError("robots upload panoramas; patches go to robots")
        link.control_bytes += len(data) - sum(len(payloads.get(k, b"")) for k in ("color", "depth"))
        try:
            await runner.on_panorama(robot, link, header, payloads)
        except protocol.ProtocolError as exc:
            raise protocol.ProtocolError(f"panorama {header.index} refused: {exc}") from None
        return
    text = message.get("text") or ""
    link.control_bytes += len(text)
    parsed = protocol.parse_robot_text(text)
    if isinstance(parsed, protocol.Pose):
        runner.on_pose(robot, parsed)
    elif isinstance(parsed, protocol.Heartbeat):
        await link.send(parsed)
    elif isinstance(parsed, protocol.GoalFailed):
        await runner.on_goal_failed(robot, parsed)
    else:
        raise protocol.ProtocolError(f"unexpected {parsed.type}: this robot already said hello")


@router.websocket("/missions/{mission_id}/events")
async def mission_events(websocket: WebSocket, mission_id: str) -> None:
    """Snapshot, stored events after ?after=<id>, then live events, one JSON per message."""
    app = websocket.app
    service = app.state.service
    if not await accept_with_key(websocket):
        return
    given = mission_id
    mission_id = _whole_number(given)
    if mission_id is None or mission_id < 1:
        # Read here, not by FastAPI: its refusal is a bare 403 at the handshake.
        reason = f"no mission {given[:40]!r}: a mission id is an integer from 1 to 2^63 - 1"
        await websocket.close(CLOSE_BAD_QUERY, reason)
        return
    if service.bus.count() >= service.settings.max_event_streams:
        await websocket.close(1013, "too many event streams")
        return
    after = _after_id(websocket.query_params.get("after", ""))
    if after is None:
        reason = "?after= must be an event id: an integer from 0 to 2^63 - 1"
        await websocket.close(CLOSE_BAD_QUERY, reason)
        return
    queue = service.bus.subscribe(mission_id)
    try:
        stored = await asyncio.to_thread(_stored_events, app.state.sessions, mission_id, after)
        if stored is None:
            await websocket.close(4404, f"no mission {mission_id}")
            return
        last = after
        for event in stored:
            await websocket.send_text(json.dumps(event))
            last = event["id"]
        # Operators only listen; reading notices their disconnect (and the server's shutdown).
        closed = asyncio.create_task(_until_disconnect(websocket))
        try:
            while not closed.done():
                getter = asyncio.create_task(queue.get())
                await asyncio.wait({getter, closed}, return_when=asyncio.FIRST_COMPLETED)
                if not getter.done():
                    getter.cancel()
                    break
                event = getter.result()
                if event.get("id") is not None and event["id"] <= last:
                    continue
                await websocket.send_text(json.dumps(event))
        finally:
            closed.cancel()
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        service.bus.unsubscribe(mission_id, queue)
        with contextlib.suppress(Exception):
            await websocket.close()


def _after_id(text: str) -> int | None:
    """The ?after= event id (empty: 0), or None when it is not one."""
    return _whole_number(text.strip() or "0")


def _whole_number(text: str) -> int | None:
    """A database id written in decimal digits, 0 to MAX_EVENT_ID; None when it is not."""
    if not (text.isascii() and text.isdigit()) or len(text) > 19:  # no sign, "1_000", "²"
        return None
    value = int(text)
    return value if value <= MAX_EVENT_ID else None


async def _until_disconnect(websocket: WebSocket) -> None:
    while (await websocket.receive())["type"] != "websocket.disconnect":
        pass


def _stored_events(sessions, mission_id: int, after: int):
    with sessions() as session:
        if crud.get_mission(session, mission_id=mission_id) is None:
            return None
        return [
            crud.event_dict(e)
            for e in crud.events_after(
                session, mission_id=mission_id, after_id=after, limit=100_000
            )
        ]
