"""The other robots as this runtime knows them, and the controller's right-of-way step.

`Neighbours` holds each neighbour's latest pose with its time of arrival; the plant
writes it (from the shared world in process, from the neighbours' pose keys over
Zenoh). `right_of_way` turns the rule of `virgort.control.right_of_way` into a wheel
target each controller cycle: give way is a controlled stop, keep right a pursuit of a
point to the right of the oncoming robot; both are named in the wheel target's reason
(`give_way:r2`), in the status and in the event log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from virgort.config import RightOfWayConfig
from virgort.control import avoidance as av
from virgort.control.pure_pursuit import pursue
from virgort.control.right_of_way import Body, Decision, Duty, RightOfWayParams, decide
from virgort.messages import Pose
from virgort.runtime import journal as jr
from virgort.runtime.channels import Stamped
from virgort.runtime.clock import Clock

# The protocol's driving modes: the rule acts only while the robot drives on its own
# (not while it brakes, turns or waits for the magnetic protocol).
_DRIVING = frozenset({av.Mode.TRACKING, av.Mode.DETOUR})
_DUTY_PREFIXES = tuple(f"{d.value}:" for d in (Duty.GIVE_WAY, Duty.KEEP_RIGHT))


@dataclass(frozen=True, slots=True)
class Seen:
    """A neighbour's pose and the runtime clock's time of its arrival (s)."""

    pose: Pose
    t: float


class Neighbours:
    """The latest pose of each neighbour, by robot id.

    Written from the plant's side (for `ZenohPlant`, on a Zenoh thread) by replacing one
    entry with a frozen record, which the GIL makes atomic; read by the controller at its
    own rate. Nothing waits on it, so no wake-up has to cross into the loop."""

    def __init__(self, clock: Clock) -> None:
        self._clock = clock  # its `now` stamps arrivals (the real one is thread-safe)
        self._seen: dict[str, Seen] = {}

    def update(self, robot_id: str, pose: Pose) -> None:
        self._seen[robot_id] = Seen(pose, self._clock.now())

    def fresh(self, now: float, max_age: float) -> tuple[tuple[str, Pose], ...]:
        """The neighbours whose pose is at most `max_age` old (older ones are unknown)."""
        return tuple((rid, s.pose) for rid, s in list(self._seen.items())
                     if now - s.t <= max_age)

    def __len__(self) -> int:
        return len(self._seen)


def body(robot_id: str, pose: Pose) -> Body:
    """A neighbour's pose as the rule sees it (a robot backing up heads the other way)."""
    heading = pose.yaw if pose.v >= 0 else pose.yaw + math.pi
    return Body(robot_id, pose.x, pose.y, heading, abs(pose.v))


def duty_of(target: Stamped[av.WheelTarget] | None) -> str | None:
    """The duty named in the last wheel target's reason (`give_way:r2`), or None."""
    if target is not None and target.value.reason.startswith(_DUTY_PREFIXES):
        return target.value.reason
    return None


@dataclass(frozen=True, slots=True)
class RightOfWay:
    """What the rule needs from the config: this robot's id, the thresholds, the
    neighbours' maximum age (s) and the speed the robot means to drive (m/s)."""

    robot_id: str
    params: RightOfWayParams
    max_age: float
    cruise: float

    @classmethod
    def of(cls, robot_id: str, cfg: RightOfWayConfig, cruise: float) -> RightOfWay | None:
        if not cfg.enabled:
            return None
        p = RightOfWayParams(range_m=cfg.range_m, safe_distance_m=cfg.safe_distance_m,
                             horizon_s=cfg.horizon_s)
        return cls(robot_id, p, cfg.neighbour_max_age_s, cruise)


def right_of_way(rule: RightOfWay | None, neighbours: Neighbours, now: float, pose: Pose,
                 mode: av.Mode, out: av.WheelTarget, params: av.AvoidParams,
                 ) -> tuple[av.WheelTarget, Decision | None]:
    """The wheel target after the right-of-way rule (`out` when the rule is off, the
    robot is not driving on its own, or it stands on), and the decision taken."""
    if rule is None or mode not in _DRIVING or not len(neighbours):
        return out, None
    seen = neighbours.fresh(now, rule.max_age)
    if not seen:
        return out, None
    me = Body(rule.robot_id, pose.x, pose.y, pose.yaw, rule.cruise)
    others = tuple(body(rid, p) for rid, p in seen)
    d = decide(me, others, rule.params)
    if d.duty is Duty.GIVE_WAY:
        stop = av.WheelTarget(0.0, 0.0, av.protective_decel(pose.v, params),
                              f"{d.duty.value}:{d.toward}")
        return stop, d
    if d.duty is Duty.KEEP_RIGHT:
        other = next(o for o in others if o.rid == d.toward)
        side = rule.params.safe_distance_m  # a point that far to the right of the other
        aim = (other.x + side * math.sin(pose.yaw), other.y - side * math.cos(pose.yaw))
        steer = pursue(pose, aim, params.careful, final=False)
        return av.WheelTarget(steer.left, steer.right, out.max_decel,
                              f"{d.duty.value}:{d.toward}"), d
    return out, d


def yielded(rule: RightOfWay | None, neighbours: Neighbours, now: float, pose: Pose,
            mode: av.Mode, out: av.WheelTarget, params: av.AvoidParams,
            last: Stamped[av.WheelTarget] | None, journal: jr.Journal) -> av.WheelTarget:
    """The controller's wheel target `out` after the rule; a change of duty against the
    `last` target sent is logged as a `right_of_way` event."""
    target, _ = right_of_way(rule, neighbours, now, pose, mode, out, params)
    before = duty_of(last)
    after = target.reason if target is not out else None
    if before != after:
        journal.emit(jr.RightOfWay(now, after, before))
    return target
