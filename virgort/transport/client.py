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
from virgort.transport.commands import parse_reply
from virgort.transport.keys import RobotKeys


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


def call(session: zenoh.Session, robot_id: str, verb: str, body: Any = None, *,
         timeout_s: float = 3.0, raw: bytes | None = None) -> dict:
    """Send `verb` with `body` (JSON-encoded) or `raw` bytes; the parsed reply dict.

    Raises CommandError("internal") if no reply comes (no robot, or access denied)."""
    key = RobotKeys(robot_id).cmd(verb)
    payload = raw if raw is not None else (
        json.dumps(body, separators=(",", ":"), allow_nan=True).encode() if body is not None
        else None)
    t0 = time.monotonic()
    replies = query_raw(session, key, payload, timeout_s)
    if not replies:
        waited = time.monotonic() - t0
        raise CommandError("internal", f"no reply from {key} after {waited:.1f} s "
                           "(runtime not running, or access denied)")
    return parse_reply(replies[0])


def data_or_raise(reply: dict) -> Any:
    """The `data` of an ok reply; a CommandError carrying the remote code otherwise."""
    if reply.get("ok"):
        return reply.get("data")
    err = reply.get("error") or {}
    raise CommandError(str(err.get("code", "internal")), str(err.get("message", "")),
                       field=err.get("field"))
