"""The runtime's own view, recorded (`run --record`, `scenario --record`).

A `RuntimeTap` writes one robot's runtime to a `Recording` without the runtime knowing
(it keeps its 15 records and its 400 lines): the plant it is built with is wrapped
(`TappedPlant`: the wheel commands it sends, and taps on the ports where the plant
delivers pose and plant status), and `attach` puts a detector that reports its verdicts
in the place of the runtime's (every magnetometer sample the sensing task consumed, the
verdict and the speed `v` it was given), a tap on the controller's wheel-target channel,
and a journal listener (events, protocol transitions with P_I). Status and loop
statistics are sampled at a low rate by the caller (`sample`: the scenario loop's own
ticks, or `sampling` as a task of `run`). Nothing here may stop the control: an error
while writing is logged once, counted, and the run goes on.

A tap only takes what it must take now (the log time, the clock, the journal's newest
detection, the status) and queues the write (`Recording.later`: the messages are frozen
records); the JSON is built and written by `Recording.flush`, ten times a second
(`sampling`, or the scenario loop's ticks) and at the end (`Recording.close`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from virgort.control.avoidance import WheelTarget
from virgort.detector import Detector
from virgort.messages import Detection, MagSample, PlantStatus, Pose, WheelCommand
from virgort.record import scene
from virgort.record.writer import Recording
from virgort.runtime.journal import DetectionRecord
from virgort.runtime.plant import Plant, PlantPorts
from virgort.transport.codec import jsonable

if TYPE_CHECKING:
    from virgort.config import DetectorConfig
    from virgort.runtime.clock import Clock
    from virgort.runtime.runtime import Runtime

log = logging.getLogger("virgort.record")

STATUS_HZ = 2.0  # runtime status and loop statistics, per second of the runtime's clock
# The pose as PoseInFrame and FrameTransform (for the 3D panel) at most this often, by
# the pose's own clock; the JSON pose keeps every sample. (They were half the cost.)
FRAME_PERIOD_S = 0.04
FLUSH_PERIOD_S = 0.1  # queued writes done this often by `sampling` (the runtime's clock)
FLUSH_SLICE = 16  # this many at a time, letting a task that is due run between (~0.2 ms)


class _TappedDetector(Detector):
    """The runtime's detector, reporting each (sample, v, verdict) as it decides."""

    def __init__(self, cfg: DetectorConfig,
                 report: Callable[[MagSample, float | None, Detection], None]) -> None:
        super().__init__(cfg)
        self._report = report

    def update(self, s: MagSample, v: float | None = None) -> Detection:
        det = super().update(s, v)
        self._report(s, v, det)
        return det


class TappedPlant:
    """A `Plant` that records what goes through it: the wheel commands the drivetrain
    sends, and (tapped on the ports) every pose and plant status delivered."""

    def __init__(self, inner: Plant, tap: RuntimeTap) -> None:
        self.inner = inner
        self._tap = tap

    async def run(self, ports: PlantPorts) -> None:
        ports.pose.tap(self._tap.on_pose)
        ports.status.tap(self._tap.on_plant_status)
        try:
            await self.inner.run(ports)
        finally:
            ports.pose.tap(None)
            ports.status.tap(None)

    def command_wheels(self, cmd: WheelCommand) -> None:
        self.inner.command_wheels(cmd)  # the robot first; a failure here is the runtime's
        self._tap.on_wheels(cmd)

    def link_ok(self) -> bool:
        return self.inner.link_ok()

    def conflicts(self) -> tuple[str, ...]:
        return self.inner.conflicts()


class LogTap(logging.Handler):
    """The process's log lines (those its level lets through) on a robot's log channel."""

    def __init__(self, rec: Recording, robot: str, log_ns: Callable[[], int]) -> None:
        super().__init__()
        self._rec, self._robot, self._log_ns = rec, robot, log_ns
        self._busy = False
        self.failures = 0

    def emit(self, record: logging.LogRecord) -> None:
        if self._busy:  # a line logged while writing one (a failure of ours): not again
            return
        self._busy = True
        try:
            self._rec.log(self._robot, record.levelname, record.getMessage(), record.name,
                          self._log_ns())
        except Exception:
            self.failures += 1
        finally:
            self._busy = False

    def install(self) -> LogTap:
        logging.getLogger("virgort").addHandler(self)
        return self

    def remove(self) -> None:
        logging.getLogger("virgort").removeHandler(self)


class RuntimeTap:
    """One robot's runtime view into `rec`, stamped with `log_ns()` (ns: wall time for
    `run`, the simulated time for scenarios)."""

    def __init__(self, rec: Recording, robot: str, log_ns: Callable[[], int], *,
                 status_hz: float = STATUS_HZ) -> None:
        self.rec = rec
        self.robot = robot
        self._log_ns = log_ns
        self._period = 1.0 / status_hz
        self._rt: Runtime | None = None
        self._clock: Clock | None = None
        self._next_status = -math.inf
        self._next_frame = -math.inf
        self._status_seq = 0
        self._event_seq = 0
        self._detections = 0  # detection points marked in the scene
        self._intermediates = 0
        self._last_mark: DetectionRecord | None = None
        self.failures = 0

    # ---------------------------------------------------------------- wiring

    def plant(self, plant: Plant) -> TappedPlant:
        """The plant to build the runtime with."""
        return TappedPlant(plant, self)

    def attach(self, rt: Runtime) -> None:
        """Tap `rt` (built with `plant(...)`, not yet run): its detector, its wheel
        targets, its journal; and write the config it runs with."""
        if rt.running or rt.detector.stats.samples:
            raise RuntimeError("attach a recording before the runtime runs")
        self._rt, self._clock = rt, rt.clock
        rt.detector = _TappedDetector(rt.cfg.detector, self.on_verdict)
        rt.links.wheels.tap(self.on_wheel_target)
        rt.add_event_listener(self.on_event)
        self.rec.config(self.robot, rt.cfg.model_dump(mode="json"))

    def world(self, world: dict[str, Any], robot: dict[str, Any] | None,
              with_obstacles: bool) -> None:
        """The scene at the start: the obstacles (on one robot's scene topic only) and
        this robot's path and waypoints."""
        ns = self._log_ns()
        entities = scene.obstacles(world, ns) if with_obstacles else []
        if robot is not None:
            entities += scene.path(robot, ns)
        if entities:
            self.rec.scene(self.robot, entities, ns)

    def _failed(self, what: str) -> None:
        self.failures += 1
        if self.failures == 1:  # once: a full disk would otherwise log 400 lines a second
            log.exception("%s: recording %s failed (the run goes on; later failures are "
                          "only counted)", self.robot, what)

    # ---------------------------------------------------------------- taps
    # Each `on_*` runs on the control's path (the loop, or Zenoh's thread for the pose
    # and plant status): it queues a `_write_*`, which `Recording.flush` does later.

    def on_verdict(self, s: MagSample, v: float | None, det: Detection) -> None:
        try:
            ns = self._log_ns()
            self.rec.later(self._write_verdict, s, v, det, ns)
            self._mark_detection(ns)
        except Exception:
            self._failed("a verdict")

    def _write_verdict(self, s: MagSample, v: float | None, det: Detection,
                       ns: int) -> None:
        try:
            self.rec.mag(self.robot, s, ns)
            self.rec.detection(self.robot, det, v, ns)
        except Exception:
            self._failed("a verdict")

    def on_pose(self, p: Pose) -> None:
        try:
            frames = p.t >= self._next_frame or p.t < self._next_frame - 1.0  # (a restart)
            if frames:
                self._next_frame = p.t + FRAME_PERIOD_S
            self.rec.later(self._write_pose, p, self._log_ns(), frames)
        except Exception:
            self._failed("a pose")

    def _write_pose(self, p: Pose, ns: int, frames: bool) -> None:
        try:
            self.rec.pose(self.robot, p, ns, frames=frames)
        except Exception:
            self._failed("a pose")

    def on_plant_status(self, s: PlantStatus) -> None:
        try:
            self.rec.later(self._write_plant_status, s, self._log_ns())
        except Exception:
            self._failed("a plant status")

    def _write_plant_status(self, s: PlantStatus, ns: int) -> None:
        try:
            self.rec.plant_status(self.robot, s, ns)
        except Exception:
            self._failed("a plant status")

    def on_wheels(self, cmd: WheelCommand) -> None:
        try:
            self.rec.later(self._write_wheels, cmd, self._log_ns())
        except Exception:
            self._failed("a wheel command")

    def _write_wheels(self, cmd: WheelCommand, ns: int) -> None:
        try:
            self.rec.wheels(self.robot, cmd, ns)
        except Exception:
            self._failed("a wheel command")

    def on_wheel_target(self, w: WheelTarget) -> None:
        try:
            assert self._clock is not None
            self.rec.later(self._write_wheel_target, self._clock.now(), w, self._log_ns())
        except Exception:
            self._failed("a wheel target")

    def _write_wheel_target(self, t: float, w: WheelTarget, ns: int) -> None:
        try:
            self.rec.wheel_target(self.robot, t, w.left, w.right, w.max_decel, w.reason, ns)
        except Exception:
            self._failed("a wheel target")

    def on_event(self, wire: dict[str, Any]) -> None:
        try:
            self._event_seq += 1
            self.rec.later(self._write_event, jsonable(wire), self._event_seq,
                           self._log_ns())
        except Exception:
            self._failed("an event")

    def _write_event(self, body: dict[str, Any], seq: int, ns: int) -> None:
        try:
            kind = str(body.get("type", ""))
            self.rec.event(self.robot, float(body.get("t_s", 0.0)), seq, kind, body, ns)
            if kind == "transition":
                self.rec.transition(self.robot, body, ns)
                pi = body.get("intermediate")
                if pi is not None:
                    self._intermediates += 1
                    self.rec.scene(self.robot, [scene.intermediate(
                        self._intermediates, float(pi[0]), float(pi[1]), ns)], ns)
        except Exception:
            self._failed("an event")

    def _mark_detection(self, ns: int) -> None:
        """A detection point for the journal's newest detection record (the runtime logs
        it just after the verdict: it is seen here at the next sample)."""
        assert self._rt is not None
        records = self._rt.journal.detections
        last = records[-1] if records else None
        if last is None or last is self._last_mark:
            return
        self._last_mark = last
        if last.x is not None and last.y is not None:
            self._detections += 1
            self.rec.later(self.rec.scene, self.robot, [
                scene.detection_point(self._detections, last.x, last.y, ns)], ns)

    # ---------------------------------------------------------------- low rate

    def sample(self, now: float, *, force: bool = False) -> None:
        """The runtime's status and its loop statistics, at most `status_hz` (runtime
        clock `now`, s); `force`: now (the last record of a run)."""
        if self._rt is None or (now < self._next_status and not force):
            return
        self._next_status = now + self._period
        try:
            ns = self._log_ns()
            self._mark_detection(ns)
            self._status_seq += 1
            self.rec.later(self._write_status, now, self._status_seq,
                           jsonable(self._rt.status()), ns)
        except Exception:
            self._failed("the status")

    def _write_status(self, now: float, seq: int, body: dict[str, Any], ns: int) -> None:
        try:
            self.rec.runtime_status(self.robot, now, seq, body, ns)
            self.rec.loops(self.robot, now, body.get("tasks", {}), ns)
        except Exception:
            self._failed("the status")

    async def sampling(self) -> None:
        """Until cancelled (for `run`): the queued writes done every `FLUSH_PERIOD_S`
        of the runtime's clock, `FLUSH_SLICE` at a time, and `sample` at its rate; as
        it ends, the last status and every write queued until then."""
        assert self._clock is not None
        clock = self._clock
        try:
            while True:
                self.sample(clock.now())
                while self.rec.flush(FLUSH_SLICE) == FLUSH_SLICE:
                    await clock.sleep(0.0)
                await clock.sleep(FLUSH_PERIOD_S)
        finally:
            self.sample(clock.now(), force=True)
            self.rec.flush()
