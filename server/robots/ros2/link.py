"""The adapter's Zenoh session: the robot's latest samples and action calls with time-outs.

Subscriber callbacks run on Zenoh's threads; they only keep the newest payload of each topic
with its arrival count, and the asyncio side decodes. A query's replies come back through a
callback to an asyncio future, so no thread waits on the network. A lost router is noticed
by the session having no router or peer; Zenoh reconnects by itself and the subscriptions
survive, so the adapter only waits, with a message, and retries.
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
from dataclasses import dataclass

log = logging.getLogger("vantage.ros2")


class LinkError(RuntimeError):
    """The robot did not answer over Zenoh (router lost, action server missing, time-out)."""


@dataclass
class Latest:
    """A topic's newest payload, how many have arrived and when the last did (monotonic s)."""

    payload: bytes | None = None
    count: int = 0
    at_s: float = 0.0


def zenoh_config(endpoint: str, mode: str):
    """A client or peer session connecting to `endpoint` (tcp/HOST:PORT), no multicast."""
    import zenoh

    endpoint = endpoint if "/" in endpoint else f"tcp/{endpoint}"
    return zenoh.Config.from_json5(
        json.dumps(
            {
                "mode": mode,
                "connect": {"endpoints": [endpoint]},
                # Scouting would find other sessions on the LAN; the robot is the endpoint.
                "scouting": {"multicast": {"enabled": False}},
            }
        )
    )


class ZenohLink:
    """One Zenoh session to the robot's router or bridge."""

    def __init__(self, endpoint: str, mode: str = "client"):
        self.endpoint = endpoint
        self.mode = mode
        self.session = None
        self._latest: dict[str, Latest] = {}
        self._lock = threading.Lock()
        self._subscribers = []

    def open(self) -> None:
        """Raises LinkError when no router answers at the endpoint."""
        import zenoh

        try:
            self.session = zenoh.open(zenoh_config(self.endpoint, self.mode))
        except zenoh.ZError as exc:
            raise LinkError(f"no Zenoh router at {self.endpoint} ({exc})") from None

    async def open_with_retry(self, initial_s: float, max_s: float) -> None:
        delay = initial_s
        while True:
            try:
                await asyncio.to_thread(self.open)
                return
            except LinkError as exc:
                log.warning("%s; retrying in %.1f s", exc, delay)
                await asyncio.sleep(delay)
                delay = min(max_s, delay * 2)

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None

    def connected(self) -> bool:
        """The session reaches a router or a peer (the bridge); False once closed (a query's
        end may be reported on a Zenoh thread after close)."""
        session = self.session
        if session is None:
            return False
        info = session.info
        return bool(list(info.routers_zid()) or list(info.peers_zid()))

    # -- topics -------------------------------------------------------------------------

    def subscribe(self, key: str, on_payload=None) -> None:
        """Keep key's newest payload; on_payload(bytes), if given, also sees each one (on a
        Zenoh thread: it must be quick and raise nothing)."""
        with self._lock:
            self._latest.setdefault(key, Latest())

        def keep(sample, key=key) -> None:
            payload = sample.payload.to_bytes()
            with self._lock:
                latest = self._latest[key]
                latest.payload, latest.at_s = payload, time.monotonic()
                latest.count += 1
            if on_payload is not None:
                on_payload(payload)

        self._subscribers.append(self.session.declare_subscriber(key, keep))

    def latest(self, key: str) -> Latest:
        with self._lock:
            got = self._latest[key]
            return Latest(got.payload, got.count, got.at_s)

    # -- queries ------------------------------------------------------------------------

    async def call(self, key: str, payload: bytes, timeout_s: float) -> bytes:
        """The first reply's payload to a query on key; LinkError on none within timeout_s."""
        import zenoh

        loop = asyncio.get_running_loop()
        done: asyncio.Future = loop.create_future()

        def settle(result) -> None:
            if not done.done():
                if isinstance(result, Exception):
                    done.set_exception(result)
                else:
                    done.set_result(result)

        def on_reply(reply) -> None:
            if reply.ok is not None:
                result = reply.ok.payload.to_bytes()
            else:
                result = LinkError(f"{key} answered with an error: {reply.err.payload.to_string()}")
            loop.call_soon_threadsafe(settle, result)

        def on_end() -> None:
            why = "the router is lost" if not self.connected() else "is its server running?"
            if not loop.is_closed():
                loop.call_soon_threadsafe(
                    settle, LinkError(f"no reply on {key} within {timeout_s:g} s ({why})")
                )

        self.session.get(
            key,
            zenoh.handlers.Callback(on_reply, on_end),
            payload=payload,
            timeout=timeout_s,
        )
        return await done
