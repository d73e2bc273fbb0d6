"""The recording's channels: one table, topic names after the Zenoh key layout.

Every robot's channels live under `/virgo/<robot>/`. Where one of Foxglove's well-known
schemas fits, the channel uses it (protobuf), so Foxglove's 3D, plot and log panels work
with no set-up; everything else is a JSON channel with a JSON schema. JSON messages keep
the source's `t` (s, its own clock) and `seq`; units are SI unless the field names one.
docs/recording.md lists the channels; `CHANNELS` is its source.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

WORLD_FRAME = "world"


def robot_frame(robot: str) -> str:
    """The robot's body frame (x forward, y left, z up) in the transform tree."""
    return f"virgo/{robot}"


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One channel of a robot: its topic under `/virgo/<robot>/`, and either a Foxglove
    schema name (`foxglove`) or a JSON schema (`schema`); `source` says who writes it:
    `wire` (any recorder, from Zenoh), `runtime` (only the runtime's own view: `run
    --record`, `scenario --record`) or `both`."""

    name: str
    topic: str  # relative to /virgo/<robot>/
    summary: str
    source: str
    foxglove: str | None = None
    schema: dict[str, Any] | None = None
    seq: bool = False  # the messages carry the source's sequence number

    def topic_for(self, robot: str) -> str:
        return f"/virgo/{robot}/{self.topic}"


def _obj(props: dict[str, Any], required: tuple[str, ...] = ()) -> dict[str, Any]:
    return {"type": "object", "properties": props, "required": list(required)}


_NUM = {"type": "number"}
_INT = {"type": "integer"}
_BOOL = {"type": "boolean"}
_STR = {"type": "string"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_HEAD = {"t": {"type": "number", "description": "the source's clock, s"},
         "seq": {"type": "integer", "description": "the source's sequence number"}}


def _stamped(title: str, props: dict[str, Any], required: tuple[str, ...] = ()
             ) -> dict[str, Any]:
    schema = _obj({**_HEAD, **props}, ("t", "seq", *required))
    schema["title"] = title
    return schema


MAG = ChannelSpec(
    "mag", "sensor/mag", "magnetometer sample, body frame, and the IMU yaw at that instant",
    "both", seq=True, schema=_stamped("virgort.MagSample", {
        "bx": _NUM, "by": _NUM, "bz": _NUM,
        "bx_ut": _NUM, "by_ut": _NUM, "bz_ut": _NUM,
        "yaw": _NUM, "yaw_rate": _NUM}, ("bx", "by", "bz", "yaw")))
POSE = ChannelSpec(
    "pose", "state/pose", "pose as published (m, rad), forward speed and yaw rate",
    "both", seq=True, schema=_stamped("virgort.Pose", {
        "x": _NUM, "y": _NUM, "yaw": _NUM, "v": _NUM, "omega": _NUM}, ("x", "y", "yaw")))
POSE_IN_FRAME = ChannelSpec(
    "pose_in_frame", "pose", "the pose in the world frame, for the 3D panel", "both",
    foxglove="foxglove.PoseInFrame")
TRANSFORM = ChannelSpec(
    "tf", "tf", "world → robot body frame", "both", foxglove="foxglove.FrameTransform")
PLANT_STATUS = ChannelSpec(
    "plant_status", "plant/status", "the plant's report of itself: tumble, contact, "
    "watchdog, faults, counters", "both", seq=True, schema=_stamped("virgort.PlantStatus", {
        "tumbled": _BOOL, "contact": _BOOL, "watchdog_stopped": _BOOL,
        "faults": {"type": "array", "items": _STR},
        "counters": {"type": "object", "additionalProperties": _INT}}))
WHEELS = ChannelSpec(
    "wheels", "drive/wheels", "the wheel command sent to the plant (m/s) and why", "both",
    seq=True, schema=_stamped("virgort.WheelCommand", {
        "left": _NUM, "right": _NUM, "reason": _STR}, ("left", "right")))
RUNTIME_STATUS = ChannelSpec(
    "runtime_status", "runtime/status", "the runtime's status record (as `cmd status`)",
    "both", seq=True, schema=_stamped("virgort.RuntimeStatus", {
        "body": {"type": "object"}}, ("body",)))
EVENTS = ChannelSpec(
    "events", "runtime/events", "the runtime's events: missions, stops, e-stops, "
    "transitions, config changes", "both", seq=True, schema=_stamped("virgort.Event", {
        "kind": _STR, "body": {"type": "object"}}, ("kind",)))
DETECTION = ChannelSpec(
    "detection", "detector/verdict", "the detector's verdict per sample: flag, α, |ΔB|, "
    "distance, and the speed it was given", "runtime", seq=True,
    schema=_stamped("virgort.Detection", {
        "flagged": _BOOL, "alpha": _NUM, "alpha_deg": _NUM, "magnitude": _NUM,
        "magnitude_ut": _NUM, "distance": _NUM_OR_NULL, "v": _NUM_OR_NULL},
        ("flagged", "alpha", "magnitude")))
WHEEL_TARGET = ChannelSpec(
    "wheel_target", "control/wheel_target", "the controller's wheel target (m/s), the "
    "deceleration it allows and why", "runtime", seq=True,
    schema=_stamped("virgort.WheelTarget", {
        "left": _NUM, "right": _NUM, "max_decel": _NUM, "reason": _STR}, ("left", "right")))
TRANSITIONS = ChannelSpec(
    "transitions", "avoidance/transitions", "the stop-turn-go protocol's changes of mode",
    "runtime", seq=True, schema=_stamped("virgort.Transition", {
        "from": _STR, "to": _STR, "reason": _STR, "alpha_deg": _NUM_OR_NULL,
        "turn": {"type": ["string", "null"]}, "braked": {"type": ["boolean", "null"]},
        "speed_at_detection_mps": _NUM_OR_NULL,
        "intermediate": {"type": ["array", "null"], "items": _NUM}}, ("from", "to")))
LOOPS = ChannelSpec(
    "loops", "runtime/loops", "each task's loop statistics (period error, work per cycle, "
    "overruns), ms", "runtime", seq=True, schema=_stamped("virgort.LoopStats", {
        "tasks": {"type": "object"}}, ("tasks",)))
SCENE = ChannelSpec(
    "scene", "scene", "obstacles, walls, the path, waypoints, detection points and "
    "intermediate waypoints, for the 3D panel", "both", foxglove="foxglove.SceneUpdate")
LOG = ChannelSpec("log", "log", "the process's log lines", "both", foxglove="foxglove.Log")

CHANNELS: tuple[ChannelSpec, ...] = (
    MAG, POSE, POSE_IN_FRAME, TRANSFORM, PLANT_STATUS, WHEELS, RUNTIME_STATUS, EVENTS,
    DETECTION, WHEEL_TARGET, TRANSITIONS, LOOPS, SCENE, LOG)
BY_NAME = {c.name: c for c in CHANNELS}

# MCAP metadata records the recording carries: the config each robot ran with (JSON,
# the effective config as `config show --json`), and the world when it is known.
META_CONFIG = "virgort.config"  # one record per robot, key "robot" and "config" (JSON)
META_WORLD = "virgort.world"  # obstacles and walls (JSON), when known
META_RECORDING = "virgort.recording"  # who wrote it: "recorder", "runtime" or "scenario"
