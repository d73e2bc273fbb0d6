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
from virgort.control.kinematics import wrap_angle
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


# A neighbour slower than this is standing still (m/s); one that has stood still for
# longer than IDLE_AFTER_S is idle (done, or parked): the rule leaves it to the
# magnetic protocol, like any obstacle. Until then it is taken to mean to drive on.
MOVING_MPS = 0.005
IDLE_AFTER_S = 5.0
# Head-on, steer for a point this many safe distances to the right of the other: 18 cm
# by default, so the two pass outside the ~14 cm at which they flag each other
# magnetically (a flag would start a stop-turn-go in the middle of the manoeuvre).
KEEP_RIGHT_FACTOR = 1.5
# A flag is taken for a neighbour's when one with a fresh pose is this near (centres, m):
# robots flag each other from about 14 cm.
EXPLAINS_M = 0.20


@dataclass(frozen=True, slots=True)
class Seen:
    """A neighbour's id and pose, the runtime clock's time of its arrival (s) and the
    last time it was seen moving (s)."""

    rid: str
    pose: Pose
    t: float
    moved: float


class Neighbours:
    """The latest pose of each neighbour, by robot id.

    Written from the plant's side (for `ZenohPlant`, on a Zenoh thread) by replacing one
    entry with a frozen record, which the GIL makes atomic; read by the controller at its
    own rate. Nothing waits on it, so no wake-up has to cross into the loop."""

    def __init__(self, clock: Clock) -> None:
        self._clock = clock  # its `now` stamps arrivals (the real one is thread-safe)
        self._seen: dict[str, Seen] = {}

    def update(self, robot_id: str, pose: Pose) -> None:
        now = self._clock.now()
        was = self._seen.get(robot_id)
        moved = now if abs(pose.v) >= MOVING_MPS or was is None else was.moved
        self._seen[robot_id] = Seen(robot_id, pose, now, moved)

    def fresh(self, now: float, max_age: float) -> tuple[Seen, ...]:
        """The neighbours whose pose is at most `max_age` old (older ones are unknown)."""
        return tuple(s for s in list(self._seen.values()) if now - s.t <= max_age)

    def __len__(self) -> int:
        return len(self._seen)


def body(seen: Seen, now: float, cruise: float) -> Body | None:
    """A neighbour as the rule sees it: moving, at its speed (backing up: heading the
    other way); standing still, at `cruise` (it means to drive on); None once idle."""
    pose = seen.pose
    if abs(pose.v) >= MOVING_MPS:
        heading = pose.yaw if pose.v >= 0 else pose.yaw + math.pi
        return Body(seen.rid, pose.x, pose.y, heading, abs(pose.v))
    if now - seen.moved > IDLE_AFTER_S:
        return None
    return Body(seen.rid, pose.x, pose.y, pose.yaw, cruise, moving=False)


def flag_bearing(rule: RightOfWay | None, neighbours: Neighbours, now: float, pose: Pose,
                 alpha: float) -> float:
    """The bearing a flag's stop-turn-go turns away from (rad, from the heading): the
    detector's α, unless a neighbour with a fresh pose is within EXPLAINS_M, ahead of
    abeam; then that neighbour's true bearing (the nearest one's). Another robot's
    field can read as coming from the wrong side (docs/detector.md); its pose cannot."""
    if rule is None:
        return alpha
    best: tuple[float, float] | None = None
    for s in neighbours.fresh(now, rule.max_age):
        dx, dy = s.pose.x - pose.x, s.pose.y - pose.y
        d = math.hypot(dx, dy)
        b = wrap_angle(math.atan2(dy, dx) - pose.yaw)
        if d <= EXPLAINS_M and abs(b) <= math.pi / 2 and (best is None or d < best[0]):
            best = (d, b)
    return alpha if best is None else best[1]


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
                 giving_way: str | None = None) -> tuple[av.WheelTarget, Decision | None]:
    """The wheel target after the right-of-way rule (`out` when the rule is off, the
    robot is not driving on its own, or it stands on), and the decision taken;
    `giving_way`: the neighbour given way to last cycle (its duty is kept, see `decide`)."""
    if rule is None or mode not in _DRIVING or not len(neighbours):
        return out, None
    seen = neighbours.fresh(now, rule.max_age)
    if not seen:
        return out, None
    me = Body(rule.robot_id, pose.x, pose.y, pose.yaw, rule.cruise)
    others = tuple(b for s in seen if (b := body(s, now, rule.cruise)) is not None)
    d = decide(me, others, rule.params, keep=giving_way)
    if d.duty is Duty.GIVE_WAY:
        stop = av.WheelTarget(0.0, 0.0, av.protective_decel(pose.v, params),
                              f"{d.duty.value}:{d.toward}")
        return stop, d
    if d.duty is Duty.KEEP_RIGHT:
        other = next(o for o in others if o.rid == d.toward)
        side = KEEP_RIGHT_FACTOR * rule.params.safe_distance_m  # this far right of the other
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
    before = duty_of(last)
    keep = before.split(":", 1)[1] if before and before.startswith(_DUTY_PREFIXES[0]) else None
    target, _ = right_of_way(rule, neighbours, now, pose, mode, out, params, keep)
    after = target.reason if target is not out else None
    if before != after:
        journal.emit(jr.RightOfWay(now, after, before))
    return target
