"""`Recording`: virgort's messages to MCAP (and, with a live server, to Foxglove), on the
channels of `record.channels`, through foxglove-sdk.

One `Recording` owns one foxglove `Context`: its channels go to the MCAP file it opened
and to any WebSocket server started on the same context (`serve`), and to nothing else
in the process. Channels are made on first use, per robot. Every method takes the log
time in nanoseconds (`log_ns`): wall time when recording over Zenoh, the simulated time
when a scenario records itself. Methods may be called from any thread (Zenoh's
callbacks): the SDK's channels are thread-safe, and making a channel takes a lock.

A write can also be queued (`later`: a tuple on a deque, from any thread) and done at
the next `flush` or at `close`, in the order queued and with the log time it was given
then: the runtime's taps queue theirs, so the encoding is off the control loop's paths.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import foxglove
from foxglove import channels as fch
from foxglove import messages as fm

from virgort.errors import UsageError
from virgort.messages import Detection, MagSample, PlantStatus, Pose, WheelCommand
from virgort.record import channels as ch

log = logging.getLogger("virgort.record")

T_TO_UT = 1e6
# Queued writes past which `later` flushes at once in the caller (nobody is flushing):
# slower for the caller, and nothing is dropped. ~20 s of one robot at nominal rates.
LATER_MAX = 10_000


def wall_ns() -> int:
    return time.time_ns()


def sim_ns(t: float) -> int:
    """A simulated time (s) as a log time (ns from the recording's zero)."""
    return max(0, round(t * 1e9))


def _ts(log_ns: int) -> fm.Timestamp:
    return fm.Timestamp(log_ns // 1_000_000_000, log_ns % 1_000_000_000)


def _quat_z(yaw: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def _n(x: float | None) -> str:
    """A number as JSON: `repr` (what json.dumps writes), null for None, NaN or ±inf."""
    return repr(float(x)) if x is not None and math.isfinite(x) else "null"


_STR_JSON: dict[str, str] = {}  # the few reasons the runtime gives, each encoded once


def _s(text: str) -> str:
    """A string as JSON (json.dumps costs 5 µs; a wheel command's reason is one of a
    handful, so each is encoded once)."""
    out = _STR_JSON.get(text)
    if out is None:
        out = json.dumps(text)
        if len(_STR_JSON) < 256:
            _STR_JSON[text] = out
    return out


class Recording:
    """An MCAP file being written (and optionally a live Foxglove server). With `path`
    None there is no file: only the live server (`serve`) sees the channels, and the
    metadata (`config`, `world`) goes nowhere."""

    def __init__(self, path: str | Path | None, *, kind: str = "recorder",
                 overwrite: bool = True) -> None:
        self.path = None if path is None else Path(path)
        self._ctx = foxglove.Context()
        self._mcap: Any = None
        if self.path is not None:
            try:
                self._mcap = foxglove.open_mcap(str(self.path), allow_overwrite=overwrite,
                                                context=self._ctx)
            except Exception as exc:  # the SDK raises its own error types for I/O
                raise UsageError(f"cannot write {self.path}: {exc}", field="record") from exc
        self._lock = threading.Lock()
        self._channels: dict[tuple[str, str], Any] = {}
        self._seq: dict[tuple[str, str], int] = {}
        self._server: Any = None
        self.counts: dict[str, int] = {}
        self._later: deque[tuple[Callable[..., None], tuple[Any, ...]]] = deque()
        self._flushing = threading.Lock()
        self.failures = 0  # queued writes that raised (the writer's own guard)
        try:  # the first write: a file that opens but takes nothing (/dev/full) fails here
            self._meta(ch.META_RECORDING, {"kind": kind, "writer": "virgort"})
        except Exception as exc:
            with contextlib.suppress(Exception):
                if self._mcap is not None:
                    self._mcap.close()
            raise UsageError(f"cannot write {self.path}: {exc}", field="record") from exc

    # ---------------------------------------------------------------- plumbing

    def serve(self, port: int = 8765, host: str = "127.0.0.1") -> int:
        """Also stream every channel live to Foxglove over WebSocket; returns the port."""
        self._server = foxglove.start_server(host=host, port=port, context=self._ctx,
                                             name="virgort")
        return int(self._server.port)

    def _channel(self, robot: str, spec: ch.ChannelSpec) -> Any:
        key = (robot, spec.name)
        c = self._channels.get(key)
        if c is not None:
            return c
        with self._lock:
            c = self._channels.get(key)
            if c is None:
                c = self._make(robot, spec)
                self._channels[key] = c
        return c

    def _make(self, robot: str, spec: ch.ChannelSpec) -> Any:
        topic = spec.topic_for(robot)
        meta = {"robot": robot, "source": spec.source}
        if spec.foxglove == "foxglove.PoseInFrame":
            return fch.PoseInFrameChannel(topic, context=self._ctx)
        if spec.foxglove == "foxglove.FrameTransform":
            return fch.FrameTransformChannel(topic, context=self._ctx)
        if spec.foxglove == "foxglove.SceneUpdate":
            return fch.SceneUpdateChannel(topic, context=self._ctx)
        if spec.foxglove == "foxglove.Log":
            return fch.LogChannel(topic, context=self._ctx)
        return foxglove.Channel(topic, schema=spec.schema, message_encoding="json",
                                context=self._ctx, metadata=meta)

    def _json(self, robot: str, spec: ch.ChannelSpec, msg: Mapping[str, Any],
              log_ns: int) -> None:
        self._channel(robot, spec).log(dict(msg), log_time=log_ns)
        self.counts[spec.name] = self.counts.get(spec.name, 0) + 1

    def _next_seq(self, robot: str, name: str) -> int:
        """A sequence number for a stream the runtime does not number itself."""
        key = (robot, name)
        with self._lock:
            n = self._seq.get(key, 0) + 1
            self._seq[key] = n
        return n

    # ---------------------------------------------------------------- queued writes

    def later(self, write: Callable[..., None], *args: Any) -> None:
        """Queue `write(*args)` for the next `flush` (any thread; nothing is encoded
        now). Past `LATER_MAX` queued, flush now instead: nothing is dropped."""
        self._later.append((write, args))
        if len(self._later) > LATER_MAX:
            self.flush()

    def flush(self, limit: int | None = None) -> int:
        """Do the queued writes (at most `limit` of them), in the order queued; returns
        how many. A write that raises is counted (and logged once) and the others go on."""
        done = 0
        with self._flushing:  # (one flusher at a time keeps the order)
            pop = self._later.popleft
            while self._later and (limit is None or done < limit):
                write, args = pop()
                done += 1
                try:
                    write(*args)
                except Exception:
                    self.failures += 1
                    if self.failures == 1:
                        log.exception("recording: a queued write failed (the others go "
                                      "on; later failures are only counted)")
        return done

    # ---------------------------------------------------------------- metadata

    def _meta(self, name: str, record: dict[str, str]) -> None:
        if self._mcap is not None:
            self._mcap.write_metadata(name, record)

    def config(self, robot: str, config: Mapping[str, Any], *,
               source: str | None = None) -> None:
        """The effective config `robot` ran with (what `replay` re-runs the detector on);
        `source` says where it came from when that is not the runtime itself (the
        recorder's own flags, with or without the runtime's live parameters)."""
        record = {"robot": robot, "config": json.dumps(config)}
        if source is not None:
            record["source"] = source
        self._meta(f"{ch.META_CONFIG}/{robot}", record)

    def world(self, world: Mapping[str, Any]) -> None:
        self._meta(ch.META_WORLD, {"world": json.dumps(world)})

    # ---------------------------------------------------------------- wire streams

    def _raw(self, robot: str, spec: ch.ChannelSpec, text: str, log_ns: int) -> None:
        """A message already encoded as JSON (the 50–100 Hz streams: a dict through the
        SDK's encoder cost 17 µs a message, this 3 µs plus the f-string)."""
        self._channel(robot, spec).log(text.encode(), log_time=log_ns)
        self.counts[spec.name] = self.counts.get(spec.name, 0) + 1

    def mag(self, robot: str, s: MagSample, log_ns: int) -> None:
        self._raw(robot, ch.MAG, (
            f'{{"t":{_n(s.t)},"seq":{s.seq},"bx":{_n(s.bx)},"by":{_n(s.by)},'
            f'"bz":{_n(s.bz)},"bx_ut":{_n(s.bx * T_TO_UT)},"by_ut":{_n(s.by * T_TO_UT)},'
            f'"bz_ut":{_n(s.bz * T_TO_UT)},"yaw":{_n(s.yaw)},"yaw_rate":{_n(s.yaw_rate)}}}'),
            log_ns)

    def pose(self, robot: str, p: Pose, log_ns: int, *, frames: bool = True) -> None:
        """The pose (JSON), and with `frames` also as PoseInFrame and FrameTransform (a
        caller may thin those out: the 3D panel needs no 100 Hz, and they cost most)."""
        self._raw(robot, ch.POSE, (
            f'{{"t":{_n(p.t)},"seq":{p.seq},"x":{_n(p.x)},"y":{_n(p.y)},"yaw":{_n(p.yaw)},'
            f'"v":{_n(p.v)},"omega":{_n(p.omega)}}}'), log_ns)
        if not frames:
            return
        ts = _ts(log_ns)
        q = _quat_z(p.yaw)
        self._channel(robot, ch.POSE_IN_FRAME).log(fm.PoseInFrame(
            timestamp=ts, frame_id=ch.WORLD_FRAME,
            pose=fm.Pose(position=fm.Vector3(x=p.x, y=p.y, z=0.0), orientation=q)),
            log_time=log_ns)
        self._channel(robot, ch.TRANSFORM).log(fm.FrameTransform(
            timestamp=ts, parent_frame_id=ch.WORLD_FRAME, child_frame_id=ch.robot_frame(robot),
            translation=fm.Vector3(x=p.x, y=p.y, z=0.0), rotation=q), log_time=log_ns)

    def plant_status(self, robot: str, s: PlantStatus, log_ns: int) -> None:
        self._json(robot, ch.PLANT_STATUS, {
            "t": s.t, "seq": s.seq, "tumbled": s.tumbled, "contact": s.contact,
            "watchdog_stopped": s.watchdog_stopped, "faults": list(s.faults),
            "counters": dict(s.counters)}, log_ns)

    def wheels(self, robot: str, c: WheelCommand, log_ns: int) -> None:
        self._raw(robot, ch.WHEELS, (
            f'{{"t":{_n(c.t)},"seq":{c.seq},"left":{_n(c.left)},"right":{_n(c.right)},'
            f'"reason":{_s(c.reason)}}}'), log_ns)

    def runtime_status(self, robot: str, t: float, seq: int, body: Mapping[str, Any],
                       log_ns: int) -> None:
        self._json(robot, ch.RUNTIME_STATUS, {"t": t, "seq": seq, "body": dict(body)}, log_ns)

    def event(self, robot: str, t: float, seq: int, kind: str, body: Mapping[str, Any],
              log_ns: int) -> None:
        self._json(robot, ch.EVENTS, {"t": t, "seq": seq, "kind": kind, "body": dict(body)},
                   log_ns)

    # ---------------------------------------------------------------- runtime's view

    def detection(self, robot: str, d: Detection, v: float | None, log_ns: int) -> None:
        self._raw(robot, ch.DETECTION, (
            f'{{"t":{_n(d.t)},"seq":{d.seq},"flagged":{"true" if d.flagged else "false"},'
            f'"alpha":{_n(d.alpha)},"alpha_deg":{_n(math.degrees(d.alpha))},'
            f'"magnitude":{_n(d.magnitude)},"magnitude_ut":{_n(d.magnitude * T_TO_UT)},'
            f'"distance":{_n(d.distance)},"v":{_n(v)}}}'), log_ns)

    def wheel_target(self, robot: str, t: float, left: float, right: float,
                     max_decel: float, reason: str, log_ns: int) -> None:
        seq = self._next_seq(robot, ch.WHEEL_TARGET.name)
        decel = max_decel if math.isfinite(max_decel) else 1e9
        self._raw(robot, ch.WHEEL_TARGET, (
            f'{{"t":{_n(t)},"seq":{seq},"left":{_n(left)},"right":{_n(right)},'
            f'"max_decel":{_n(decel)},"reason":{_s(reason)}}}'), log_ns)

    def transition(self, robot: str, wire: Mapping[str, Any], log_ns: int) -> None:
        """A protocol transition in its event wire form (`journal.TransitionEvent`)."""
        body = {k: wire.get(k) for k in ("from", "to", "reason", "alpha_deg", "turn",
                                         "braked", "speed_at_detection_mps")}
        pi = wire.get("intermediate")
        body["intermediate"] = None if pi is None else [float(pi[0]), float(pi[1])]
        self._json(robot, ch.TRANSITIONS, {
            "t": float(wire.get("t_s", 0.0)),
            "seq": self._next_seq(robot, ch.TRANSITIONS.name), **body}, log_ns)

    def loops(self, robot: str, t: float, tasks: Mapping[str, Any], log_ns: int) -> None:
        self._json(robot, ch.LOOPS, {"t": t, "seq": self._next_seq(robot, ch.LOOPS.name),
                                     "tasks": dict(tasks)}, log_ns)

    # ---------------------------------------------------------------- scene and log

    def scene(self, robot: str, entities: list[fm.SceneEntity], log_ns: int) -> None:
        self._channel(robot, ch.SCENE).log(fm.SceneUpdate(entities=entities),
                                           log_time=log_ns)

    def log(self, robot: str, level: str, message: str, name: str, log_ns: int) -> None:
        lv = {"DEBUG": fm.LogLevel.Debug, "INFO": fm.LogLevel.Info,
              "WARNING": fm.LogLevel.Warning, "ERROR": fm.LogLevel.Error,
              "CRITICAL": fm.LogLevel.Fatal}.get(level, fm.LogLevel.Info)
        self._channel(robot, ch.LOG).log(fm.Log(timestamp=_ts(log_ns), level=lv,
                                                message=message, name=name),
                                         log_time=log_ns)

    # ---------------------------------------------------------------- closing

    def close(self) -> None:
        """Do the queued writes, then finish the file (and stop a live server)."""
        self.flush()
        if self._server is not None:
            self._server.stop()
            self._server = None
        if self._mcap is not None:
            self._mcap.close()
            self._mcap = None

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
