"""The drivetrain: wheel targets → acceleration/deceleration limits → the plant.

`DriveState` is the record (last command, its sequence, the preempted stop held until
the controller has seen it); `select` and `slew_step` are its pure steps. `Drivetrain`
owns the record and is the only caller of `Plant.command_wheels`. It has two writers by
design: the drivetrain task's `tick`, and `preempt`, the stop that the sensing path (an
obstacle) or a remote e-stop sends at once rather than at the next tick.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

from virgort.config import VirgoConfig
from virgort.control import avoidance as av
from virgort.control.kinematics import slew
from virgort.messages import WheelCommand
from virgort.runtime.channels import Stamped
from virgort.runtime.clock import Clock
from virgort.runtime.plant import Plant
from virgort.runtime.safety import Hold, HoldKind

log = logging.getLogger("virgort.runtime")

STALE_CONTROLLER = "stale:controller"
SHUTDOWN = "shutdown"


@dataclass(frozen=True, slots=True)
class DriveLimits:
    """What the drivetrain may do, SI: the protocol's decelerations come from `avoid`."""

    avoid: av.AvoidParams
    accel: float  # m/s², to gain speed
    vmax: float  # m/s, wheel surface speed
    period: float  # s, one drivetrain tick
    keepalive: float  # s, an unchanged command is re-sent after this long
    max_age: float  # s, the controller's output is stale after this long

    @classmethod
    def from_config(cls, cfg: VirgoConfig, avoid: av.AvoidParams) -> DriveLimits:
        return cls(avoid=avoid, accel=cfg.drivetrain.accel_mps2,
                   vmax=cfg.robot.max_wheel_speed_mps, period=1.0 / cfg.rates.drivetrain_hz,
                   keepalive=cfg.drivetrain.keepalive_s, max_age=cfg.safety.wheels_max_age_s)


@dataclass(frozen=True, slots=True)
class DriveState:
    """The last command sent (m/s), when, and the stop held until the controller's
    output has moved past `hold_until_seq`."""

    left: float = 0.0
    right: float = 0.0
    seq: int = 0
    last_t: float | None = None  # the last tick (sent or not)
    sent_t: float = -math.inf  # the last command sent
    hold_until_seq: int = 0
    held: av.WheelTarget | None = None
    controller_stale: bool = False

    @property
    def speed(self) -> float:
        return 0.5 * abs(self.left + self.right)

    @property
    def moving(self) -> bool:
        return abs(self.left) + abs(self.right) > 0.0


def bounded(speed: float, limit: float) -> float:
    """A wheel speed the motors can take: never NaN or infinite, never past the limit."""
    if not math.isfinite(speed):
        return 0.0
    return max(-limit, min(limit, speed))


def protective_decel(state: DriveState, limits: DriveLimits) -> float:
    """The fastest deceleration that cannot tumble the ball from the commanded speed."""
    return av.protective_decel(state.speed, limits.avoid)


def estop_decel(state: DriveState, limits: DriveLimits) -> float:
    """At or below the stability speed an e-stop is abrupt (the motors' own limit);
    above it, a braking ramp (a tumble is the worse outcome)."""
    return math.inf if state.speed <= limits.avoid.stability_speed else limits.avoid.brake_decel


def brake_time(state: DriveState, limits: DriveLimits) -> float:
    """How long a controlled stop from the commanded speed takes, plus a margin."""
    return min(10.0, state.speed / limits.avoid.brake_decel + 0.2)


def shutdown_target(state: DriveState, limits: DriveLimits) -> av.WheelTarget:
    """The one brake-to-stop target of a shutdown, while the tasks run and after."""
    return av.WheelTarget(0.0, 0.0, protective_decel(state, limits), SHUTDOWN)


def enforce(state: DriveState, limits: DriveLimits, hold: Hold | None,
            target: av.WheelTarget) -> av.WheelTarget:
    """The holds the drivetrain enforces itself, over whatever the controller asked:
    shutdown, e-stop, safe stop (a pause and waiting for inputs are the controller's)."""
    if hold is None:
        return target
    if hold.kind is HoldKind.SHUTDOWN:
        return shutdown_target(state, limits)
    if hold.kind is HoldKind.ESTOP:
        return av.WheelTarget(0.0, 0.0, estop_decel(state, limits), "estop")
    if hold.kind is HoldKind.SAFE_STOP:
        return av.WheelTarget(0.0, 0.0, protective_decel(state, limits), hold.reason)
    return target


def select(
    state: DriveState, item: Stamped[av.WheelTarget] | None, now: float,
    limits: DriveLimits, overdue: bool,
) -> tuple[DriveState, av.WheelTarget]:
    """The target for this tick: the controller's, a preempted stop it has not seen yet,
    or a protective stop when its output is stale (`overdue`: a missing output counts
    as stale, the start-up grace being over)."""
    if item is None or now - item.t > limits.max_age:
        stale = item is not None or overdue
        if stale != state.controller_stale:
            state = replace(state, controller_stale=stale)
        return state, av.WheelTarget(0.0, 0.0, protective_decel(state, limits), STALE_CONTROLLER)
    if item.seq <= state.hold_until_seq:
        return state, state.held if state.held is not None else item.value
    if state.held is not None or state.controller_stale:
        state = replace(state, held=None, controller_stale=False)
    return state, item.value


def slew_step(
    state: DriveState, now: float, target: av.WheelTarget, limits: DriveLimits,
    force: bool = False,
) -> tuple[DriveState, WheelCommand | None]:
    """One step toward `target` within the limits; the command to send, if any."""
    first = state.last_t is None
    dt = 0.0 if state.last_t is None else max(0.0, now - state.last_t)
    down = target.max_decel
    if first or down >= limits.avoid.max_decel:
        # The first command gets one period of slew, and so does a stop at the motors'
        # own limit (or an instant one) even in the same instant as the last command:
        # the motors cannot stop faster than they can, so asking early costs nothing.
        dt = max(dt, limits.period)
    else:
        # A ramp (a braking ramp is gentler than the motors, to keep the ball upright)
        # steps by the time passed, at most one period: no step in the same instant (a
        # full period there doubled the braking step), and a late tick (a loaded
        # machine, a frozen process) does not catch up on the time it lost in one
        # command, which the ball would feel as one jump (20 ms late at 0.15 m/s² is a
        # 3 mm/s drop within a 5 ms physics step: 0.6 m/s², and it tumbles at 0.5).
        # The ramp takes longer in time instead, never steeper.
        dt = min(dt, limits.period)
    left = bounded(slew(state.left, target.left, limits.accel, down, dt), limits.vmax)
    right = bounded(slew(state.right, target.right, limits.accel, down, dt), limits.vmax)
    # Cruising straight, the command does not change for seconds: re-sending it at
    # 100 Hz only costs CPU and bandwidth. Send changes at once, repeats as a keepalive.
    same = left == state.left and right == state.right
    if same and not force and now - state.sent_t < limits.keepalive:
        # (built, not `replace`d: this is the 100 Hz path, and replace costs several times)
        return DriveState(state.left, state.right, state.seq, now, state.sent_t,
                          state.hold_until_seq, state.held, state.controller_stale), None
    seq = state.seq + 1
    new = DriveState(left, right, seq, now, now, state.hold_until_seq, state.held,
                     state.controller_stale)
    return new, WheelCommand(now, seq, left, right, target.reason)


class Drivetrain:
    """The owner of `DriveState` and the only caller of `plant.command_wheels`."""

    __slots__ = ("_plant", "limits", "state")

    def __init__(self, plant: Plant, limits: DriveLimits) -> None:
        self._plant = plant
        self.limits = limits
        self.state = DriveState()

    def tick(self, now: float, target: av.WheelTarget, *, force: bool = False) -> None:
        self.state, cmd = slew_step(self.state, now, target, self.limits, force)
        if cmd is not None:
            self._plant.command_wheels(cmd)

    def select(self, item: Stamped[av.WheelTarget] | None, now: float,
               overdue: bool) -> av.WheelTarget:
        self.state, target = select(self.state, item, now, self.limits, overdue)
        return target

    def enforce(self, hold: Hold | None, target: av.WheelTarget) -> av.WheelTarget:
        return enforce(self.state, self.limits, hold, target)

    def hold(self, target: av.WheelTarget, until_seq: int) -> None:
        """Hold `target` until the controller's output has moved past `until_seq`."""
        self.state = replace(self.state, hold_until_seq=until_seq, held=target)

    def preempt(self, now: float, target: av.WheelTarget, until_seq: int) -> None:
        """Command `target` at once, bypassing the controller; hold it until it catches up."""
        self.hold(target, until_seq)
        self.tick(now, target, force=True)

    def interrupt(self, sensed: float, now: float, target: av.WheelTarget,
                  until_seq: int) -> None:
        """The protocol's stop for an obstacle sensed at `sensed`: out at once (`preempt`),
        except a braking ramp when the tick has already stepped at that instant: a second
        step then would double the deceleration within one physics step (0.3 m/s² each
        in the sim, tumble at 0.5), so the ramp is held for the next tick (≤ a period)."""
        if target.max_decel < self.limits.avoid.max_decel and self.state.last_t == sensed:
            self.hold(target, until_seq)
        else:
            self.preempt(now, target, until_seq)

    def stop_now(self, clock: Clock, reason: str) -> None:
        """Zero at once, whatever the speed: the last word of every exit."""
        s = self.state
        self.state = DriveState(0.0, 0.0, s.seq + 1, s.last_t, s.sent_t, s.hold_until_seq,
                                s.held, s.controller_stale)
        try:
            self._plant.command_wheels(WheelCommand(clock.now(), self.state.seq, 0.0, 0.0,
                                                    reason))
        except Exception:  # the last word must not hide the error that brought us here
            log.exception("could not command the final stop")

    async def wait_stopped(self, clock: Clock) -> None:
        """While the tasks run: wait until the ticks have braked the wheels to zero,
        at most the brake time from the commanded speed."""
        deadline = clock.now() + 3.0 * brake_time(self.state, self.limits)
        while self.state.moving and clock.now() < deadline:
            await clock.sleep(self.limits.period)

    async def brake_to_stop(self, clock: Clock) -> None:
        """After the tasks have ended: ramp down at the safe deceleration while above the
        stability speed (below it the final zero may be abrupt); then zero, whatever
        happened. Bounded by ticks (each steps one period's braking at most, however late
        it comes) and, for a machine that starves the loop, by three brake times."""
        try:
            if not self.state.moving:
                return
            lim = self.limits
            ticks = math.ceil(self.state.speed / (lim.avoid.brake_decel * lim.period)) + 5
            deadline = clock.now() + 3.0 * brake_time(self.state, lim)
            for _ in range(ticks):
                if self.state.speed <= lim.avoid.stability_speed or clock.now() > deadline:
                    return
                self.tick(clock.now(), shutdown_target(self.state, lim), force=True)
                await clock.sleep(lim.period)
        finally:
            self.stop_now(clock, SHUTDOWN)
