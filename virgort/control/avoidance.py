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
from typing import TYPE_CHECKING

from virgort.control.detour import careful_pursuit, choose_detour, remember, steel_at
from virgort.control.detour import intermediate_waypoint as intermediate_waypoint
from virgort.control.kinematics import wrap_angle
from virgort.control.pure_pursuit import PursuitOutput, PursuitParams, pursue, spin
from virgort.errors import ConfigError
from virgort.messages import Pose
from virgort.units import UT

if TYPE_CHECKING:  # sections are read by attribute: the law never imports pydantic
    from virgort.config import AvoidanceConfig, ControllerConfig, DrivetrainConfig, RobotConfig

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
    """The protocol's parameters, SI. Built by `from_config` from sections pydantic has
    validated; constructed by hand (tests, tools), the values are taken as given."""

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
    # After a detour the robot drives at `careful_ratio` × the stability speed for this
    # long, as it does during the detour: near steel it just met, any stop is abrupt.
    careful_s: float = 5.0  # s; 0: only during the detour
    careful_ratio: float = 0.9
    # Steel met in the last `memory_s` is remembered (where the detections put it) and
    # the detour's P_I is chosen to clear it (`choose_detour`); 0: eq. (5) alone.
    memory_s: float = 30.0  # s
    # Caution before the flag (`rules.caution`): a slow |ΔB| at or above this (T) puts
    # TRACKING at the careful speed; 0: off.
    caution: float = 12e-6  # T
    # Derived: the pursuit law near steel (`careful_pursuit`), built once here rather
    # than looked up on every controller tick.
    careful: PursuitParams = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # The config sections check every range and brake_decel ≤ max_decel; this is the
        # law's own encoding of `zero_alpha_turn` (0 would never turn).
        if self.zero_alpha_turn not in (CCW, CW):
            raise ConfigError("must be +1 or -1", source="avoidance", field="zero_alpha_turn")
        object.__setattr__(self, "careful", careful_pursuit(self))

    @classmethod
    def from_config(
        cls, av: AvoidanceConfig, ctl: ControllerConfig, robot: RobotConfig,
        drive: DrivetrainConfig,
    ) -> AvoidParams:
        return cls(
            pursuit=PursuitParams.from_config(ctl, robot, drive),
            enabled=av.enabled,
            stability_speed=av.stability_speed_mps,
            brake_decel=av.brake_decel_mps2,
            max_decel=drive.max_decel_mps2,
            stopped_speed=av.stopped_speed_mps,
            settle=av.settle_s,
            turn_angle=math.radians(av.turn_deg),
            turn_tolerance=math.radians(av.turn_tolerance_deg),
            detour_dist=av.detour_m,
            detour_timeout=av.detour_timeout_s,
            zero_alpha_turn=CCW if av.zero_alpha_turn == "ccw" else CW,
            careful_s=av.careful_s,
            memory_s=av.memory_s,
            caution=av.caution_ut * UT,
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
    careful_until: float = -math.inf  # TRACKING below the stability speed until then, s
    # Steel remembered: (t, x, y) of each detection's obstacle, newest last (`steel_at`).
    steel: tuple[tuple[float, float, float], ...] = ()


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


def _clear(state: AvoidState, mode: Mode, t: float, careful_until: float = -math.inf
           ) -> AvoidState:
    """Leave the protocol: forget the episode (but not the steel met, nor, for
    `careful_until`, that it is near)."""
    return AvoidState(mode=mode, since=t, careful_until=careful_until, steel=state.steel)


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
        careful_until=state.careful_until,
        steel=remember(state.steel, t, steel_at(pose, alpha), params),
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
        cur = state if state.mode is Mode.IDLE else go(state, _clear(state, Mode.IDLE, t),
                                                        "no goal")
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
            cur = go(cur, _clear(cur, Mode.TRACKING, t), "goal")
        elif cur.mode is Mode.IDLE:
            cur = go(cur, _clear(cur, Mode.DONE, t), "goal reached")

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
        p_i, yaw = choose_detour(pose, cur, goal, params)
        if yaw != cur.target_yaw:
            turn = CCW if wrap_angle(yaw - pose.yaw) >= 0.0 else CW
            cur = replace(cur, target_yaw=yaw, turn=turn)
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
    careful = t + params.careful_s
    if t - cur.since >= params.detour_timeout:
        cur = go(cur, _clear(cur, Mode.TRACKING, t, careful), "detour timeout")
        return _track(cur, t, pose, goal, params, final, events)
    out = pursue(pose, via, params.careful, final=False)
    if out.reached:
        cur = go(cur, _clear(cur, Mode.TRACKING, t, careful), "intermediate reached")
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
    resume after a detour needs no extra step). Below the stability speed while
    `careful_until` has not passed."""
    law = params.careful if t < state.careful_until else params.pursuit
    out = pursue(pose, goal, law, final)
    if out.reached and final:
        done = _clear(state, Mode.DONE, t)
        events.append(_event(t, state, done, "goal reached"))
        return done, _zero("done", protective_decel(pose.v, params)), tuple(events)
    reason = "reached" if out.reached else ("rotate" if out.rotating else "track")
    return state, _drive(out, pose, params, reason), tuple(events)
