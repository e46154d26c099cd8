"""Live view of a running graph over the Foxglove WebSocket protocol (foxglove-sdk, no ROS).

``LiveView`` is a Foxglove WebSocket server on 127.0.0.1 (default port 8765); the recorder
hands it every message it records (``readhesion run ... --foxglove [PORT]``), so the Foxglove
app (Open connection -> Foxglove WebSocket -> ws://localhost:8765) shows the run while it
runs, with the same ros2msg schemas and CDR bytes as the bag. The SDK serialises and sends in
its own native threads; the recorder's per-message cost is one call (``log``), and a topic
no client subscribes to is dropped inside the SDK.

``watch`` is a minimal protocol client (the ``websockets`` package): it subscribes to the
topics asked for and collects the messages it receives. ``readhesion bench`` uses it for the
row with a viewer connected, the tests to check what a viewer gets.
"""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from readhesion_recording.bag import message_definition

DEFAULT_PORT = 8765
"""The port the Foxglove app proposes for a Foxglove WebSocket connection."""
HOST = "127.0.0.1"
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
"""The SDK's protocol name first, then the older name other servers still speak."""
_MESSAGE_DATA = 0x01
_MESSAGE_HEADER = struct.Struct("<BIQ")  # opcode, subscription id, log time [ns]
_UNKNOWN_CHANNEL = re.compile(r"Unknown channel ID: (\d+)")


def free_port(host: str = HOST) -> int:
    """A TCP port nothing listens on now (the OS's choice)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class LiveView:
    """A Foxglove WebSocket server serving raw CDR messages under their ros2msg schemas."""

    def __init__(
        self, port: int = DEFAULT_PORT, host: str = HOST, name: str = "readhesion"
    ) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f"foxglove port {port}: must be in [0, 65535] (0 picks a free one)")
        import foxglove

        self._foxglove = foxglove
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, context=self.context
            )
        except Exception as exc:  # the SDK raises its own error type for a port in use
            raise ValueError(f"foxglove port {port}: cannot serve ({exc})") from None
        self.port = int(self.server.port)
        self._channels: dict[str, Any] = {}

    def channel(self, topic: str, type_name: str) -> Callable[[bytes, int], None]:
        """Advertise ``topic`` (once) and return its ``log(data, log_time_ns)``."""
        if topic not in self._channels:
            schema = self._foxglove.Schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode()
            )
            self._channels[topic] = self._foxglove.Channel(
                topic, schema=schema, message_encoding="cdr", context=self.context
            )
        log = self._channels[topic].log

        def send(data: bytes, log_time_ns: int) -> None:
            log(data, log_time=log_time_ns)

        return send

    def close(self) -> None:
        """Stop serving (idempotent)."""
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
        self.server.stop()


@dataclass
class Watched:
    """What ``watch`` received: per topic, the schema it was advertised with and messages."""

    schemas: dict[str, tuple[str, str, str]] = field(default_factory=dict)
    """topic -> (schema name, schema encoding, message encoding)."""
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    """topic -> [(log time ns, CDR bytes)]."""
    closed: bool = False
    """The server ended the session (its run is over)."""
    error: str = ""

    def count(self) -> int:
        """Messages received, all topics."""
        return sum(len(v) for v in self.messages.values())


def watch(
    port: int,
    topics: Iterable[str] | None,
    stop: threading.Event,
    *,
    host: str = HOST,
    connect_timeout_s: float = 20.0,
    keep: bool = True,
) -> Watched:
    """Connect to a Foxglove WebSocket server, subscribe to ``topics`` (None: all) and collect
    messages until ``stop`` is set or the server goes away (``keep=False`` only counts them)."""
    wanted = None if topics is None else set(topics)
    out = Watched()

    async def session() -> None:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed
        from websockets.typing import Subprotocol

        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                ws = await connect(
                    f"ws://{host}:{port}",
                    subprotocols=[Subprotocol(p) for p in SUBPROTOCOLS],
                    max_size=None,
                )
                break
            except OSError:
                if time.monotonic() > deadline or stop.is_set():
                    raise
                await asyncio.sleep(0.05)
        by_sub: dict[int, str] = {}
        channels: dict[int, str] = {}

        async def subscribe(ws: Any, channel_id: int) -> None:
            sub = len(by_sub) + 1
            by_sub[sub] = channels[channel_id]
            request = {"op": "subscribe", "subscriptions": [{"id": sub, "channelId": channel_id}]}
            await ws.send(json.dumps(request))

        async with ws:
            while not stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=0.1)
                except TimeoutError:
                    continue
                except ConnectionClosed:  # the server stopped: the run is over
                    out.closed = True
                    break
                if isinstance(frame, bytes):
                    if frame[0] == _MESSAGE_DATA:
                        _, sub, log_time = _MESSAGE_HEADER.unpack_from(frame)
                        bucket = out.messages.setdefault(by_sub[sub], [])
                        bucket.append((log_time, frame[_MESSAGE_HEADER.size :] if keep else b""))
                    continue
                msg = json.loads(frame)
                if msg.get("op") == "status":
                    # The SDK can answer a subscription sent right after a channel's advertise
                    # with "Unknown channel ID: N" (a race inside the server): ask again.
                    unknown = _UNKNOWN_CHANNEL.match(str(msg.get("message", "")))
                    if unknown and int(unknown.group(1)) in channels:
                        await asyncio.sleep(0.02)
                        await subscribe(ws, int(unknown.group(1)))
                    continue
                if msg.get("op") != "advertise":
                    continue
                for ch in msg["channels"]:
                    if wanted is not None and ch["topic"] not in wanted:
                        continue
                    channels[ch["id"]] = ch["topic"]
                    out.schemas[ch["topic"]] = (
                        ch["schemaName"],
                        ch.get("schemaEncoding", ""),
                        ch["encoding"],
                    )
                    await subscribe(ws, ch["id"])

    try:
        asyncio.run(session())
    except Exception as exc:  # reported, the caller decides (a viewer must not stop a run)
        out.error = f"{type(exc).__name__}: {exc}"
    return out


class Watcher:
    """``watch`` in a background thread: ``with Watcher(port) as w: ...; w.result``."""

    def __init__(self, port: int, topics: Iterable[str] | None = None, keep: bool = True) -> None:
        self.stop = threading.Event()
        self.result = Watched()
        self._thread = threading.Thread(
            target=self._run,
            args=(port, None if topics is None else list(topics), keep),
            daemon=True,
        )

    def _run(self, port: int, topics: list[str] | None, keep: bool) -> None:
        self.result = watch(port, topics, self.stop, keep=keep)

    def __enter__(self) -> Watcher:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self._thread.join(timeout=10)


def main(argv: list[str] | None = None) -> int:
    """``python -m readhesion_recording.live PORT [TOPIC ...]``: a viewer in its own process that
    subscribes (default: every topic) until SIGINT/SIGTERM, then prints one JSON line with the
    messages it received per topic (what ``readhesion bench`` runs beside a live graph). It
    prints ``watching PORT`` first, once a signal would be handled."""
    import argparse
    import signal

    parser = argparse.ArgumentParser(prog="python -m readhesion_recording.live")
    parser.add_argument("port", type=int)
    parser.add_argument("topics", nargs="*")
    args = parser.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"watching {args.port}", flush=True)
    got = watch(args.port, args.topics or None, stop, keep=False)
    counts = {topic: len(m) for topic, m in got.messages.items()}
    print(json.dumps({"messages": got.count(), "topics": counts, "error": got.error}), flush=True)
    return 1 if got.error else 0


if __name__ == "__main__":
    raise SystemExit(main())
