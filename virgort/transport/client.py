"""The operator's side of remote commands: send one query, collect its reply.

Used by `virgort cmd` and by tests. A query nobody answers (robot absent, or denied by
access control, which Zenoh does silently) comes back as a CommandError, never a hang.
"""

from __future__ import annotations

import json
import time
from typing import Any

import zenoh

from virgort.errors import CommandError
from virgort.transport.keys import ALIVE_RUNTIME, CMD_PREFIX, ROOT, RobotKeys, robot_of
from virgort.transport.replies import parse_reply


def query_raw(session: zenoh.Session, key: str, payload: bytes | None,
              timeout_s: float) -> list[bytes]:
    """Every reply payload to one query (errors from Zenoh included as their payload)."""
    try:
        replies = session.get(key, payload=payload, timeout=timeout_s)
        out: list[bytes] = []
        for reply in replies:
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
            elif reply.err is not None:
                out.append(reply.err.payload.to_bytes())
        return out
    except zenoh.ZError as exc:
        raise CommandError("internal", f"query {key} failed: {exc}") from exc


def _payload(body: Any) -> bytes | None:
    return (json.dumps(body, separators=(",", ":"), allow_nan=True).encode()
            if body is not None else None)


def call_fleet(session: zenoh.Session, chunk: str, verb: str, body: Any = None, *,
               timeout_s: float = 3.0) -> dict[str, dict]:
    """One query to every robot whose id matches `chunk` (`keys.robot_chunk`): each
    replying robot's parsed reply, by robot id (each runtime replies on its own key)."""
    key = f"{ROOT}/{chunk}/{CMD_PREFIX}/{verb}"
    out: dict[str, dict] = {}
    try:
        replies = session.get(key, payload=_payload(body), timeout=timeout_s,
                              target=zenoh.QueryTarget.ALL,
                              consolidation=zenoh.ConsolidationMode.NONE)
        for reply in replies:
            if reply.ok is None:
                continue
            rid = robot_of(str(reply.ok.key_expr))
            if rid is not None and rid not in out:
                out[rid] = parse_reply(reply.ok.payload.to_bytes())
    except zenoh.ZError as exc:
        raise CommandError("internal", f"query {key} failed: {exc}") from exc
    return out


def live_runtimes(session: zenoh.Session, chunk: str, timeout_s: float = 1.0) -> set[str]:
    """The robots matching `chunk` that have a runtime alive (their liveliness tokens)."""
    out: set[str] = set()
    try:
        for reply in session.liveliness().get(f"{ROOT}/{chunk}/{ALIVE_RUNTIME}/**",
                                              timeout=timeout_s):
            if reply.ok is not None and (rid := robot_of(str(reply.ok.key_expr))):
                out.add(rid)
    except zenoh.ZError as exc:
        raise CommandError("internal", f"liveliness query failed: {exc}") from exc
    return out


def call(session: zenoh.Session, robot_id: str, verb: str, body: Any = None, *,
         timeout_s: float = 3.0, raw: bytes | None = None) -> dict:
    """Send `verb` with `body` (JSON-encoded) or `raw` bytes; the parsed reply dict.

    An empty answer that comes back at once means the query reached no one: on a
    session opened moments ago the routes are still forming, so it is asked again
    (after 2 ms, then twice as long each time up to 50 ms: the routes of a fresh session
    usually form within a few ms, and `virgort cmd` should not wait longer) until
    `timeout_s`. An empty answer after the full wait is not retried (it may have been
    delivered). Raises CommandError("internal") if no reply comes (no robot, or access
    denied)."""
    key = RobotKeys(robot_id).cmd(verb)
    payload = raw if raw is not None else _payload(body)
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    pause = 0.002
    while True:
        asked = time.monotonic()
        left = deadline - asked
        replies = query_raw(session, key, payload, max(0.05, left))
        if replies:
            return parse_reply(replies[0])
        now = time.monotonic()
        if now - asked >= 0.5 * left or now + pause >= deadline:
            raise CommandError("internal", f"no reply from {key} after {now - t0:.1f} s "
                               "(runtime not running, or access denied)")
        time.sleep(pause)
        pause = min(0.05, 2 * pause)


def data_or_raise(reply: dict) -> Any:
    """The `data` of an ok reply; a CommandError carrying the remote code otherwise."""
    if reply.get("ok"):
        return reply.get("data")
    err = reply.get("error") or {}
    raise CommandError(str(err.get("code", "internal")), str(err.get("message", "")),
                       field=err.get("field"))
