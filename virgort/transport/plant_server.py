"""The plant's side of the Zenoh link, shared by `virgort sim` and `virgort bridge`.

It publishes what the robot measures (sensor/mag, state/pose, plant/status), hands
incoming drive/wheels commands to a callback, and holds the alive/plant liveliness
token the runtime watches. Callbacks from Zenoh's thread reach asyncio only through
`loop.call_soon_threadsafe`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from virgort.errors import TransportError
from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand
from virgort.transport import codec
from virgort.transport.keys import RobotKeys, token_owner

log = logging.getLogger(__name__)

WheelsCallback = Callable[[WheelCommand], None]


class PlantServer:
    """Serve one robot's plant keys on an open session. Close it (or use `with`)."""

    def __init__(self, session: zenoh.Session, robot_id: str):
        self.keys = RobotKeys(robot_id)
        self._session = session
        self._lock = threading.Lock()
        self._callbacks: list[WheelsCallback] = []
        self.counters: dict[str, int] = {
            "wheels_received": 0, "wheels_bad": 0, "wheels_dropped": 0,
            "published": 0, "runtime_alive_changes": 0,
        }
        self.runtime_alive = False
        self._ack: int | None = None  # the newest wheel command's seq, echoed in poses
        self._runtime_cb: list[Callable[[bool], None]] = []
        try:
            # Sensor streams: newest wins, never queue stale samples behind a slow link.
            self._pub_mag = session.declare_publisher(
                self.keys.mag, congestion_control=zenoh.CongestionControl.DROP, express=True)
            self._pub_pose = session.declare_publisher(
                self.keys.pose, congestion_control=zenoh.CongestionControl.DROP, express=True)
            self._pub_status = session.declare_publisher(self.keys.plant_status)
            self._sub = session.declare_subscriber(self.keys.wheels, self._on_sample)
            self._runtimes: set[str] = set()  # owners of live alive/runtime tokens
            self._live_sub = session.liveliness().declare_subscriber(
                self.keys.alive_runtime, self._on_runtime_live, history=True)
            self._token = session.liveliness().declare_token(
                self.keys.plant_token(str(session.zid())))
        except zenoh.ZError as exc:
            raise TransportError(f"plant server for {robot_id}: {exc}") from exc
        self._closed = False

    # -- publishing (any thread) -------------------------------------------

    def publish_mag(self, m: MagSample) -> None:
        self._put(self._pub_mag, codec.encode_mag(m))

    def publish_pose(self, p: Pose) -> None:
        self._put(self._pub_pose, codec.encode_pose(p, self._ack))

    def publish_status(self, s: PlantStatus) -> None:
        self._put(self._pub_status, codec.encode_plant_status(s))

    def _put(self, pub: zenoh.Publisher, payload: bytes) -> None:
        if self._closed:
            return
        try:
            pub.put(payload)
        except zenoh.ZError as exc:
            raise TransportError(f"publish failed: {exc}") from exc
        self.counters["published"] += 1

    # -- commands -----------------------------------------------------------

    def on_wheels(self, callback: WheelsCallback, *,
                  loop: asyncio.AbstractEventLoop | None = None) -> None:
        """Call `callback(cmd)` for every valid wheel command. With `loop`, the call is
        made in that loop (via call_soon_threadsafe); without, on Zenoh's thread, where it
        must not block."""
        deliver = callback
        if loop is not None:

            def deliver(cmd: WheelCommand) -> None:
                try:
                    loop.call_soon_threadsafe(callback, cmd)
                except RuntimeError:  # the loop is closed: we are shutting down
                    self.counters["wheels_dropped"] += 1

        with self._lock:
            self._callbacks.append(deliver)

    def on_runtime_alive(self, callback: Callable[[bool], None]) -> None:
        """Call `callback(alive)` (on Zenoh's thread) when the runtime's token comes or goes."""
        with self._lock:
            self._runtime_cb.append(callback)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            cmd = codec.decode_wheels(sample.payload.to_bytes())
        except codec.DecodeError as exc:
            self.counters["wheels_bad"] += 1
            log.debug("bad wheel command dropped: %s", exc)
            return
        self.counters["wheels_received"] += 1
        self._ack = cmd.seq  # a plain store: atomic; the publishing thread reads it
        with self._lock:
            callbacks = list(self._callbacks)
        for cb in callbacks:
            cb(cmd)

    def _on_runtime_live(self, sample: zenoh.Sample) -> None:
        owner = token_owner(str(sample.key_expr))
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._runtimes.add(owner)
            else:
                self._runtimes.discard(owner)
            alive = bool(self._runtimes)
        if alive == self.runtime_alive:
            return
        self.runtime_alive = alive
        self.counters["runtime_alive_changes"] += 1
        with self._lock:
            callbacks = list(self._runtime_cb)
        for cb in callbacks:
            cb(alive)

    # -- lifetime -----------------------------------------------------------

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for entity in (self._token, self._live_sub, self._sub, self._pub_status,
                       self._pub_pose, self._pub_mag):
            # The session may already be closed, which undeclares everything anyway.
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()

    def __enter__(self) -> PlantServer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
