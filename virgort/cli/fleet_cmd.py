"""`virgort cmd --robot 'r*' VERB` / `--all`: one query reaches every matching robot's
runtime; each reply is listed under its robot, and a robot whose runtime is alive but
did not answer is named (exit 1). `estop` and `stop` are asked again, robot by robot,
while the answer is `busy`."""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import zenoh

from virgort.cli.common import EXIT_FAIL, EXIT_OK, EXIT_USAGE
from virgort.errors import CommandError, UsageError
from virgort.transport import client
from virgort.transport.keys import robot_chunk
from virgort.transport.replies import PRIORITY_VERBS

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


def ask(session: zenoh.Session, chunk: str, verb: str, timeout_s: float
        ) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Every matching robot's reply, and the robots alive that gave none. While routes
    form (just after the session opened) nobody may answer: asked again until the
    timeout; stops answered `busy` are asked again per robot."""
    deadline = time.monotonic() + timeout_s
    replies: dict[str, dict[str, Any]] = {}
    alive: set[str] = set()
    while True:
        left = max(0.2, deadline - time.monotonic())
        alive |= client.live_runtimes(session, chunk, timeout_s=min(1.0, left))
        for rid, reply in client.call_fleet(session, chunk, verb, timeout_s=left).items():
            if rid not in replies or _busy(replies[rid]):
                replies[rid] = reply
        retry = [r for r, rep in replies.items() if verb in PRIORITY_VERBS and _busy(rep)]
        for rid in retry:
            with_retry = client.call(session, rid, verb, timeout_s=left)
            replies[rid] = with_retry
        # asked again after the replies: a fresh session may learn of a token late
        alive |= client.live_runtimes(session, chunk, timeout_s=min(1.0, left))
        missing = sorted(alive - set(replies))
        if (replies and not missing) or time.monotonic() + 0.1 >= deadline:
            return replies, missing
        time.sleep(0.1)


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


def run_fleet(session: zenoh.Session, chunk: str, verb: str, timeout_s: float,
              as_json: bool) -> int:
    try:
        replies, missing = ask(session, chunk, verb, timeout_s)
    except CommandError as exc:
        sys.stderr.write(f"virgort cmd: error: {exc}\n")
        return EXIT_USAGE
    if not replies and not missing:
        sys.stderr.write("virgort cmd: error: no robot's runtime answered or is alive "
                         "under that pattern\n")
        return EXIT_USAGE
    print_fleet(replies, missing, as_json)
    return EXIT_OK if not missing and all(r.get("ok") for r in replies.values()) else EXIT_FAIL
