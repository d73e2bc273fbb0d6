"""`virgort cmd --robot 'r*' VERB` / `--all`: one query reaches every matching robot's
runtime; each reply is listed under its robot, and a robot whose runtime is alive but
did not answer is named (exit 1). `estop` and `stop` are asked again, robot by robot,
while the answer is `busy`. The queries go through `virgort.client` (its bridge and
`Robot.call`), on the loop of cmd's one `asyncio.run`."""

from __future__ import annotations

import asyncio
import json
import sys
import time
from typing import Any

import zenoh

from virgort.cli.common import EXIT_FAIL, EXIT_OK, EXIT_USAGE
from virgort.client import ClientError, NoReply, ProtocolError, Robot, bridge
from virgort.errors import CommandError, UsageError
from virgort.transport.keys import (
    ALIVE_RUNTIME,
    CMD_PREFIX,
    ROOT,
    RobotKeys,
    robot_chunk,
    robot_of,
)
from virgort.transport.replies import PRIORITY_VERBS, parse_reply

FLEET_VERBS = ("stop", "resume", "estop", "reset", "status")


def is_fleet(robot: str | None, all_robots: bool) -> bool:
    return all_robots or (robot is not None and "*" in robot)


def chunk_of(robot: str | None, all_robots: bool, verb: str) -> str:
    """The key chunk for the robots asked for; UsageError for a bad pattern or verb."""
    if all_robots and robot is not None:
        raise UsageError("give --robot PATTERN or --all, not both", field="all")
    if verb not in FLEET_VERBS:
        raise UsageError(f"{verb!r} goes to one robot; to several only "
                         f"{', '.join(FLEET_VERBS)}", field="verb")
    try:
        return robot_chunk("*" if all_robots else str(robot))
    except ValueError as exc:
        raise UsageError(str(exc), field="robot") from exc


def _busy(reply: dict[str, Any]) -> bool:
    return not reply.get("ok") and (reply.get("error") or {}).get("code") == "busy"


async def _live(session: zenoh.Session, chunk: str, timeout_s: float) -> set[str]:
    """The robots matching `chunk` that have a runtime alive (their liveliness tokens)."""
    try:
        keys = await bridge.alive(session, f"{ROOT}/{chunk}/{ALIVE_RUNTIME}/**", timeout_s)
    except ClientError as exc:
        raise CommandError("internal", str(exc)) from exc
    return {rid for k in keys if (rid := robot_of(k))}


async def _call_fleet(session: zenoh.Session, chunk: str, verb: str,
                      timeout_s: float) -> dict[str, dict[str, Any]]:
    """One query to every robot matching `chunk`: each replying robot's parsed reply,
    by robot id (each runtime replies on its own key)."""
    key = f"{ROOT}/{chunk}/{CMD_PREFIX}/{verb}"
    try:
        got = await bridge.query(session, key, None, timeout_s, every=True)
    except ClientError as exc:
        raise CommandError("internal", str(exc)) from exc
    out: dict[str, dict[str, Any]] = {}
    for k, raw in got:
        rid = robot_of(k)
        if rid is not None and rid not in out:
            out[rid] = parse_reply(raw)
    return out


async def _call_one(session: zenoh.Session, rid: str, verb: str,
                    timeout_s: float) -> dict[str, Any]:
    try:
        return await Robot(session, rid, reply_timeout=timeout_s).call(verb)
    except NoReply as exc:
        raise CommandError("internal", f"no reply from {RobotKeys(rid).cmd(verb)} after "
                           f"{exc.timeout:.1f} s (runtime not running, or access "
                           "denied)") from exc
    except ProtocolError as exc:
        raise CommandError("internal", str(exc)) from exc


async def ask(session: zenoh.Session, chunk: str, verb: str, timeout_s: float
              ) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Every matching robot's reply, and the robots alive that gave none. While routes
    form (just after the session opened) nobody may answer: asked again until the
    timeout; stops answered `busy` are asked again per robot."""
    deadline = time.monotonic() + timeout_s
    replies: dict[str, dict[str, Any]] = {}
    alive: set[str] = set()
    while True:
        left = max(0.2, deadline - time.monotonic())
        alive |= await _live(session, chunk, min(1.0, left))
        for rid, reply in (await _call_fleet(session, chunk, verb, left)).items():
            if rid not in replies or _busy(replies[rid]):
                replies[rid] = reply
        retry = [r for r, rep in replies.items() if verb in PRIORITY_VERBS and _busy(rep)]
        for rid in retry:
            replies[rid] = await _call_one(session, rid, verb, left)
        # asked again after the replies: a fresh session may learn of a token late
        alive |= await _live(session, chunk, min(1.0, left))
        missing = sorted(alive - set(replies))
        if (replies and not missing) or time.monotonic() + 0.1 >= deadline:
            return replies, missing
        await asyncio.sleep(0.1)


def print_fleet(replies: dict[str, dict[str, Any]], missing: list[str],
                as_json: bool) -> None:
    if as_json:
        json.dump({"robots": replies, "no_reply": missing}, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
    for rid in sorted(replies):
        reply = replies[rid]
        if reply.get("ok"):
            data = reply.get("data")
            text = "ok" if data is None else json.dumps(data, separators=(",", ":"))
        else:
            err = reply.get("error") or {}
            text = f"error {err.get('code')}: {err.get('message')}"
        sys.stdout.write(f"{rid}: {text}\n")
    for rid in missing:
        sys.stdout.write(f"{rid}: no reply (its runtime is alive but did not answer)\n")


async def run_fleet(session: zenoh.Session, chunk: str, verb: str, timeout_s: float,
                    as_json: bool) -> int:
    """Ask, print, and the exit status (0: every robot answered ok)."""
    try:
        replies, missing = await ask(session, chunk, verb, timeout_s)
    except CommandError as exc:
        sys.stderr.write(f"virgort cmd: error: {exc}\n")
        return EXIT_USAGE
    if not replies and not missing:
        sys.stderr.write("virgort cmd: error: no robot's runtime answered or is alive "
                         "under that pattern\n")
        return EXIT_USAGE
    print_fleet(replies, missing, as_json)
    return EXIT_OK if not missing and all(r.get("ok") for r in replies.values()) else EXIT_FAIL
