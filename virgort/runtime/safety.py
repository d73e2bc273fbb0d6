"""Safety: the operator's latches, the inputs' health, the safe stop, and why the
robot is held.

`Latches` (e-stop, pause) is written by the commands only. `SafetyState` is written by
the controller task through the pure `assess` (input ages against their limits, the
plant link, conflicting peers, a pose that jumped, and from those the safe stop,
`StopReason`, with its recovery), by a reset through `cleared`, and by `run()` once,
with its start time. `hold` is the one precedence of the reasons to hold the robot;
the controller, the drivetrain (the first three kinds), `status()` and the command
checks all read it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, NamedTuple

from virgort.errors import CommandError
from virgort.messages import Pose
from virgort.runtime import journal as jr
from virgort.runtime.channels import Stamped

if TYPE_CHECKING:  # (a type only: the client reads `HoldKind` without the config model)
    from virgort.config import VirgoConfig

# A pose farther than the robot can move since the last one (a restarted or a second
# simulator, a relocalised robot) is not a pose to steer by: margin on top of the motion.
POSE_JUMP_MARGIN_M = 0.02


class SafeStopKind(enum.StrEnum):
    POSE_JUMP = "pose_jump"  # latched until reset
    CONFLICT = "conflict"  # another runtime or plant on the same keys
    STALE = "stale"  # an input older than its maximum age


class HoldKind(enum.StrEnum):
    """Why the robot is held, highest precedence first."""

    SHUTDOWN = "shutdown"
    ESTOP = "estop"
    SAFE_STOP = "safe_stop"
    PAUSED = "paused"
    WAITING = "waiting"  # an input not heard once yet


@dataclass(frozen=True, slots=True)
class Latches:
    """The operator's latches: an e-stop (cleared by reset) and a pause (by resume)."""

    estop: bool = False
    paused: bool = False


@dataclass(frozen=True, slots=True)
class StopReason:
    """What the inputs say is wrong; `str()` is its name on the wire, e.g.
    `pose_jump;conflict:runtime;stale:pose,sensor`."""

    pose_jump: bool = False
    conflicts: tuple[str, ...] = ()
    stale: tuple[str, ...] = ()  # sorted

    @property
    def kinds(self) -> tuple[SafeStopKind, ...]:
        return tuple(k for k, on in ((SafeStopKind.POSE_JUMP, self.pose_jump),
                                     (SafeStopKind.CONFLICT, bool(self.conflicts)),
                                     (SafeStopKind.STALE, bool(self.stale))) if on)

    def __str__(self) -> str:
        parts = []
        if self.pose_jump:
            parts.append(SafeStopKind.POSE_JUMP.value)
        if self.conflicts:
            parts.append("conflict:" + ",".join(self.conflicts))
        if self.stale:
            parts.append("stale:" + ",".join(self.stale))
        return ";".join(parts)


@dataclass(frozen=True, slots=True)
class Hold:
    kind: HoldKind
    reason: str  # e.g. "estop", "safe_stop:stale:pose", "waiting:sensor,link"


def hold(latches: Latches, stop: StopReason | None, *, shutting_down: bool = False,
         waiting: tuple[str, ...] = ()) -> Hold | None:
    """The one precedence: shutdown > e-stop > safe stop > pause > waiting for inputs.
    The drivetrain enforces the first three itself; `status()` shows the middle three."""
    if shutting_down:
        return Hold(HoldKind.SHUTDOWN, "shutdown")
    if latches.estop:
        return Hold(HoldKind.ESTOP, "estop")
    if stop is not None:
        return Hold(HoldKind.SAFE_STOP, f"safe_stop:{stop}")
    if latches.paused:
        return Hold(HoldKind.PAUSED, "paused")
    if waiting:
        return Hold(HoldKind.WAITING, "waiting:" + ",".join(waiting))
    return None


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    """Maximum ages and the like, SI (from `safety` and `robot` of the config)."""

    pose_max_age: float
    sensor_max_age: float
    target_max_age: float
    startup_grace: float
    recover: float
    max_wheel_speed: float

    @classmethod
    def from_config(cls, cfg: VirgoConfig) -> SafetyLimits:
        s = cfg.safety
        return cls(s.pose_max_age_s, s.sensor_max_age_s, s.target_max_age_s,
                   s.startup_grace_s, s.recover_s, cfg.robot.max_wheel_speed_mps)


class Inputs(NamedTuple):
    """What the controller task read this cycle (arrival times on the runtime's clock;
    a tuple, not a frozen dataclass: built every cycle, and this is several times faster)."""

    now: float
    pose: Stamped[Pose] | None
    mag_t: float | None
    goal_t: float | None
    link: bool
    conflicts: tuple[str, ...]
    controller_stale: bool  # the drivetrain's verdict on the controller's output
    active: bool  # a mission is active
    moving: bool  # the wheels are commanded to move


@dataclass(frozen=True, slots=True)
class SafetyState:
    started_at: float | None = None
    first_input_t: float | None = None  # when any input first arrived
    link_seen: bool = False
    stale: frozenset[str] = frozenset()  # the controller's inputs (pose, sensor, goal, link)
    conflicts: tuple[str, ...] = ()
    pose_jump: str | None = None  # latched until reset
    last_pose: tuple[int, float, Pose] | None = None  # seq, arrival, pose
    stop: StopReason | None = None
    fresh_since: float | None = None
    hold_since: float | None = None  # when the controller's current hold began


def never_came(state: SafetyState, now: float, max_age: float, limits: SafetyLimits) -> bool:
    """Is an input that has not arrived yet overdue? After the start-up grace, yes;
    and once any other input has arrived, it is held to its own maximum age from
    then (a dead sensor beside a live pose is not given the whole grace)."""
    return _overdue(state.started_at, state.first_input_t, now, max_age, limits)


def _overdue(started_at: float | None, first: float | None, now: float, max_age: float,
             limits: SafetyLimits) -> bool:
    start = started_at if started_at is not None else now
    if now - start > limits.startup_grace:
        return True
    return first is not None and now - first > max_age


def problem(state: SafetyState, controller_stale: bool) -> StopReason | None:
    """What the inputs say is wrong now (for the safe stop's name), or None."""
    if state.pose_jump is None and not state.conflicts and not state.stale \
            and not controller_stale:
        return None
    stale = sorted(state.stale | {"controller"} if controller_stale else state.stale)
    if state.pose_jump is None and not state.conflicts and not stale:
        return None
    return StopReason(state.pose_jump is not None, state.conflicts, tuple(stale))


def _pose_jump(state: SafetyState, inp: Inputs, limits: SafetyLimits,
               ) -> tuple[tuple[int, float, Pose] | None, str | None]:
    last, item, now = state.last_pose, inp.pose, inp.now
    if item is None or (last is not None and item.seq == last[0]):
        return last, state.pose_jump
    pose = item.value
    if last is None or state.pose_jump is not None:
        return (item.seq, now, pose), state.pose_jump
    _, t_prev, prev = last
    # The plant's own stamps and our arrival times: the larger gap bounds the motion
    # (a stamp that went backwards is a restarted plant: only the margin is allowed).
    dt = max(now - t_prev, pose.t - prev.t, 0.0)
    reach = 1.5 * limits.max_wheel_speed * dt + POSE_JUMP_MARGIN_M
    jump = math.hypot(pose.x - prev.x, pose.y - prev.y)
    if jump <= reach:
        return (item.seq, now, pose), None
    return (item.seq, now, pose), (f"pose jumped {jump * 100:.1f} cm in {dt:.3f} s "
                                       f"(at most {reach * 100:.1f} cm possible)")


def assess(state: SafetyState, inp: Inputs, limits: SafetyLimits,
           ) -> tuple[SafetyState, tuple[jr.Event, ...]]:
    """One controller cycle of the inputs' health and the safe stop."""
    now = inp.now
    first = state.first_input_t
    if first is None and (inp.pose is not None or inp.mag_t is not None or inp.link):
        first = now
    link_seen = state.link_seen or inp.link
    t0, pose_t, mag_t, goal_t = state.started_at, None, inp.mag_t, inp.goal_t
    if inp.pose is not None:
        pose_t = inp.pose.t
    names = []
    if (now - pose_t > limits.pose_max_age if pose_t is not None
            else _overdue(t0, first, now, limits.pose_max_age, limits)):
        names.append("pose")
    if (now - mag_t > limits.sensor_max_age if mag_t is not None
            else _overdue(t0, first, now, limits.sensor_max_age, limits)):
        names.append("sensor")
    if (now - goal_t > limits.target_max_age if goal_t is not None
            else _overdue(t0, first, now, limits.target_max_age, limits)):
        names.append("goal")
    if not inp.link and (link_seen or _overdue(t0, first, now, limits.pose_max_age, limits)):
        names.append("link")
    stale = state.stale if len(state.stale) == len(names) and state.stale.issuperset(names) \
        else frozenset(names)
    last_pose, jump = _pose_jump(state, inp, limits)
    new = SafetyState(t0, first, link_seen, stale, inp.conflicts, jump, last_pose,
                      state.stop, state.fresh_since, state.hold_since)
    return _safe_stop(new, inp, limits)


def _safe_stop(state: SafetyState, inp: Inputs, limits: SafetyLimits,
               ) -> tuple[SafetyState, tuple[jr.Event, ...]]:
    now, stop = inp.now, state.stop
    why = problem(state, inp.controller_stale)
    if why is not None:
        # Stale inputs matter while there is something to stop; a conflict or a
        # jump holds even an idle robot, so that no command starts it.
        latch = (state.pose_jump is not None or bool(state.conflicts) or inp.active
                 or inp.moving)
        events: tuple[jr.Event, ...] = ()
        if (stop is None or str(stop) != str(why)) and (stop is not None or latch):
            events = (jr.SafeStopped(now, str(why), None if stop is None else str(stop)),)
            stop = why
        return _with_stop(state, stop, None), events
    if stop is None:
        return state, ()
    if state.fresh_since is None:
        return _with_stop(state, stop, now), ()
    if now - state.fresh_since >= limits.recover:
        return _with_stop(state, None, state.fresh_since), (jr.Recovered(now, str(stop)),)
    return state, ()


def _with_stop(state: SafetyState, stop: StopReason | None,
               fresh_since: float | None) -> SafetyState:
    return SafetyState(state.started_at, state.first_input_t, state.link_seen, state.stale,
                       state.conflicts, state.pose_jump, state.last_pose, stop, fresh_since,
                       state.hold_since)


def cleared(state: SafetyState, controller_stale: bool) -> SafetyState:
    """A reset: forget a pose jump, and lift a safe stop whose inputs are all fresh now
    (one for inputs that are still stale stays)."""
    s = replace(state, pose_jump=None)
    if s.stop is not None and problem(s, controller_stale) is None:
        s = replace(s, stop=None)
    return s


def health_notes(old: SafetyState, new: SafetyState) -> tuple[str, ...]:
    """What changed in the inputs' health between two states, for the log."""
    if (old.stale is new.stale and old.conflicts == new.conflicts
            and (new.pose_jump is None or old.pose_jump is not None)):
        return ()
    notes = [f"input {'stale' if name in new.stale else 'ok again'}: {name}"
             for name in ("pose", "sensor", "goal", "link")
             if (name in new.stale) != (name in old.stale)]
    if new.pose_jump is not None and old.pose_jump is None:
        notes.append(f"{new.pose_jump}: a restarted or second plant? held until reset")
    if new.conflicts != old.conflicts:
        notes.append(f"conflict: {', '.join(new.conflicts)}" if new.conflicts
                     else f"conflict gone (was {', '.join(old.conflicts)})")
    return tuple(notes)


def hold_reason(latches: Latches, state: SafetyState, controller_stale: bool,
                link_ok: bool) -> str | None:
    """Why the robot may not start moving now (a command would be refused), or None:
    a latched hold, or inputs that would bring a safe stop, or no plant link."""
    held = hold(latches, state.stop)
    if held is not None and held.kind is not HoldKind.PAUSED:
        return held.reason
    why = problem(state, controller_stale)
    if why is not None:
        return str(why)
    return None if link_ok else "plant link down"


def stop_note(ev: jr.Event, recover: float, resuming: int | None) -> str | None:
    """The log line of a safe stop's event (`resuming`: the mission that goes on)."""
    if isinstance(ev, jr.SafeStopped):
        return f"safe stop: {ev.reason}"
    if isinstance(ev, jr.Recovered):
        more = "" if resuming is None else f"; resuming mission {resuming}"
        return f"recovered from safe stop ({ev.after}): inputs fresh for {recover:.2f} s{more}"
    return None


def refuse_motion(latches: Latches, why: str | None) -> None:
    """A command that would start motion is refused (CommandError `estopped`, `held`)
    while the e-stop is latched or the robot is held for `why`."""
    if latches.estop:
        raise CommandError("estopped", "emergency stop is latched; send reset first")
    if why is not None:
        raise CommandError("held", f"the robot is held ({why}); command not accepted")


def waiting(sensor_seen: bool, link_seen: bool) -> tuple[str, ...]:
    """The inputs not heard once yet: until they have been, the robot waits (never start
    on the strength of some inputs only: without the magnetometer the detector is blind)."""
    if sensor_seen and link_seen:
        return ()
    return tuple(name for name, ok in (("sensor", sensor_seen), ("link", link_seen)) if not ok)


def stale_inputs(state: SafetyState, controller_stale: bool) -> tuple[str, ...]:
    return tuple(sorted(state.stale | {"controller"} if controller_stale else state.stale))
