"""`ZenohPlant`: the runtime's `Plant` when the robot (sim or serial bridge) is another
process reached over Zenoh.

Subscribers decode on Zenoh's thread and hand values to the runtime's ports only through
`loop.call_soon_threadsafe`; wheel commands are published at once. The plant's liveliness
token (alive/plant/<zid>) drives `link_ok`; this side holds alive/runtime/<zid>. Every
token carries its session's id, so `conflicts()` can say when another runtime drives
the same robot ("runtime") or two plants claim it ("plant").
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from virgort.errors import TransportError
from virgort.messages import Pose, WheelCommand
from virgort.runtime.plant import PlantPorts
from virgort.transport import codec
from virgort.transport.acks import CommandAcks
from virgort.transport.keys import ROOT, STATE_POSE, RobotKeys, robot_of, token_owner

log = logging.getLogger(__name__)


class ZenohPlant:
    """A robot behind Zenoh, seen through the `Plant` interface."""

    def __init__(self, session: zenoh.Session, robot_id: str,
                 on_link_change: Callable[[bool], None] | None = None,
                 max_unacked_s: float | None = None, neighbours: bool = False):
        self.keys = RobotKeys(robot_id)
        self._session = session
        self._plant_alive = False
        self._lock = threading.Lock()
        self._plants: set[str] = set()  # owners of live alive/plant tokens
        self._runtimes: set[str] = set()  # owners of live alive/runtime tokens, ours excluded
        self._on_link_change = on_link_change
        self._loop: asyncio.AbstractEventLoop | None = None
        # With a maximum age, a wheel command the plant has not acknowledged for longer
        # makes the link count as down (`stale:link`): see `virgort.transport.acks`.
        self.acks = None if max_unacked_s is None else CommandAcks(max_unacked_s)
        self._follow_neighbours = neighbours  # the other robots' poses (right of way)
        self.counters: dict[str, int] = {
            "mag": 0, "pose": 0, "status": 0, "bad_payload": 0, "dropped": 0,
            "wheels_sent": 0, "link_changes": 0,
        }
        try:
            self._pub_wheels = session.declare_publisher(
                self.keys.wheels, express=True,
                congestion_control=zenoh.CongestionControl.DROP)
            self.owner = str(session.zid())
            self._token = session.liveliness().declare_token(
                self.keys.runtime_token(self.owner))
            self._runtime_sub = session.liveliness().declare_subscriber(
                self.keys.alive_runtime, self._on_runtime_live, history=True)
        except zenoh.ZError as exc:
            raise TransportError(f"zenoh plant {robot_id}: {exc}") from exc

    def link_ok(self) -> bool:
        return self._plant_alive and (self.acks is None or self.acks.ok(time.monotonic()))

    def conflicts(self) -> tuple[str, ...]:
        """"runtime" while another runtime's token for this robot is alive, "plant"
        while more than one plant's is: either way two parties claim one robot."""
        with self._lock:
            out = ("runtime",) if self._runtimes else ()
            return out + (("plant",) if len(self._plants) > 1 else ())

    def _on_runtime_live(self, sample: zenoh.Sample) -> None:
        owner = token_owner(str(sample.key_expr))
        if owner == self.owner:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._runtimes.add(owner)
            else:
                self._runtimes.discard(owner)
            others = sorted(self._runtimes)
        if sample.kind == zenoh.SampleKind.PUT:
            log.warning("robot %s: another runtime is alive (%s); holding the robot",
                        self.keys.robot_id, owner or "unnamed")
        else:
            log.warning("robot %s: runtime %s gone; other runtimes: %s", self.keys.robot_id,
                        owner or "unnamed", others or "none")

    def command_wheels(self, cmd: WheelCommand) -> None:
        try:
            self._pub_wheels.put(codec.encode_wheels(cmd))
        except zenoh.ZError as exc:
            raise TransportError(f"wheel command not sent: {exc}") from exc
        self.counters["wheels_sent"] += 1
        if self.acks is not None:
            self.acks.sent(cmd.seq, time.monotonic())

    def _decode_pose(self, payload: bytes) -> Pose:
        pose, ack = codec.decode_pose_ack(payload)
        if ack is not None and self.acks is not None:
            self.acks.acked(ack, time.monotonic())
        return pose

    async def run(self, ports: PlantPorts) -> None:
        loop = asyncio.get_running_loop()
        self._loop = loop
        subs: list[Any] = []

        def deliver(kind: str, send: Callable[[Any], Any],
                    decode: Callable[[bytes], Any],
                    wake: bool = True) -> Callable[[zenoh.Sample], None]:
            def on_sample(sample: zenoh.Sample) -> None:  # Zenoh's thread: never block
                try:
                    value = decode(sample.payload.to_bytes())
                except codec.DecodeError as exc:
                    self.counters["bad_payload"] += 1
                    log.debug("%s: bad payload dropped: %s", kind, exc)
                    return
                if not wake:
                    send(value)  # post_threadsafe: no loop wake-up, readers poll
                    self.counters[kind] += 1
                    return
                try:
                    loop.call_soon_threadsafe(send, value)
                except RuntimeError:  # loop closed while shutting down
                    self.counters["dropped"] += 1
                    return
                self.counters[kind] += 1
            return on_sample

        try:
            subs.append(self._session.declare_subscriber(
                self.keys.mag, deliver("mag", ports.mag.send, codec.decode_mag)))
            # The sensing task waits on each magnetometer sample, so those wake the loop;
            # pose and plant status are polled (controller 50 Hz, commander 10 Hz), so
            # they are only posted: ~110 fewer loop wake-ups a second.
            subs.append(self._session.declare_subscriber(
                self.keys.pose,
                deliver("pose", ports.pose.post_threadsafe, self._decode_pose, wake=False)))
            subs.append(self._session.declare_subscriber(
                self.keys.plant_status,
                deliver("status", ports.status.post_threadsafe, codec.decode_plant_status,
                        wake=False)))
            subs.append(self._session.liveliness().declare_subscriber(
                self.keys.alive_plant, self._on_live, history=True))
            if self._follow_neighbours:
                subs.append(self._session.declare_subscriber(
                    f"{ROOT}/*/{STATE_POSE}", self._on_neighbour(ports)))
        except zenoh.ZError as exc:
            raise TransportError(f"zenoh plant {self.keys.robot_id}: {exc}") from exc
        try:
            await asyncio.Event().wait()  # the subscribers do the work until cancelled
        finally:
            for s in subs:
                with contextlib.suppress(zenoh.ZError):
                    s.undeclare()

    def _on_neighbour(self, ports: PlantPorts) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:  # Zenoh's thread: never block
            rid = robot_of(str(sample.key_expr))
            if rid is None or rid == self.keys.robot_id:
                return
            try:
                pose, _ = codec.decode_pose_ack(sample.payload.to_bytes())
            except codec.DecodeError:
                self.counters["bad_payload"] += 1
                return
            ports.neighbours.update(rid, pose)
        return on_sample

    def _on_live(self, sample: zenoh.Sample) -> None:
        owner = token_owner(str(sample.key_expr))
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._plants.add(owner)
            else:
                self._plants.discard(owner)
            alive = bool(self._plants)
            several = len(self._plants) > 1
        if several:
            log.warning("robot %s: %d plants alive; holding the robot", self.keys.robot_id,
                        len(self._plants))
        if alive == self._plant_alive:
            return
        # A plain bool store is atomic; readers on the loop thread see it next tick.
        self._plant_alive = alive
        self.counters["link_changes"] += 1
        log.info("plant %s %s", self.keys.robot_id, "alive" if alive else "gone")
        if self._on_link_change is not None and self._loop is not None:
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(self._on_link_change, alive)

    def close(self) -> None:
        for e in (self._token, self._runtime_sub, self._pub_wheels):
            with contextlib.suppress(zenoh.ZError):
                e.undeclare()

    async def __aenter__(self) -> ZenohPlant:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        self.close()
