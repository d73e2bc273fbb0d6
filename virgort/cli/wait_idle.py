"""`virgort cmd wait-idle`: until the robot's mission ends, told by the runtime's own
events and status publications (`virgort.client.Robot.wait`), not by asking for the
status again and again. One status query first learns which mission is under way
(`Robot.wait` asks once more, for a mission that ended before it listened), one last one
gives the pose to print: the rest is listening. It runs the client on one
`asyncio.run`, over the session cmd built from its flags.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from typing import Any

import zenoh

from virgort.cli.cmd import print_reply
from virgort.cli.common import EXIT_FAIL, EXIT_OK, EXIT_USAGE
from virgort.client import (
    ClientError,
    Ending,
    NoReply,
    ProtocolError,
    Robot,
    WaitTimeout,
    connect,
)
from virgort.errors import CommandError
from virgort.outcome import MissionOutcome

BUSY_PAUSE_S = 0.2  # a status refused as `busy` (rate limit) is asked again after this


async def _ask_status(robot: Robot, timeout_s: float) -> dict[str, Any]:
    """One status query through `robot` (`Robot.call`); while nobody answers yet (routes
    still forming just after the session opened), asked again until `timeout_s`."""
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    while True:
        left = deadline - time.monotonic()
        try:
            return await robot.call("status", timeout=max(0.2, left))
        except NoReply as exc:
            if time.monotonic() + 0.1 >= deadline:
                raise CommandError(
                    "internal", f"no reply from {robot.robot_id}/cmd/status in "
                    f"{time.monotonic() - t0:.1f} s (runtime not running, or access denied)"
                ) from exc
            await asyncio.sleep(0.1)
        except ProtocolError as exc:
            raise CommandError("internal", str(exc)) from exc


class _Refused(Exception):
    """The runtime answered the status query with an error other than `busy`."""

    def __init__(self, reply: dict[str, Any]) -> None:
        super().__init__(reply)
        self.reply = reply


async def _status(robot: Robot, timeout: float, deadline: float) -> dict[str, Any] | None:
    """The runtime's status (its reply's data); asked again while it answers `busy`,
    until `deadline` (then None). CommandError if nobody answers, `_Refused` for another
    error."""
    while True:
        reply = await _ask_status(robot, timeout)
        err = reply.get("error") or {}
        if reply.get("ok"):
            return dict(reply.get("data") or {})
        if err.get("code") != "busy":
            raise _Refused(reply)
        if time.monotonic() + BUSY_PAUSE_S >= deadline:
            return None
        await asyncio.sleep(BUSY_PAUSE_S)
        timeout = min(timeout, max(0.2, deadline - time.monotonic()))


def _outcome(status: dict[str, Any], state: Any, mission: Any, as_json: bool) -> int:
    out = {"state": state, "mission": mission, "pose": status.get("pose"),
           "safe_stop": status.get("safe_stop"), "estop": status.get("estop")}
    sys.stdout.write(json.dumps(out, indent=2 if as_json else None) + "\n")
    return EXIT_OK if state == MissionOutcome.REACHED else EXIT_FAIL


async def _wait(robot: Robot, timeout: float, reply_timeout: float, as_json: bool,
                mission: int | None) -> int:
    deadline = time.monotonic() + timeout
    # The first query may take the whole reply timeout (routes still forming).
    status = await _status(robot, reply_timeout, deadline)
    if status is None:  # refused as `busy` all along: as good as still active
        raise WaitTimeout(robot.robot_id, mission or 0, timeout)
    m = status.get("mission") or {}
    state, mid = m.get("state"), m.get("id")
    if mission is not None and isinstance(mid, int) and mid > mission:
        return _outcome(status, "superseded", mid, as_json)
    waiting = state == MissionOutcome.ACTIVE or (
        mission is not None and isinstance(mid, int) and mid < mission)
    target = mission if mission is not None else mid
    if not waiting or not isinstance(target, int):
        return _outcome(status, state, mid, as_json)
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise WaitTimeout(robot.robot_id, target, timeout)
        result = await robot.wait(target, timeout=left)
        if result.ending is not Ending.CANCELLED or result.by is None:
            break
        if mission is not None:  # the one asked for was replaced
            state, mid = "superseded", result.by
            break
        target = result.by  # plain wait-idle: until no mission is active any more
    if mission is None or result.ending is not Ending.CANCELLED:
        state, mid = result.ending.value, result.mission
    # The end is known; the pose and latches to print are the runtime's now (none if it
    # keeps answering `busy`).
    last = await _status(robot, reply_timeout, time.monotonic() + reply_timeout)
    return _outcome(last or {}, state, mid, as_json)


async def _run(session: zenoh.Session, rid: str, timeout: float, reply_timeout: float,
               as_json: bool, mission: int | None) -> int:
    what = "mission" if mission is None else f"mission {mission}"
    try:
        async with connect(rid, session=session, reply_timeout=reply_timeout) as robot:
            return await _wait(robot, timeout, reply_timeout, as_json, mission)
    except _Refused as exc:
        print_reply(exc.reply, as_json)
    except WaitTimeout:
        sys.stderr.write(f"virgort cmd: error: wait-idle: {what} still active after "
                         f"{timeout:g} s\n")
    except (CommandError, ClientError) as exc:
        sys.stderr.write(f"virgort cmd: error: {exc}\n")
    return EXIT_USAGE


def wait_idle(session: zenoh.Session, rid: str, timeout: float, reply_timeout: float,
              as_json: bool, mission: int | None = None) -> int:
    """Until the mission is no longer active: 0 reached, 1 not, 2 timeout or error.
    With `mission`, wait for that one: an older one still shown is waited past, a newer
    one means it was superseded (1). Timeout 0: one status check."""
    return asyncio.run(_run(session, rid, timeout, reply_timeout, as_json, mission))
