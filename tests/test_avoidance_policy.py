"""The runtime's side of the stop-turn-go protocol, by literal tables: when a flagged
obstacle is taken (pending, retried per sample, re-armed under a sustained flag), what
a new goal does to a protocol under way, and the detour clock during a hold."""

from __future__ import annotations

import math

import pytest

from virgort.control.avoidance import AvoidParams, AvoidState, Mode
from virgort.control.rules import (
    BUSY_MODES,
    PROTOCOL_MODES,
    FlagWatch,
    obstacle_taken,
    on_new_goal,
    track_hold,
    watch_flag,
)

P = AvoidParams()
FRONTAL = math.radians(30.0)
UT = 1e-6


@pytest.mark.parametrize(("mode", "busy", "protocol"), [
    (Mode.IDLE, False, False),
    (Mode.TRACKING, False, False),
    (Mode.BRAKING, True, True),
    (Mode.STOPPING, True, True),
    (Mode.STOPPED, True, True),
    (Mode.TURNING, True, True),
    (Mode.DETOUR, False, True),
    (Mode.DONE, False, False),
])
def test_mode_sets(mode: Mode, busy: bool, protocol: bool) -> None:
    """BUSY: handling an obstacle already (a new flag is the same one); PROTOCOL: a
    stop-turn-go under way (BUSY and the detour)."""
    assert (mode in BUSY_MODES, mode in PROTOCOL_MODES) == (busy, protocol)


# (watch, flagged, |ΔB| T, α rad, v m/s, mode) → (flagged, pending, new, slow, low)
WATCH: list[tuple[FlagWatch, bool, float, float, float | None, Mode,
                  tuple[bool, bool, bool, float | None, float | None]]] = [
    # a rising flag is pending unless the protocol is busy; it is recorded either way
    (FlagWatch(), True, 1 * UT, 0.0, 0.05, Mode.TRACKING, (True, True, True, None, None)),
    (FlagWatch(), True, 1 * UT, 0.0, 0.05, Mode.IDLE, (True, True, True, None, None)),
    (FlagWatch(), True, 1 * UT, 0.0, 0.0, Mode.BRAKING, (True, False, True, None, None)),
    (FlagWatch(), True, 1 * UT, 0.0, 0.0, Mode.TURNING, (True, False, True, None, None)),
    # pending stays while the flag does (retried on every sample), and drops with it
    (FlagWatch(True, True), True, 1 * UT, 0.0, 0.0, Mode.STOPPED,
     (True, True, False, None, None)),
    (FlagWatch(True, True), False, 0.0, 0.0, 0.0, Mode.IDLE,
     (False, False, False, None, None)),
    # a sustained flag while driving: the slow mean starts, and grows by 1/16 a sample
    (FlagWatch(True, False), True, 2 * UT, 0.0, 0.05, Mode.DETOUR,
     (True, False, False, 2 * UT, 2 * UT)),
    (FlagWatch(True, False, 1 * UT, 1 * UT), True, 1.16 * UT, 0.0, 0.05, Mode.TRACKING,
     (True, False, False, 1.01 * UT, 1 * UT)),
    # grown by 30 % within the frontal sector: re-armed (pending, recorded)
    (FlagWatch(True, False, 3 * UT, 2 * UT), True, 3 * UT, 0.2, 0.05, Mode.TRACKING,
     (True, True, True, 3 * UT, 2 * UT)),
    # ... not outside it, nor when not driving forward, nor outside TRACKING/DETOUR
    (FlagWatch(True, False, 3 * UT, 2 * UT), True, 3 * UT, math.radians(40), 0.05,
     Mode.TRACKING, (True, False, False, 3 * UT, 2 * UT)),
    (FlagWatch(True, False, 3 * UT, 2 * UT), True, 3 * UT, 0.0, 0.001, Mode.TRACKING,
     (True, False, False, None, None)),
    (FlagWatch(True, False, 3 * UT, 2 * UT), True, 3 * UT, 0.0, None, Mode.TRACKING,
     (True, False, False, None, None)),
    (FlagWatch(True, False, 3 * UT, 2 * UT), True, 3 * UT, 0.0, 0.05, Mode.DONE,
     (True, False, False, None, None)),
    # the low keeps the lowest slow mean since the drive began
    (FlagWatch(True, False, 2 * UT, 2 * UT), True, 0.4 * UT, 0.0, 0.05, Mode.DETOUR,
     (True, False, False, 1.9 * UT, 1.9 * UT)),
]


@pytest.mark.parametrize(("watch", "flagged", "magnitude", "alpha", "v", "mode", "want"),
                         WATCH)
def test_watch_flag(watch: FlagWatch, flagged: bool, magnitude: float, alpha: float,
                    v: float | None, mode: Mode,
                    want: tuple[bool, bool, bool, float | None, float | None]) -> None:
    """One detector sample: whether a flagged obstacle waits for the protocol, whether
    it is a new one to record, and the slow mean of |ΔB| under a sustained flag."""
    new, record = watch_flag(watch, flagged, magnitude, alpha, v, mode, P, FRONTAL)
    assert (new.flagged, new.pending, record) == want[:3]
    for got, exp in ((new.slow, want[3]), (new.low, want[4])):
        assert got == (None if exp is None else pytest.approx(exp, rel=1e-12))


def test_obstacle_taken_clears_pending_only() -> None:
    """`on_detection` took the obstacle: it is no longer pending; the rest stays."""
    assert obstacle_taken(FlagWatch(True, True, 1.0, 0.5)) == FlagWatch(True, False, 1.0, 0.5)


@pytest.mark.parametrize(("mode", "sensed", "keeps"), [
    (Mode.IDLE, False, False),
    (Mode.TRACKING, True, False),
    (Mode.DONE, True, False),
    (Mode.BRAKING, True, True),
    (Mode.STOPPED, False, False),
    (Mode.TURNING, True, True),
    (Mode.DETOUR, True, True),
    (Mode.DETOUR, False, False),
])
def test_new_goal_during_a_protocol(mode: Mode, sensed: bool, keeps: bool) -> None:
    """A new mission restarts the protocol from IDLE, except a stop-turn-go under way
    whose obstacle is still flagged: that one finishes first."""
    state = AvoidState(mode=mode, since=1.0, alpha=0.1)
    got = on_new_goal(state, 5.0, sensed)
    assert got == (None if keeps else AvoidState(mode=Mode.IDLE, since=5.0))


def test_a_new_goal_keeps_the_steel_met_and_the_careful_speed() -> None:
    """Steel does not move with the mission: the memory and the careful time stay."""
    steel = ((1.0, 0.3, 0.05),)
    state = AvoidState(mode=Mode.TRACKING, since=1.0, careful_until=7.0, steel=steel)
    got = on_new_goal(state, 5.0, False)
    assert got == AvoidState(mode=Mode.IDLE, since=5.0, careful_until=7.0, steel=steel)


# (state.since, hold_since, holding, t) → (hold_since, shifted since or None)
HOLD: list[tuple[float, float | None, bool, float, tuple[float | None, float | None]]] = [
    (5.0, None, True, 10.0, (10.0, None)),  # a hold begins
    (5.0, 8.0, True, 10.0, (8.0, None)),  # it goes on
    (5.0, None, False, 10.0, (None, None)),  # no hold
    (5.0, 8.0, False, 10.0, (None, 7.0)),  # it ended after 2 s: the mode began 2 s later
]


@pytest.mark.parametrize(("since", "hold_since", "holding", "t", "want"), HOLD)
def test_detour_clock_does_not_count_held_time(
    since: float, hold_since: float | None, holding: bool, t: float,
    want: tuple[float | None, float | None],
) -> None:
    """The protocol's timers count driving time: a hold's length moves `since` on."""
    state = AvoidState(mode=Mode.DETOUR, since=since)
    got_since, shifted = track_hold(state, hold_since, holding, t)
    assert (got_since, None if shifted is None else shifted.since) == want
    if shifted is not None:
        assert shifted.mode is Mode.DETOUR
