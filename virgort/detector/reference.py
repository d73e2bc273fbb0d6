"""The moving reference (paper §2.3) and the short moving means on the calibrated value.

`LaggedReference` predicts the obstacle-free field at the current yaw from a window of
past samples and the Earth split; `MovingMean` smooths the calibrated value before the
threshold and the bearing. docs/detector.md, "What enters the reference".
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T", complex, float)


class MovingMean(Generic[T]):
    """The last `n` values, summed afresh each time (a few values; a running sum would
    keep the rounding of one absurd reading)."""

    __slots__ = ("_q", "_zero")

    def __init__(self, n: int, zero: T) -> None:
        self._q: deque[T] = deque(maxlen=n)
        self._zero: T = zero

    def push(self, x: T) -> None:
        self._q.append(x)

    def total(self) -> T:
        return sum(self._q, self._zero)

    def mean(self) -> T:
        return sum(self._q, self._zero) / len(self._q)

    def __len__(self) -> int:
        return len(self._q)

    def clear(self) -> None:
        self._q.clear()


# A window entry: horizontal field m (T, x + iy), u = e^{-iψ}, vertical field (T), and
# the sample count k when it arrived (the reference's age).
Entry = tuple[complex, complex, float, int]
# A lag entry: m, u, bz, admissible, clean, k.
Lagged = tuple[complex, complex, float, bool, bool, int]


class LaggedReference:
    """The reference window and the lag queue in front of it.

    A sample is first evaluated against `predict`, then `offer`ed: it waits until
    `lag` newer samples have come (all at once while the window is not yet full), then
    enters the window if it was admissible when it arrived, and teaches the Earth split
    (`learn`) if it was clean. The window stores m and u apart, so a better Earth
    estimate re-predicts all of it at once.

    Invariant: `_m`, `_u` and `_z` are the sums of the window's m, u and bz, kept by
    adding each entry and subtracting the one it pushes out, and re-summed from the
    entries every 4·n admits so that rounding cannot drift.
    """

    __slots__ = ("_lag", "_lag_n", "_learn", "_m", "_n", "_since_resum", "_u", "_win", "_z",
                 "warm")

    def __init__(self, n: int, lag: int, learn: Callable[[complex, complex], None]) -> None:
        self._n = n
        self._lag_n = lag
        self._learn = learn
        self._win: deque[Entry] = deque()
        self._lag: deque[Lagged] = deque()
        self.clear()

    def clear(self) -> None:
        """Drop the window and the lag: warm up again."""
        self._win.clear()
        self._lag.clear()
        self._m = 0j
        self._u = 0j
        self._z = 0.0
        self._since_resum = 0
        self.warm = False  # the window is full

    def age(self, k: int) -> int:
        """Samples since the middle entry of the full window arrived (0 until it is full)."""
        win = self._win
        return k - win[len(win) // 2][3] if len(win) >= self._n else 0

    def predict(
        self, m: complex, u: complex, bz: float, earth: complex, unc: float
    ) -> tuple[complex, float, float]:
        """(calibrated horizontal, calibrated vertical, margin) for a sample: the sample
        minus the reference predicted at its yaw; the margin is how far the reference
        extrapolates in yaw times what the Earth estimate may still be wrong by (`unc`).
        All zero while the window is empty."""
        n = len(self._win)
        if not n:
            return 0j, 0.0, 0.0
        inv = 1.0 / n
        c = m - ((self._m - earth * self._u) * inv + u * earth)
        return c, bz - self._z * inv, unc * abs(u - self._u * inv)

    def offer(
        self, m: complex, u: complex, bz: float, admissible: bool, clean: bool, k: int,
        warm: bool,
    ) -> None:
        """Queue sample k; the oldest lagged sample moves on (every one while not warm)."""
        lag = self._lag
        lag.append((m, u, bz, admissible, clean, k))
        if not warm:
            while lag:
                self._admit(*lag.popleft())
        elif len(lag) > self._lag_n:
            self._admit(*lag.popleft())

    def drop_lag(self) -> None:
        """Forget the queued samples (they saw an obstacle's onset)."""
        self._lag.clear()

    def _admit(
        self, m: complex, u: complex, bz: float, admissible: bool, clean: bool, k: int
    ) -> None:
        if clean:
            self._learn(m, u)
        if not admissible:
            return
        win = self._win
        win.append((m, u, bz, k))
        self._m += m
        self._u += u
        self._z += bz
        if len(win) > self._n:
            om, ou, oz, _ = win.popleft()
            self._m -= om
            self._u -= ou
            self._z -= oz
        else:
            self.warm = len(win) == self._n
        self._since_resum += 1
        if self._since_resum >= 4 * self._n:
            self._since_resum = 0
            self._m = sum((e[0] for e in win), 0j)
            self._u = sum((e[1] for e in win), 0j)
            self._z = math.fsum(e[2] for e in win)
