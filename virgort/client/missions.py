"""Which missions have ended, as far as one client has seen: the bookkeeping behind
`Robot.wait`, fed by the runtime's events and status publications (no polling).

A mission ends when the runtime says so for *its* id (`mission_reached`,
`mission_failed`, or a status showing it reached or failed), or when a newer mission
starts (it is then cancelled). Loop-only; no I/O, no clock: tested with plain calls.
"""

from __future__ import annotations

import asyncio
from collections import OrderedDict

from virgort.client.types import Ending, MissionResult
from virgort.client.wire import RuntimeEvent
from virgort.runtime import journal as jr
from virgort.runtime.mission import MissionOutcome
from virgort.runtime.status import MissionStatus

KEEP_ENDED = 256  # ended missions remembered (a wait for an older one is answered from here)


class MissionTracker:
    """The ends of missions seen so far, and the futures waiting for others.

    Attributes
    ----------
    newest : int
        The newest mission id seen started (0: none).
    """

    def __init__(self) -> None:
        self.newest = 0
        self._ended: OrderedDict[int, MissionResult] = OrderedDict()
        self._waiters: dict[int, list[asyncio.Future[MissionResult]]] = {}

    def result(self, mission: int) -> MissionResult | None:
        """How `mission` ended, if that is known."""
        if mission in self._ended:
            return self._ended[mission]
        if mission < self.newest:  # replaced by a newer one before its end was seen
            return MissionResult(mission, Ending.CANCELLED, by=self.newest)
        return None

    def waiter(self, mission: int) -> asyncio.Future[MissionResult]:
        """A future resolved with the end of `mission` (already done if it is known)."""
        fut: asyncio.Future[MissionResult] = asyncio.get_running_loop().create_future()
        known = self.result(mission)
        if known is not None:
            fut.set_result(known)
        else:
            self._waiters.setdefault(mission, []).append(fut)
        return fut

    def forget(self, mission: int, fut: asyncio.Future[MissionResult]) -> None:
        """Drop a waiter that gave up (timed out or cancelled)."""
        waiting = self._waiters.get(mission, [])
        if fut in waiting:
            waiting.remove(fut)
        if not waiting:
            self._waiters.pop(mission, None)

    def restarted(self, exc: BaseException) -> None:
        """A new runtime took over: what was known is void (it numbers missions afresh),
        and every waiter raises `exc`."""
        self.fail_all(exc)
        self._ended.clear()
        self.newest = 0

    def fail_all(self, exc: BaseException) -> None:
        """Every waiter raises `exc` (the connection closed, the runtime restarted)."""
        for futs in self._waiters.values():
            for f in futs:
                if not f.done():
                    f.set_exception(exc)
        self._waiters.clear()

    # ------------------------------------------------------------------ what was seen

    def started(self, mission: int) -> None:
        """A mission started: every older one still waited for was cancelled by it."""
        if mission <= self.newest:
            return
        self.newest = mission
        for older in [m for m in self._waiters if m < mission]:
            self.ended(MissionResult(older, Ending.CANCELLED, by=mission))

    def ended(self, result: MissionResult) -> None:
        """A mission ended (the first word on it stands)."""
        if result.mission in self._ended:
            return
        self._ended[result.mission] = result
        while len(self._ended) > KEEP_ENDED:
            self._ended.popitem(last=False)
        for f in self._waiters.pop(result.mission, []):
            if not f.done():
                f.set_result(result)

    def event(self, event: RuntimeEvent) -> None:
        """An event from the runtime's event stream."""
        match event:
            case jr.MissionStarted(id=mission):
                self.started(mission)
            case jr.MissionReached(mission=mission):
                self.ended(MissionResult(mission, Ending.REACHED))
            case jr.MissionFailed(mission=mission, reason=reason):
                self.ended(MissionResult(mission, Ending.FAILED, reason=reason))

    def status(self, mission: MissionStatus) -> None:
        """The mission part of a status (published, or a `status` reply)."""
        if mission.id == 0:
            return
        self.started(mission.id)
        if mission.id == self.newest and mission.state in (MissionOutcome.REACHED,
                                                           MissionOutcome.FAILED):
            self.ended(MissionResult(mission.id, Ending(mission.state.value)))
