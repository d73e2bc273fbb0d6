"""`Robot`: one robot's runtime seen from a script — an `await`-able action per command
verb and `wait` for a mission's end, on top of `Telemetry`'s streams.

A `Robot` keeps two subscriptions for its whole life (events and status), so that the
end of a mission is known the moment the runtime publishes it, whoever waits for it and
whenever.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import zenoh

from virgort.client import bridge
from virgort.client.errors import (
    Busy,
    ClientClosed,
    NoReply,
    ProtocolError,
    RemoteError,
    RuntimeRestarted,
    WaitTimeout,
    remote_error,
)
from virgort.client.streams import Telemetry, event_record, status_record
from virgort.errors import TransportError
from virgort.transport.keys import token_owner

if TYPE_CHECKING:  # (loaded when first needed: `import virgort.client` is light)
    from virgort.client.missions import MissionTracker
    from virgort.client.types import MissionResult
    from virgort.runtime.status import RuntimeStatus

log = logging.getLogger("virgort.client")

BUSY_FIRST_S = 0.01  # back-off of a stop refused as `busy`: doubled each time up to
BUSY_MAX_S = 0.2


class Robot(Telemetry):
    """One robot's runtime, reached over a Zenoh session: its streams (`Telemetry`),
    a coroutine per command verb, and `wait`.

    Make one with `virgort.client.connect` (or `Fleet`); it is closed with the
    connection. Every method is a coroutine or an async generator to be used on the loop
    that opened it.

    Parameters
    ----------
    session : zenoh.Session
        An open session (not closed by the robot).
    robot_id : str
        The robot's id (``[A-Za-z0-9_-]``, 1–32 characters).
    reply_timeout : float
        Default time to wait for a command's reply, s.
    """

    def __init__(self, session: zenoh.Session, robot_id: str, *,
                 reply_timeout: float = 3.0) -> None:
        super().__init__(session, robot_id)
        self.reply_timeout = reply_timeout
        self._missions: MissionTracker | None = None  # from the first mission or wait on
        self._subs: list[Any] = []
        self._runtimes: dict[str, bool] = {}  # runtime token owner → alive
        self._serving: str | None = None  # the runtime whose missions are tracked

    def _on_runtime(self, key: str, alive: bool) -> None:
        """A runtime token came or went. The runtime whose missions are tracked is the
        first one seen; once its token has gone and another runtime's is there, that one
        has taken over (a restart): what was known is void. A second runtime beside a
        live one (a conflict the runtimes report themselves) changes nothing here."""
        self._runtimes[token_owner(key)] = alive
        live = [o for o, up in self._runtimes.items() if up]
        if self._serving is None or self._serving in live or not live:
            self._serving = self._serving or (live[0] if live else None)
            return
        log.info("%s: runtime %s took over; missions waited for are lost", self.robot_id,
                 live[0])
        self._serving = live[0]
        self._tracker().restarted(RuntimeRestarted(self.robot_id))

    async def start(self) -> None:
        """Nothing to declare yet (called by `connect`): the subscriptions that `wait`
        reads come with the first `goto`, `waypoints` or `wait` (see `_tracker`)."""

    def _tracker(self) -> MissionTracker:
        """The mission bookkeeping, started at the first use (on the loop): its
        subscriptions to the events, the status and the runtime's liveliness."""
        if self._missions is None:
            from virgort.client.missions import MissionTracker

            self._missions = MissionTracker()
            self._subs = [
                bridge.subscribe(self._session, self.keys.events, self._on_event),
                bridge.subscribe(self._session, self.keys.runtime_status, self._on_status),
                bridge.watch_liveliness(self._session, self.keys.alive_runtime,
                                        self._on_runtime)]
        return self._missions

    def _on_event(self, _key: str, raw: bytes) -> None:
        try:
            self._tracker().event(event_record(raw))
        except (TransportError, ProtocolError) as exc:
            log.debug("%s: event not understood: %s", self.robot_id, exc)

    def _on_status(self, _key: str, raw: bytes) -> None:
        try:
            self._tracker().status(status_record(raw).mission)
        except (TransportError, ProtocolError) as exc:
            log.debug("%s: status not understood: %s", self.robot_id, exc)

    async def close(self) -> None:
        """Undeclare every subscription; open streams end, waits raise `ClientClosed`."""
        if self._closed:
            return
        self._end_streams()
        for sub in self._subs:
            bridge.undeclare(sub)
        if self._missions is not None:
            self._missions.fail_all(ClientClosed(f"{self.robot_id}: connection closed"))

    # ------------------------------------------------------------------ commands

    async def call(self, verb: str, body: Mapping[str, Any] | None = None, *,
                   raw: bytes | None = None, timeout: float | None = None) -> dict[str, Any]:
        """Send one command and return its reply as sent, ``{"ok": ..., ...}``.

        Parameters
        ----------
        verb : str
            The command verb (any well-formed one: unknown verbs get an error reply).
        body : Mapping, optional
            The request, JSON-encoded.
        raw : bytes, optional
            The payload as bytes instead of `body`.
        timeout : float, optional
            Time to wait for a reply, s (default `reply_timeout`).

        Returns
        -------
        dict
            The reply: ``{"ok": true, "data": ...}`` or ``{"ok": false, "error": {...}}``.

        Raises
        ------
        NoReply
            If no reply came in time.
        ProtocolError
            If the reply is not a command reply.
        """
        if self._closed:
            raise ClientClosed(f"{self.robot_id}: connection closed")
        timeout = self.reply_timeout if timeout is None else timeout
        payload = raw if raw is not None else (
            None if body is None else json.dumps(body, separators=(",", ":")).encode())
        got = await bridge.ask(self._session, self.keys.cmd(verb), payload, timeout)
        if got is None:
            raise NoReply(self.robot_id, verb, timeout)
        try:
            reply = json.loads(got.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise ProtocolError(f"{self.robot_id} {verb}: reply is not JSON") from exc
        if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
            raise ProtocolError(f"{self.robot_id} {verb}: reply has no boolean 'ok'")
        return reply

    async def _command(self, verb: str, body: Mapping[str, Any] | None = None, *,
                       timeout: float | None = None, retry_busy: bool = False) -> Any:
        """The reply's `data`; the `RemoteError` leaf for an error reply. `retry_busy`:
        a `busy` refusal is asked again with back-off until the timeout."""
        timeout = self.reply_timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        delay = BUSY_FIRST_S
        while True:
            left = max(0.0, deadline - time.monotonic())
            reply = await self.call(verb, body, timeout=left)
            if reply["ok"]:
                return reply.get("data")
            err = reply.get("error") or {}
            exc = remote_error(str(err.get("code", "internal")), str(err.get("message", "")),
                               field=err.get("field"), robot=self.robot_id, verb=verb)
            if not (retry_busy and isinstance(exc, Busy)
                    and time.monotonic() + delay < deadline):
                raise exc
            await asyncio.sleep(delay)
            delay = min(2 * delay, BUSY_MAX_S)

    def _mission_id(self, data: Any, verb: str) -> int:
        mission = data.get("mission") if isinstance(data, dict) else None
        if not isinstance(mission, int) or isinstance(mission, bool):
            raise ProtocolError(f"{self.robot_id} {verb}: reply carries no mission id")
        self._tracker().started(mission)
        return mission

    async def goto(self, x_m: float, y_m: float, *, timeout: float | None = None) -> int:
        """Start a one-waypoint mission to (`x_m`, `y_m`), world frame, m.

        Returns
        -------
        int
            The new mission's id (give it to `wait`).

        Raises
        ------
        Estopped, Held, BadRequest, RemoteError
            If the runtime refuses it (the leaf names the code).
        NoReply
            If no reply came in time.
        """
        self._tracker()  # listening before the mission starts
        data = await self._command("goto", {"x_m": x_m, "y_m": y_m}, timeout=timeout)
        return self._mission_id(data, "goto")

    async def waypoints(self, points: Iterable[tuple[float, float]], *,
                        timeout: float | None = None) -> int:
        """Replace the mission with `points`, (x, y) pairs in m, visited in order.

        Returns
        -------
        int
            The new mission's id.

        Raises
        ------
        Estopped, Held, BadRequest, RemoteError
            If the runtime refuses it.
        NoReply
            If no reply came in time.
        """
        body = {"points": [{"x_m": x, "y_m": y} for x, y in points]}
        self._tracker()
        return self._mission_id(await self._command("waypoints", body, timeout=timeout),
                                "waypoints")

    async def stop(self, *, timeout: float | None = None) -> None:
        """Pause: the robot brakes and holds until `resume` or a new mission. A `busy`
        refusal is retried with back-off until `timeout`."""
        await self._command("stop", timeout=timeout, retry_busy=True)

    async def resume(self, *, timeout: float | None = None) -> None:
        """Lift a pause (after `stop` or `reset`); refused while the robot is held."""
        await self._command("resume", timeout=timeout)

    async def estop(self, *, timeout: float | None = None) -> None:
        """Latch the emergency stop: the wheels go to zero at once. A `busy` refusal is
        retried with back-off until `timeout`; `reset` clears the latch."""
        await self._command("estop", timeout=timeout, retry_busy=True)

    async def reset(self, *, timeout: float | None = None) -> None:
        """Clear the e-stop latch and a latched safe stop; the robot stays paused."""
        await self._command("reset", timeout=timeout)

    async def status(self, *, timeout: float | None = None) -> RuntimeStatus:
        """The runtime's status now (the ``status`` command).

        Returns
        -------
        RuntimeStatus
            The runtime's own status record (`virgort.runtime.status`).
        """
        from virgort.client.wire import status_of

        st = status_of(await self._command("status", timeout=timeout) or {})
        if self._missions is not None:
            self._missions.status(st.mission)
        return st

    async def get_params(self, *, timeout: float | None = None) -> dict[str, Any]:
        """The parameters that may be changed at run time, by dotted name (SI, or the
        unit the name says)."""
        return dict(await self._command("config", timeout=timeout) or {})

    async def set_params(self, changes: Mapping[str, Any], *,
                         timeout: float | None = None) -> dict[str, Any]:
        """Change run-time parameters (all or none: a bad one raises `BadRequest` naming
        it in `field`).

        Returns
        -------
        dict
            Every run-time parameter after the change.
        """
        if not changes:
            return await self.get_params(timeout=timeout)
        return dict(await self._command("config", {"set": dict(changes)}, timeout=timeout)
                    or {})

    # ------------------------------------------------------------------ waiting

    async def wait(self, mission: int, *, timeout: float | None = None) -> MissionResult:
        """Until `mission` ends: reached, failed, or cancelled by a newer mission.

        Resolved by the runtime's event for that id (or a status publication showing
        it), never by another mission's. A mission that ended before the call is
        answered from what this connection saw, and one status query catches a mission
        that ended before the connection was made.

        Parameters
        ----------
        mission : int
            The id `goto` or `waypoints` returned.
        timeout : float, optional
            At most this long, s (default: no limit).

        Returns
        -------
        MissionResult
            How it ended.

        Raises
        ------
        WaitTimeout
            If it had not ended within `timeout`.
        RuntimeRestarted
            If a new runtime process took over the robot meanwhile (the mission is lost).
        ClientClosed
            If the connection closed first.
        """
        if self._closed:
            raise ClientClosed(f"{self.robot_id}: connection closed")
        tracker = self._tracker()
        fut = tracker.waiter(mission)
        check = None if fut.done() else asyncio.create_task(
            self._check_once(), name=f"client:{self.robot_id}:wait-check")
        try:
            async with asyncio.timeout(timeout):
                return await fut
        except TimeoutError:
            raise WaitTimeout(self.robot_id, mission, timeout or 0.0) from None
        finally:
            tracker.forget(mission, fut)
            if check is not None:
                check.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await check

    async def _check_once(self) -> None:
        """Ask the status once (a mission that ended before anything was seen)."""
        try:
            await self.status()
        except (RemoteError, NoReply, ProtocolError, ClientClosed) as exc:
            log.debug("%s: status check for wait failed: %s", self.robot_id, exc)
