"""Recording from the wire: every sample of some robots' Zenoh keys into a `Recording`.

The Zenoh callbacks run on Zenoh's own network thread (`indirect=False`) and do the
least they can: stamp the arrival (wall clock, ns), copy the bytes and append them to
one queue (a bounded one: a sample that does not fit is counted, never waited for).
`drain()`, on the event loop, decodes and writes; a payload that does not decode is
counted and skipped. `virgort record` and `virgort view` run it (`cli/record.py`).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import zenoh
from foxglove import messages as fm

from virgort.record import channels as ch
from virgort.record.writer import Recording, wall_ns
from virgort.transport import codec
from virgort.transport import keys as k

MAX_QUEUED = 200_000  # samples waiting to be written (~20 s of 10 robots at full rate)
DRAIN_PERIOD_S = 0.05
DETECTED = frozenset({"braking", "stopping"})  # a transition into these is a detection
MARK_DIAMETER_M = 0.02
DETECTION_COLOR = fm.Color(r=0.9, g=0.1, b=0.1, a=1.0)
INTERMEDIATE_COLOR = fm.Color(r=0.1, g=0.8, b=0.2, a=1.0)

# The keys a wire recorder follows, under virgo/<robot>/.
WIRE_KEYS = (k.SENSOR_MAG, k.STATE_POSE, k.PLANT_STATUS, k.DRIVE_WHEELS,
             k.RUNTIME_STATUS, k.RUNTIME_EVENTS)


class WireRecorder:
    """Subscribes to `robots`' keys on a session and writes each sample into `rec`.
    `counts` (written, per `<robot>/<key>`), `decode_errors` (the same) and `dropped` (queue full)
    say what became of every sample that arrived."""

    def __init__(self, rec: Recording, robots: Sequence[str]) -> None:
        self.rec = rec
        self.robots = list(robots)
        self._queue: deque[tuple[int, str, str, bytes]] = deque()
        self._subs: list[Any] = []
        names = [f"{robot}/{key}" for robot in self.robots for key in WIRE_KEYS]
        self.counts: dict[str, int] = dict.fromkeys(names, 0)  # "<robot>/<key>" → written
        self.decode_errors: dict[str, int] = dict.fromkeys(names, 0)
        self.dropped = 0
        self._last_pose: dict[str, tuple[float, float]] = {}
        self._marks: dict[str, list[fm.SceneEntity]] = {}
        self._last_intermediate: dict[str, tuple[float, float]] = {}
        self._static: dict[str, list[fm.SceneEntity]] = {}
        self._write: dict[str, Callable[[str, bytes, int], None]] = {
            k.SENSOR_MAG: self._mag, k.STATE_POSE: self._pose,
            k.PLANT_STATUS: self._plant_status, k.DRIVE_WHEELS: self._wheels,
            k.RUNTIME_STATUS: self._runtime_status, k.RUNTIME_EVENTS: self._event}

    # ---------------------------------------------------------------- Zenoh side

    def _callback(self, robot: str, key: str) -> Callable[[zenoh.Sample], None]:
        queue = self._queue

        def on_sample(sample: zenoh.Sample) -> None:  # Zenoh's network thread: no waiting
            if len(queue) >= MAX_QUEUED:
                self.dropped += 1
                return
            queue.append((wall_ns(), robot, key, sample.payload.to_bytes()))
        return on_sample

    def subscribe(self, session: zenoh.Session) -> None:
        """Declare one subscriber per robot and key (undeclared by `close`)."""
        for robot in self.robots:
            keys = k.RobotKeys(robot)
            for key in WIRE_KEYS:
                handler = zenoh.handlers.Callback(self._callback(robot, key), indirect=False)
                self._subs.append(session.declare_subscriber(f"{keys.base}/{key}", handler))

    def close(self) -> None:
        for s in self._subs:
            with contextlib.suppress(zenoh.ZError):
                s.undeclare()
        self._subs.clear()

    # ---------------------------------------------------------------- loop side

    def drain(self) -> int:
        """Decode and write every queued sample; how many were taken."""
        n = 0
        while True:
            try:
                log_ns, robot, key, payload = self._queue.popleft()
            except IndexError:
                return n
            n += 1
            try:
                self._write[key](robot, payload, log_ns)
            except codec.DecodeError:
                self.decode_errors[f"{robot}/{key}"] += 1
                continue
            self.counts[f"{robot}/{key}"] += 1

    async def run(self, period_s: float = DRAIN_PERIOD_S,
                  stop: asyncio.Event | None = None) -> None:
        """`drain()` every `period_s` until cancelled (or `stop` is set), and once more
        on the way out."""
        try:
            while stop is None or not stop.is_set():
                self.drain()
                await asyncio.sleep(period_s)
        finally:
            self.drain()

    # ---------------------------------------------------------------- per key

    def _mag(self, robot: str, payload: bytes, log_ns: int) -> None:
        self.rec.mag(robot, codec.decode_mag(payload), log_ns)

    def _pose(self, robot: str, payload: bytes, log_ns: int) -> None:
        p = codec.decode_pose(payload)
        self._last_pose[robot] = (p.x, p.y)
        self.rec.pose(robot, p, log_ns)

    def _plant_status(self, robot: str, payload: bytes, log_ns: int) -> None:
        self.rec.plant_status(robot, codec.decode_plant_status(payload), log_ns)

    def _wheels(self, robot: str, payload: bytes, log_ns: int) -> None:
        self.rec.wheels(robot, codec.decode_wheels(payload), log_ns)

    def _runtime_status(self, robot: str, payload: bytes, log_ns: int) -> None:
        d = codec.decode_record(payload)
        t, seq = float(d.pop("t")), int(d.pop("seq"))
        self.rec.runtime_status(robot, t, seq, d, log_ns)

    def _event(self, robot: str, payload: bytes, log_ns: int) -> None:
        d = codec.decode_event(payload)
        t, seq, kind = float(d.pop("t")), int(d.pop("seq")), str(d.pop("kind"))
        self.rec.event(robot, t, seq, kind, d, log_ns)
        if kind == "transition":
            self.rec.transition(robot, d, log_ns)
            self._mark(robot, d, log_ns)

    # ---------------------------------------------------------------- scene

    def set_scene(self, robot: str, entities: list[fm.SceneEntity]) -> None:
        """The robot's static scene (obstacles, walls, its plan), logged by `scene()`."""
        self._static[robot] = list(entities)

    def scene(self, log_ns: int | None = None) -> None:
        """Log every robot's scene: the static one, detection points, intermediate
        waypoints (again for a live viewer that connected since)."""
        t = wall_ns() if log_ns is None else log_ns
        for robot in self.robots:
            entities = self._static.get(robot, []) + self._marks.get(robot, [])
            if entities:
                self.rec.scene(robot, entities, t)

    def _mark(self, robot: str, tr: dict[str, Any], log_ns: int) -> None:
        """A detection point (the pose when the protocol left tracking for a stop) and
        an intermediate waypoint, as spheres on the robot's scene."""
        marks = self._marks.setdefault(robot, [])
        ts = fm.Timestamp(log_ns // 1_000_000_000, log_ns % 1_000_000_000)
        found: list[tuple[str, float, float, fm.Color]] = []
        pose = self._last_pose.get(robot)
        if tr.get("to") in DETECTED and pose is not None:
            found.append(("detection", pose[0], pose[1], DETECTION_COLOR))
        pi = tr.get("intermediate")  # carried by every transition until the next detection
        if isinstance(pi, list) and len(pi) == 2 and all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in pi) and (
                self._last_intermediate.get(robot) != (pi[0], pi[1])):
            self._last_intermediate[robot] = (pi[0], pi[1])
            found.append(("intermediate", float(pi[0]), float(pi[1]), INTERMEDIATE_COLOR))
        for what, x, y, color in found:
            size = fm.Vector3(x=MARK_DIAMETER_M, y=MARK_DIAMETER_M, z=MARK_DIAMETER_M)
            marks.append(fm.SceneEntity(
                timestamp=ts, frame_id=ch.WORLD_FRAME, id=f"{what}/{len(marks)}",
                spheres=[fm.SpherePrimitive(pose=fm.Pose(
                    position=fm.Vector3(x=x, y=y, z=0.5 * MARK_DIAMETER_M),
                    orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                    size=size, color=color)]))
        if found:
            self.scene(log_ns)

    # ---------------------------------------------------------------- report

    def summary(self) -> str:
        """One line: messages written per key, decode errors, samples dropped."""
        written = ", ".join(f"{key} {n}" for key, n in self.counts.items())
        bad = sum(self.decode_errors.values())
        where = "" if bad == 0 else " (" + ", ".join(
            f"{key} {n}" for key, n in self.decode_errors.items() if n) + ")"
        return f"{written}; decode errors {bad}{where}; dropped {self.dropped}"
