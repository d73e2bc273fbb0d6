"""The runtime's side of the stop-turn-go protocol: when a flagged obstacle is taken,
what a new goal does to a protocol under way, and the detour clock while the robot is
held (docs/control.md, "The runtime's rules"). Pure functions over the protocol's
records; the sensing and controller tasks call them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from virgort.control.avoidance import _INTERRUPTIBLE, AvoidParams, AvoidState, Mode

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
# Caution before the flag: the one-pole mean of |ΔB| over this many samples, every sample
# (docs/control.md, "Caution before the flag"). While it is at or above
# `AvoidParams.caution`, TRACKING runs at the careful speed for at least CAUTION_HOLD_S.
_NEAR_SAMPLES = 8
CAUTION_HOLD_S = 1.0  # s


@dataclass(frozen=True, slots=True)
class FlagWatch:
    """The sensing side's view of the detector's flag: the last sample's flag, whether
    a flagged obstacle waits for the protocol to take it, and the slow mean of |ΔB|
    (T) with its lowest value since the drive under a sustained flag began; `near` is
    the caution's mean of |ΔB| (T), kept on every sample."""

    flagged: bool = False
    pending: bool = False
    slow: float | None = None
    low: float | None = None
    near: float = 0.0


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
    near = watch.near + (magnitude - watch.near) / _NEAR_SAMPLES if params.caution else 0.0
    if (flagged is watch.flagged and pending is watch.pending and slow is None
            and watch.slow is None and watch.low is None and near == watch.near):
        return watch, new  # unchanged (most samples without caution): no new record
    return FlagWatch(flagged, pending, slow, low, near), new


def caution(state: AvoidState, watch: FlagWatch, t: float, params: AvoidParams
            ) -> AvoidState | None:
    """Steel may be near before the flag rises: while the caution mean of |ΔB| is at or
    above `params.caution`, keep the careful speed on for CAUTION_HOLD_S more (the state
    to send), so that a flag that follows stops the ball abruptly rather than braking.
    None: nothing to change (off, below the level, or refreshed less than half a hold
    ago)."""
    if not params.caution or watch.near < params.caution:
        return None
    if state.careful_until >= t + CAUTION_HOLD_S / 2:
        return None
    return replace(state, careful_until=t + CAUTION_HOLD_S)


def obstacle_taken(watch: FlagWatch) -> FlagWatch:
    """`on_detection` took the pending obstacle."""
    return replace(watch, pending=False)


def on_new_goal(state: AvoidState, t: float, obstacle_sensed: bool) -> AvoidState | None:
    """A new mission: the protocol starts afresh (IDLE), unless a stop-turn-go is under
    way and its obstacle is still sensed (None: keep the state). That one finishes
    first, then the robot heads for the new goal from where it is; one whose obstacle
    is gone may be dropped, since if it is still there the flag rises again. The steel
    met and the careful speed outlast the mission: the steel has not moved."""
    if state.mode in PROTOCOL_MODES and obstacle_sensed:
        return None
    return AvoidState(mode=Mode.IDLE, since=t, careful_until=state.careful_until,
                      steel=state.steel)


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
