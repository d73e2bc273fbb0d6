"""Deciding: the obstacle flag, and how a reading from behind is read.

`FlagState` is hysteresis, minimum run, the frontal gate and the bounds on how long a
flag or a held-out reference may last; `RearRule` tells steel behind from another robot
ahead. docs/detector.md, "Deciding" and "Steel behind or a robot ahead".
"""

from __future__ import annotations

import enum
import math
from collections import deque

from virgort.detector.params import DetectorParams

# A reading from the rear sector is mirrored into a robot ahead only on evidence that
# static steel cannot give: the robot drives forward faster than ROBOT_MIN_FORWARD_MPS
# and |ΔB| grew by ROBOT_GROWTH over the last ROBOT_GROWTH_SAMPLES (steel at a bearing
# beyond 90° recedes from a robot driving forward), and no steel was seen on that side
# (unmirrored, ≥ release level) in the last STEEL_MEMORY_SAMPLES: the mirror turns the
# robot toward the reading's side, so never toward known steel.
ROBOT_MIN_FORWARD_MPS = 0.005
ROBOT_GROWTH = 1.1
ROBOT_GROWTH_SAMPLES = 40
STEEL_MEMORY_SAMPLES = 240


class Change(enum.Enum):
    """What one `FlagState.decide` did."""

    NONE = "none"
    RAISED = "raised"
    CLEARED = "cleared"
    REBASE = "rebase"  # the flag lasted too long: drop the reference


class FlagState:
    """The flag on the smoothed magnitude, and what it lets into the reference.

    Raised after `min_run` consecutive samples at or above threshold + margin with |α|
    inside the frontal sector; cleared below release + margin, whatever α (the avoidance
    turn moves the obstacle to the side). The margin is what the yaw compensation may
    still get wrong: while the Earth split is unknown a turn alone can look like an
    obstacle, so the flag is neither raised nor held by what the margin may explain.
    """

    __slots__ = ("_admit", "_hold_max", "_len", "_max_flag", "_min_run", "_release",
                 "_run", "_sector", "_threshold", "flagged")

    def __init__(self, p: DetectorParams) -> None:
        self._threshold = p.threshold
        self._release = p.release
        self._admit = p.admit
        self._sector = p.frontal_sector
        self._min_run = p.min_run
        self._max_flag = p.max_flag_samples
        self._hold_max = p.hold_max_samples
        self.clear()

    def clear(self) -> None:
        self.flagged = False
        self._run = 0
        self._len = 0

    def decide(self, mag: float, alpha: float, margin: float) -> Change:
        """One warmed-up sample's |ΔB| (T), reported bearing (rad) and margin (T)."""
        if self.flagged:
            self._len += 1
            if mag < self._release + margin:
                self.flagged = False
                self._run = 0
                return Change.CLEARED
            # A "flag" this long is a lasting change of the background (the robot was
            # moved, a magnet shifted), not an obstacle: the caller starts again.
            return Change.REBASE if self._len > self._max_flag else Change.NONE
        if mag >= self._threshold + margin and abs(alpha) <= self._sector:
            self._run += 1
            if self._run >= self._min_run:
                self.flagged = True
                self._len = 0
                return Change.RAISED
        else:
            self._run = 0
        return Change.NONE

    def admits(self, mag: float) -> bool:
        """A warmed-up sample may enter the reference: not flagged and below `admit`.
        Held out otherwise, so the tail of an obstacle is never averaged in (it would
        leave a phantom pointing the other way once the obstacle is gone)."""
        return not self.flagged and mag < self._admit

    def clean(self, mag: float, margin: float) -> bool:
        """The sample may teach the Earth split: nothing was seen in it."""
        return not self.flagged and mag < self._threshold + margin

    def too_old(self, age: int) -> bool:
        """Re-warm: half the reference arrived more than `hold_max` samples ago and no
        flag is up. A phantom that keeps crossing the threshold, or a lasting change of
        the background with a rare sample slipping in, is started afresh from here."""
        return not self.flagged and age > self._hold_max


class RearRule:
    """Steel behind or another robot ahead: the bearing to report for a raw direction.

    Steel bends the field toward itself, another robot's opposing magnets push it away:
    a reading within `robot_sector` of straight behind is mirrored by 180° only on the
    evidence above (forward speed, growth, no steel recently on that side). The reading
    is latched when a flag rises (`latch`): a robot stays a robot while the turn moves it
    round to the side, steel stays steel.
    """

    __slots__ = ("_hist", "_rear", "_release", "_steel_at", "robot")

    def __init__(self, p: DetectorParams) -> None:
        self._rear = math.pi - p.robot_sector
        self._release = p.release
        # |mean calibrated vector| over the alpha window, for the growth evidence.
        self._hist: deque[float] = deque(maxlen=ROBOT_GROWTH_SAMPLES + 1)
        self.reset()

    def reset(self) -> None:
        """Forget everything, where steel was seen included."""
        # Sample count when steel (an unmirrored reading ≥ release) was last seen on the
        # left (index 0) and on the right (index 1); `clear` keeps it.
        self._steel_at = [-(10**9), -(10**9)]
        self.clear()

    def clear(self) -> None:
        """Forget the growth history and the latch (not where steel was seen)."""
        self._hist.clear()
        self.robot = False  # how the raised flag was read: True = another robot

    def is_rear(self, raw: float) -> bool:
        return abs(raw) > self._rear

    def latch(self, alpha: float, raw: float) -> None:
        """A flag rose with bearing `alpha` read from `raw`."""
        self.robot = alpha != raw

    def bearing(
        self, raw: float, mean_mag: float, mag: float, v: float | None, k: int, flagged: bool
    ) -> float:
        """`raw` itself, or mirrored when it is another robot ahead. `mean_mag` is |ΔB|
        over the alpha window, `mag` the smoothed |ΔB|, `v` the forward speed (m/s) if
        known, `k` the sample count, `flagged` the flag before this sample."""
        self._hist.append(mean_mag)
        side = 0 if raw >= 0.0 else 1
        if flagged:
            if self.robot:
                return raw - math.copysign(math.pi, raw)
            if mag >= self._release:
                self._steel_at[side] = k
            return raw
        if abs(raw) <= self._rear:
            if mag >= self._release:
                self._steel_at[side] = k
            return raw
        hist = self._hist
        forward = v is not None and v > ROBOT_MIN_FORWARD_MPS
        grows = len(hist) > ROBOT_GROWTH_SAMPLES and hist[-1] >= ROBOT_GROWTH * hist[0]
        if forward and grows and k - self._steel_at[side] > STEEL_MEMORY_SAMPLES:
            return raw - math.copysign(math.pi, raw)
        return raw
