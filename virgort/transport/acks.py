"""How long the plant has not acknowledged a wheel command: the link's age as the
runtime's own clock sees it.

The plant echoes, in every pose it publishes, the `seq` of the newest wheel command it
has received (`ack`). A command still unacknowledged after the link's maximum age means
the plant acts on commands that old (a delayed or one-way broken link), although its
samples may keep arriving on time. Only round trips are measured, so the two ends'
clocks never need to agree. A plant that echoes nothing (an older bridge) is not judged.
"""

from __future__ import annotations

import threading
from collections import OrderedDict


class CommandAcks:
    """Wheel commands sent and not yet acknowledged (`sent` on the loop's thread,
    `acked` on Zenoh's: a lock between them)."""

    def __init__(self, max_age_s: float, keep: int = 512) -> None:
        self.max_age_s = max_age_s
        self._keep = keep
        self._lock = threading.Lock()
        self._unacked: OrderedDict[int, float] = OrderedDict()  # seq -> sent at, in order
        self._echoing = False  # has the plant ever acknowledged (it knows how)
        self.round_trip: float | None = None  # of the newest command acknowledged, s

    def sent(self, seq: int, at: float) -> None:
        with self._lock:
            self._unacked[seq] = at
            if len(self._unacked) > self._keep:
                self._unacked.popitem(last=False)

    def acked(self, seq: int, now: float) -> None:
        """The plant has every command up to `seq` (seen at `now`). A seq this side never
        sent (the echo of another runtime's or an earlier run's command) acknowledges
        nothing."""
        with self._lock:
            self._echoing = True
            if seq not in self._unacked:
                return
            self.round_trip = now - self._unacked[seq]
            while self._unacked:
                first = next(iter(self._unacked))
                if first > seq:
                    break
                del self._unacked[first]

    def age(self, now: float) -> float:
        """How long the oldest unacknowledged command has been on its way, s (0: none)."""
        with self._lock:
            if not self._echoing or not self._unacked:
                return 0.0
            return now - next(iter(self._unacked.values()))

    def ok(self, now: float) -> bool:
        """Neither a command on its way nor the last round trip longer than the maximum
        age (the round trip keeps a steadily slow link stale between acknowledgements,
        when the oldest command on its way may be younger than the limit)."""
        rtt = self.round_trip
        return self.age(now) <= self.max_age_s and (rtt is None or rtt <= self.max_age_s)
