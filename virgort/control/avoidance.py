"""The interruptive stop-turn-go protocol (paper §2.3, Fig. 8, eq. 5) as a state machine.

The sensing task calls `on_detection` the moment the detector raises its flag (the stop
goes out from there, not at the controller's next tick); the trajectory controller calls
`step` every cycle. Both are pure: (state, inputs) → (new state, wheel target, events).
See docs/control.md for the transition table and the reading of eq. (5).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

from virgort.config import VirgoConfig
from virgort.control.kinematics import wrap_angle
from virgort.control.pure_pursuit import PursuitOutput, PursuitParams, pursue, spin
from virgort.errors import ConfigError
from virgort.messages import Pose

# A robot that has reached its final goal leaves DONE only beyond this many zone radii.
DONE_HYSTERESIS = 1.5

CCW = 1
CW = -1


class Mode(enum.Enum):
    IDLE = "idle"  # no goal
    TRACKING = "tracking"  # pure pursuit toward the commander's goal
    BRAKING = "braking"  # obstacle seen above the stability speed: ramp to zero
    STOPPING = "stopping"  # obstacle seen at or below it: stop at the motor's limit
    STOPPED = "stopped"  # standing still, settling before the turn
    TURNING = "turning"  # on the spot, away from the obstacle
    DETOUR = "detour"  # pure pursuit toward the intermediate waypoint P_I
    DONE = "done"  # final goal reached


# Modes in which a new detection (re)starts the protocol.
_INTERRUPTIBLE = frozenset({Mode.TRACKING, Mode.DETOUR})


@dataclass(frozen=True, slots=True)
class AvoidParams:
    """The protocol's parameters, SI. Built from the config by `from_config`."""

    pursuit: PursuitParams = field(default_factory=PursuitParams)
    enabled: bool = True
    stability_speed: float = 0.04  # m/s
    brake_decel: float = 0.15  # m/s²
    max_decel: float = 2.0  # m/s², the motor's: an abrupt stop
    stopped_speed: float = 0.002  # m/s
    settle: float = 0.1  # s
    turn_angle: float = math.pi / 2  # rad
    turn_tolerance: float = math.radians(3.0)  # rad
    detour_dist: float = 0.12  # m, L1 in eq. (5)
    detour_timeout: float = 15.0  # s
    zero_alpha_turn: int = CCW

    def __post_init__(self) -> None:
        for name in (
            "stability_speed",
            "brake_decel",
            "max_decel",
            "stopped_speed",
            "turn_angle",
            "turn_tolerance",
            "detour_dist",
            "detour_timeout",
        ):
            if not getattr(self, name) > 0.0:
                raise ConfigError("must be > 0", source="avoidance", field=name)
        if not self.settle >= 0.0:
            raise ConfigError("must be ≥ 0", source="avoidance", field="settle")
        if self.zero_alpha_turn not in (CCW, CW):
            raise ConfigError("must be +1 or -1", source="avoidance", field="zero_alpha_turn")
        if self.brake_decel > self.max_decel:
            raise ConfigError("above max_decel", source="avoidance", field="brake_decel")

    @classmethod
    def from_config(cls, cfg: VirgoConfig) -> AvoidParams:
        av, dr = cfg.avoidance, cfg.drivetrain
        return cls(
            pursuit=PursuitParams.from_config(cfg.controller, cfg.robot, dr),
            enabled=av.enabled,
            stability_speed=av.stability_speed_mps,
            brake_decel=av.brake_decel_mps2,
            max_decel=dr.max_decel_mps2,
            stopped_speed=av.stopped_speed_mps,
            settle=av.settle_s,
            turn_angle=math.radians(av.turn_deg),
            turn_tolerance=math.radians(av.turn_tolerance_deg),
            detour_dist=av.detour_m,
            detour_timeout=av.detour_timeout_s,
            zero_alpha_turn=CCW if av.zero_alpha_turn == "ccw" else CW,
        )


@dataclass(frozen=True, slots=True)
class AvoidState:
    """Where the protocol is. `since` is when the mode was entered (the caller's clock)."""

    mode: Mode = Mode.IDLE
    since: float = 0.0
    alpha: float | None = None  # bearing of the obstacle at detection, rad
    turn: int = 0  # CCW (+1) or CW (−1)
    target_yaw: float | None = None  # heading to turn to, rad
    intermediate: tuple[float, float] | None = None  # P_I, m
    speed_at_detection: float | None = None  # m/s
    braked: bool | None = None
    still_since: float | None = None  # start of the current stand-still, s


@dataclass(frozen=True, slots=True)
class WheelTarget:
    """Wheel surface speeds (m/s) for the drivetrain, with the fastest deceleration it
    may use to reach them (m/s²): `brake_decel` ramps, `max_decel` stops abruptly."""

    left: float
    right: float
    max_decel: float
    reason: str


@dataclass(frozen=True, slots=True)
class Transition:
    """One change of mode, for the runtime's log and report."""

    t: float
    from_mode: Mode
    to_mode: Mode
    reason: str
    alpha_deg: float | None = None
    turn: str | None = None  # "ccw" | "cw"
    speed_at_detection_mps: float | None = None
    braked: bool | None = None
    intermediate: tuple[float, float] | None = None


# ---------------------------------------------------------------------------
# The geometry, as free functions


def turn_direction(alpha: float, zero_rule: int = CCW) -> int:
    """Turn away from the obstacle's side: right-front (α < 0) → CCW, left-front (α > 0)
    → CW; dead ahead (α == 0) → `zero_rule`."""
    if alpha < 0.0:
        return CCW
    if alpha > 0.0:
        return CW
    return zero_rule


def intermediate_waypoint(
    x: float, y: float, heading_after: float, alpha: float, dist: float
) -> tuple[float, float]:
    """Eq. (5) as read here: P_I = P_O + L1·R(α)·Y_O with Y_O the unit heading *after*
    the 90° turn. R(α)·Y_O is then perpendicular to the obstacle's bearing, on the side
    the robot turned to, so P_I is L1 away and clears the obstacle (docs/control.md)."""
    a = heading_after + alpha
    return x + dist * math.cos(a), y + dist * math.sin(a)


def protective_decel(speed: float, params: AvoidParams) -> float:
    """The fastest deceleration that cannot tumble the ball at this speed (m/s²)."""
    return params.brake_decel if abs(speed) > params.stability_speed else params.max_decel


def is_still(pose: Pose, params: AvoidParams) -> bool:
    """Both the forward speed and the wheels' share of the yaw rate are under the
    stopped speed."""
    wheel_yaw = abs(pose.omega) * 0.5 * params.pursuit.track
    return abs(pose.v) < params.stopped_speed and wheel_yaw < params.stopped_speed


# ---------------------------------------------------------------------------
# Transitions


def _event(t: float, old: AvoidState, new: AvoidState, reason: str) -> Transition:
    # Leaving the protocol clears the state, so the event reports the episode it ends.
    ep = new if new.alpha is not None else old
    protocol = ep.alpha is not None
    return Transition(
        t=t,
        from_mode=old.mode,
        to_mode=new.mode,
        reason=reason,
        alpha_deg=math.degrees(ep.alpha) if ep.alpha is not None else None,
        turn=("ccw" if ep.turn == CCW else "cw") if protocol else None,
        speed_at_detection_mps=ep.speed_at_detection,
        braked=ep.braked,
        intermediate=ep.intermediate,
    )


def _enter(state: AvoidState, mode: Mode, t: float, **changes: object) -> AvoidState:
    return replace(state, mode=mode, since=t, **changes)  # type: ignore[arg-type]


def _clear(mode: Mode, t: float) -> AvoidState:
    """Leave the protocol: forget the obstacle."""
    return AvoidState(mode=mode, since=t)


def _drive(out: PursuitOutput, pose: Pose, params: AvoidParams, reason: str) -> WheelTarget:
    return WheelTarget(out.left, out.right, protective_decel(pose.v, params), reason)


def _zero(reason: str, decel: float) -> WheelTarget:
    return WheelTarget(0.0, 0.0, decel, reason)


def on_detection(
    state: AvoidState, t: float, pose: Pose, alpha: float, params: AvoidParams
) -> tuple[AvoidState, WheelTarget | None, Transition | None]:
    """A new obstacle detection at bearing α (rad, body frame). In TRACKING or DETOUR it
    starts the protocol and returns the stop to send *now*: a ramp at brake_decel when
    the robot is faster than the stability speed, else an abrupt stop at max_decel. In
    any other mode it is ignored and (state, None, None) comes back."""
    if not params.enabled or state.mode not in _INTERRUPTIBLE:
        return state, None, None
    speed = abs(pose.v)
    braked = speed > params.stability_speed
    turn = turn_direction(alpha, params.zero_alpha_turn)
    new = AvoidState(
        mode=Mode.BRAKING if braked else Mode.STOPPING,
        since=t,
        alpha=alpha,
        turn=turn,
        target_yaw=wrap_angle(pose.yaw + turn * params.turn_angle),
        speed_at_detection=speed,
        braked=braked,
    )
    out = _zero("brake", params.brake_decel) if braked else _zero("stop", params.max_decel)
    return new, out, _event(t, state, new, "obstacle")


def step(
    state: AvoidState,
    t: float,
    pose: Pose,
    goal: tuple[float, float] | None,
    params: AvoidParams,
    final: bool = True,
) -> tuple[AvoidState, WheelTarget, tuple[Transition, ...]]:
    """One controller cycle. `goal` is the commander's waypoint (None: no mission) and
    `final` says whether it is the last one (slow approach, DONE when reached)."""
    events: list[Transition] = []

    def go(old: AvoidState, new: AvoidState, reason: str) -> AvoidState:
        events.append(_event(t, old, new, reason))
        return new

    if goal is None:
        cur = state if state.mode is Mode.IDLE else go(state, _clear(Mode.IDLE, t), "no goal")
        return cur, _zero("idle", protective_decel(pose.v, params)), tuple(events)

    cur = state
    if cur.mode in (Mode.IDLE, Mode.DONE):
        out = pursue(pose, goal, params.pursuit, final)
        # Hysteresis: once DONE, a robot nudged just past the zone's edge (noise, a
        # coasting stop) stays DONE; only a goal well outside the zone restarts tracking.
        # Without it the mode chattered tracking→done→tracking at the edge.
        near = math.hypot(goal[0] - pose.x, goal[1] - pose.y) <= (
            DONE_HYSTERESIS * params.pursuit.waypoint_zone)
        if cur.mode is Mode.DONE and final and near:
            pass
        elif not (out.reached and final):
            cur = go(cur, _clear(Mode.TRACKING, t), "goal")
        elif cur.mode is Mode.IDLE:
            cur = go(cur, _clear(Mode.DONE, t), "goal reached")

    if cur.mode is Mode.DONE:
        return cur, _zero("done", protective_decel(pose.v, params)), tuple(events)

    if cur.mode is Mode.TRACKING:
        return _track(cur, t, pose, goal, params, final, events)

    if cur.mode in (Mode.BRAKING, Mode.STOPPING):
        if is_still(pose, params):
            cur = go(cur, _enter(cur, Mode.STOPPED, t, still_since=t), "stopped")
            return cur, _zero("stopped", params.max_decel), tuple(events)
        if cur.mode is Mode.BRAKING:
            return cur, _zero("brake", params.brake_decel), ()
        return cur, _zero("stop", params.max_decel), ()

    if cur.mode is Mode.STOPPED:
        if not is_still(pose, params):
            # Still coasting or nudged: the settle time counts from the last motion.
            cur = replace(cur, still_since=t)
            return cur, _zero("stopped", protective_decel(pose.v, params)), ()
        still_since = cur.still_since if cur.still_since is not None else cur.since
        if t - still_since < params.settle:
            return cur, _zero("stopped", params.max_decel), ()
        assert cur.target_yaw is not None and cur.alpha is not None
        p_i = intermediate_waypoint(pose.x, pose.y, cur.target_yaw, cur.alpha, params.detour_dist)
        cur = go(cur, _enter(cur, Mode.TURNING, t, intermediate=p_i), "settled")
        return cur, _turn_output(cur, pose, params), tuple(events)

    if cur.mode is Mode.TURNING:
        assert cur.target_yaw is not None
        if abs(wrap_angle(cur.target_yaw - pose.yaw)) > params.turn_tolerance:
            return cur, _turn_output(cur, pose, params), ()
        cur = go(cur, _enter(cur, Mode.DETOUR, t), "turned")

    # DETOUR: pure pursuit toward P_I until reached or timed out.
    via = cur.intermediate
    assert cur.mode is Mode.DETOUR and via is not None
    if t - cur.since >= params.detour_timeout:
        cur = go(cur, _clear(Mode.TRACKING, t), "detour timeout")
        return _track(cur, t, pose, goal, params, final, events)
    out = pursue(pose, via, params.pursuit, final=False)
    if out.reached:
        cur = go(cur, _clear(Mode.TRACKING, t), "intermediate reached")
        return _track(cur, t, pose, goal, params, final, events)
    return cur, _drive(out, pose, params, "rotate" if out.rotating else "detour"), tuple(events)


def _turn_output(state: AvoidState, pose: Pose, params: AvoidParams) -> WheelTarget:
    assert state.target_yaw is not None
    err = wrap_angle(state.target_yaw - pose.yaw)
    # Steer by the sign of the remaining error, so an overshoot is taken back.
    left, right, _ = spin(
        err if err != 0.0 else state.turn, params.pursuit.turn_wheel_speed, params.pursuit.track
    )
    return WheelTarget(left, right, params.max_decel, "turn")


def _track(
    state: AvoidState,
    t: float,
    pose: Pose,
    goal: tuple[float, float],
    params: AvoidParams,
    final: bool,
    events: list[Transition],
) -> tuple[AvoidState, WheelTarget, tuple[Transition, ...]]:
    """TRACKING: pure pursuit toward the goal, recomputed from the current pose (so a
    resume after a detour needs no extra step)."""
    out = pursue(pose, goal, params.pursuit, final)
    if out.reached and final:
        done = _clear(Mode.DONE, t)
        events.append(_event(t, state, done, "goal reached"))
        return done, _zero("done", protective_decel(pose.v, params)), tuple(events)
    reason = "reached" if out.reached else ("rotate" if out.rotating else "track")
    return state, _drive(out, pose, params, reason), tuple(events)


# ---------------------------------------------------------------------------
# The runtime's side of the protocol: when an obstacle is taken, what a new goal does,
# and the clock while the robot is held (docs/control.md, "The runtime's rules")

# Modes in which the stop-turn-go protocol is under way: a detection in BUSY_MODES is
# the obstacle being handled; a new goal does not cut a protocol (PROTOCOL_MODES) short
# while its obstacle is still sensed.
BUSY_MODES = frozenset({Mode.BRAKING, Mode.STOPPING, Mode.STOPPED, Mode.TURNING})
PROTOCOL_MODES = BUSY_MODES | {Mode.DETOUR}

# Re-arm the protocol under a sustained flag when the slow mean of |ΔB| has grown by this
# factor since the drive under the flag began: under eq. 6 (n = 3) about 4 mm closer
# at 5 cm (docs/control.md, "A flag that stays up").
REARM_GROWTH = 1.3
_SLOW_SAMPLES = 16  # the one-pole slow mean of |ΔB|


@dataclass(frozen=True, slots=True)
class FlagWatch:
    """The sensing side's view of the detector's flag: the last sample's flag, whether
    a flagged obstacle waits for the protocol to take it, and the slow mean of |ΔB|
    (T) with its lowest value since the drive under a sustained flag began."""

    flagged: bool = False
    pending: bool = False
    slow: float | None = None
    low: float | None = None


def watch_flag(
    watch: FlagWatch, flagged: bool, magnitude: float, alpha: float, v: float | None,
    mode: Mode, params: AvoidParams, frontal: float,
) -> tuple[FlagWatch, bool]:
    """One detector sample → (new watch, whether it is a new obstacle to record).

    A rising flag is pending unless the protocol is busy with an obstacle already (the
    same one); it stays pending, and `on_detection` is retried on every flagged sample,
    until the protocol takes it (e.g. after an e-stop is reset, or a goto arrives). A
    flag that stays up has no rising edge: if, while the robot drives on under it
    (TRACKING, DETOUR), |ΔB| keeps growing, i.e. the eq. 6 distance keeps shrinking,
    with α within `frontal` (rad), it is taken again."""
    rising = flagged and not watch.flagged
    pending = (mode not in BUSY_MODES) if rising else watch.pending
    if not flagged:
        pending = False
    new = rising
    slow: float | None = None
    low: float | None = None
    if (flagged and not pending and v is not None and v > params.stopped_speed
            and mode in _INTERRUPTIBLE):
        prev = watch.slow
        slow = magnitude if prev is None else prev + (magnitude - prev) / _SLOW_SAMPLES
        low = slow if watch.low is None else min(watch.low, slow)
        if slow >= REARM_GROWTH * low and abs(alpha) <= frontal:
            pending = new = True
    if (flagged is watch.flagged and pending is watch.pending and slow is None
            and watch.slow is None and watch.low is None):
        return watch, new  # unchanged (most samples): no new record
    return FlagWatch(flagged, pending, slow, low), new


def obstacle_taken(watch: FlagWatch) -> FlagWatch:
    """`on_detection` took the pending obstacle."""
    return replace(watch, pending=False)


def on_new_goal(state: AvoidState, t: float, obstacle_sensed: bool) -> AvoidState | None:
    """A new mission: the protocol starts afresh (IDLE), unless a stop-turn-go is under
    way and its obstacle is still sensed (None: keep the state). That one finishes
    first, then the robot heads for the new goal from where it is; one whose obstacle
    is gone may be dropped, since if it is still there the flag rises again."""
    if state.mode in PROTOCOL_MODES and obstacle_sensed:
        return None
    return AvoidState(mode=Mode.IDLE, since=t)


def resume_after_hold(state: AvoidState, held: float) -> AvoidState:
    """A hold of `held` seconds is over: the protocol's timers (the detour timeout)
    count driving time, not holding, so the mode's start moves by that much."""
    return replace(state, since=state.since + held)


def track_hold(state: AvoidState, hold_since: float | None, holding: bool, t: float,
               ) -> tuple[float | None, AvoidState | None]:
    """The controller's hold clock: (when the current hold began, the protocol's state
    shifted by the hold just ended, or None when no hold ended at `t`)."""
    if holding:
        return (t if hold_since is None else hold_since), None
    if hold_since is None:
        return None, None
    return None, resume_after_hold(state, t - hold_since)
