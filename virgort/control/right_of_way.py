"""Who yields when two robots meet: a right-of-way rule after the rules of the road at
sea, over the neighbours' poses (docs/control.md, "Right of way"). Pure: frozen bodies
in, one duty out; the runtime follows the neighbours' poses, ages them, and acts on it.

Head-on, both keep right. Crossing, the robot that has the other on its right gives way
(stops and waits until the other has passed). Overtaking, the overtaking robot gives
way. Whatever the geometry, of two robots in conflict exactly one gives way (head-on
aside), ties going to the lower robot id. A robot never waits for one that is standing
still unless that one has the lower id, so the waits among stopped robots follow the id
order and cannot close a cycle: no deadlock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum

from virgort.control.kinematics import wrap_angle

HOLD_FACTOR = 1.5  # a duty taken is kept until the conflict is this far past the thresholds


class Duty(StrEnum):
    """What a robot must do about its neighbours (a `str`, for the wire and status)."""

    STAND_ON = "stand_on"  # keep course and speed
    GIVE_WAY = "give_way"  # stop and wait until the other has passed
    KEEP_RIGHT = "keep_right"  # head-on: steer to the right of the other


class Encounter(StrEnum):
    """The kind of meeting, from one robot's view."""

    NONE = "none"
    HEAD_ON = "head_on"
    CROSSING = "crossing"
    OVERTAKING = "overtaking"  # this robot overtakes the other
    OVERTAKEN = "overtaken"  # the other overtakes this robot


@dataclass(frozen=True, slots=True)
class Body:
    """A robot as the rule sees it: id, position (m), heading (rad), the speed it
    drives or means to drive (m/s ≥ 0), and whether it is moving now.

    A robot that stopped to give way, or waits for one that did, still means to drive:
    its `speed` is its cruise, so the conflict it stopped for does not dissolve because
    it stopped (else it would start again at once, and stop again: a livelock)."""

    rid: str
    x: float
    y: float
    heading: float
    speed: float
    moving: bool = True


@dataclass(frozen=True, slots=True)
class RightOfWayParams:
    """Thresholds of the rule (SI: m, s, rad, m/s)."""

    range_m: float = 0.5  # neighbours farther than this are not considered
    safe_distance_m: float = 0.12  # closest approach (centres) below this is a conflict
    horizon_s: float = 6.0  # conflicts further ahead in time than this are ignored
    head_on_rad: float = math.radians(15.0)  # bearing and reciprocal-heading tolerance
    stern_rad: float = math.radians(112.5)  # |bearing| beyond this is "from behind"


@dataclass(frozen=True, slots=True)
class Decision:
    """The duty toward the neighbours, and the neighbour it is owed to (None: none)."""

    duty: Duty
    toward: str | None = None
    encounter: Encounter = Encounter.NONE


def closest_approach(a: Body, b: Body) -> tuple[float, float]:
    """(time s, distance m) of the closest approach of `a` and `b` on straight courses
    at their speeds; time 0 when they are already separating or both still."""
    rx, ry = b.x - a.x, b.y - a.y
    vx = b.speed * math.cos(b.heading) - a.speed * math.cos(a.heading)
    vy = b.speed * math.sin(b.heading) - a.speed * math.sin(a.heading)
    vv = vx * vx + vy * vy
    t = 0.0 if vv < 1e-12 else max(0.0, -(rx * vx + ry * vy) / vv)
    return t, math.hypot(rx + vx * t, ry + vy * t)


def bearing(a: Body, b: Body) -> float:
    """Where `b` is seen from `a`, relative to `a`'s heading (rad, CCW +: + is left)."""
    return wrap_angle(math.atan2(b.y - a.y, b.x - a.x) - a.heading)


def in_conflict(a: Body, b: Body, p: RightOfWayParams) -> bool:
    """Whether `a` and `b` would pass closer than the safe distance within the horizon
    (or are that close now), both within range."""
    if math.hypot(b.x - a.x, b.y - a.y) > p.range_m:
        return False
    t, d = closest_approach(a, b)
    return d < p.safe_distance_m and t <= p.horizon_s


def encounter(a: Body, b: Body, p: RightOfWayParams) -> Encounter:
    """The kind of meeting of `a` with `b`, from `a`'s view (NONE: no conflict)."""
    if not in_conflict(a, b, p):
        return Encounter.NONE
    ab, ba = bearing(a, b), bearing(b, a)
    reciprocal = abs(wrap_angle(b.heading - a.heading - math.pi)) <= 2 * p.head_on_rad
    if abs(ab) <= p.head_on_rad and abs(ba) <= p.head_on_rad and reciprocal:
        return Encounter.HEAD_ON
    if abs(ba) > p.stern_rad and abs(ab) <= p.stern_rad:
        return Encounter.OVERTAKING  # a comes up from behind b
    if abs(ab) > p.stern_rad and abs(ba) <= p.stern_rad:
        return Encounter.OVERTAKEN
    return Encounter.CROSSING


def blocks(a: Body, b: Body, p: RightOfWayParams) -> bool:
    """Whether `a`, where it stands, is in `b`'s way: `b`'s course passes within the safe
    distance of `a`'s position within the horizon (or is that close now)."""
    if math.hypot(b.x - a.x, b.y - a.y) > p.range_m:
        return False
    t, d = closest_approach(replace(a, speed=0.0), b)
    return d < p.safe_distance_m and t <= p.horizon_s


def _gives_way_by_geometry(kind: Encounter, a: Body, b: Body) -> bool:
    if kind is Encounter.OVERTAKING:
        return True
    if kind is Encounter.CROSSING:
        return bearing(a, b) < 0.0  # b on a's right
    return False


def gives_way(a: Body, b: Body, p: RightOfWayParams) -> bool:
    """Whether `a` must give way to `b` (false under no conflict, and head-on, where
    both keep right). Antisymmetric over a conflicting pair: where the two views agree
    (both or neither would give way, at a sector's edge) the higher id gives way."""
    kind = encounter(a, b, p)
    if kind in (Encounter.NONE, Encounter.HEAD_ON):
        return False
    mine = _gives_way_by_geometry(kind, a, b)
    theirs = _gives_way_by_geometry(encounter(b, a, p), b, a)
    if mine == theirs:
        return a.rid > b.rid
    return mine


def _relaxed(p: RightOfWayParams) -> RightOfWayParams:
    """The thresholds for keeping a duty already taken: a conflict ends only well past
    the thresholds that start one, so noise at an edge does not flip it every cycle."""
    return replace(p, range_m=p.range_m * HOLD_FACTOR,
                   safe_distance_m=p.safe_distance_m * HOLD_FACTOR,
                   horizon_s=p.horizon_s * HOLD_FACTOR)


def decide(me: Body, neighbours: tuple[Body, ...], p: RightOfWayParams,
           keep: str | None = None) -> Decision:
    """`me`'s duty toward its neighbours (each with a fresh pose: stale ones are left
    out by the caller, and so are robots that are idle: no mission, or stopped for long).
    Give way wins over keep right, keep right over stand on; among neighbours of one
    duty, the nearest in time is named. A neighbour that is not moving now is owed way
    only if its id is lower (it may be waiting for someone else: waits among stopped
    robots go down the id order, so they end).

    Where only one of the two stands in the other's way (`blocks`), that one drives on
    out of the way and the other waits while it does, whatever the sectors say: a
    robot that stopped to give way inside the other's path would block it.

    `keep`: the neighbour `me` gives way to already. It is still given way to while the
    two stay in conflict by the relaxed thresholds, whatever the sectors say now (two
    robots meeting bow to bow at a crossing would swap duties on every wobble)."""
    best: tuple[int, float, Body, Encounter] | None = None
    for other in neighbours:
        if other.rid == me.rid:
            continue
        kept = other.rid == keep and in_conflict(me, other, _relaxed(p))
        kind = encounter(me, other, p)
        if kind is Encounter.NONE and not kept:
            continue
        in_its_way, in_my_way = blocks(me, other, p), blocks(other, me, p)
        if kind is Encounter.HEAD_ON and not kept:
            rank = 1
        elif in_its_way and not in_my_way:
            continue  # stopping here would block it: drive on, out of its way
        elif in_my_way and not in_its_way and other.moving:
            rank = 2  # it is in my way and moving on: wait until it is clear
        elif (kept or gives_way(me, other, p)) and (other.moving or other.rid < me.rid):
            rank = 2
        else:
            continue
        t, _ = closest_approach(me, other)
        if best is None or (rank, -t) > (best[0], -best[1]):
            best = (rank, t, other, kind)
    if best is None:
        return Decision(Duty.STAND_ON)
    duty = Duty.GIVE_WAY if best[0] == 2 else Duty.KEEP_RIGHT
    return Decision(duty, best[2].rid, best[3])
