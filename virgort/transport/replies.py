"""The operator's half of the command wire format: which verbs are stops, and reading a
reply. Kept apart from `commands` (the server, with its pydantic request models) so
that `virgort cmd` and `virgort watch` import only this."""

from __future__ import annotations

import json

from virgort.errors import CommandError

# Stops never wait: past the rate limit and the in-flight cap, answered before any
# queued ordinary command. Both are idempotent and cheap, so a flood of them only keeps
# the robot stopped.
PRIORITY_VERBS = frozenset({"estop", "stop"})


def parse_reply(payload: bytes) -> dict:
    """A command reply as a dict with `ok`; raises CommandError if it is not one."""
    try:
        data = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise CommandError("internal", f"reply is not JSON: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("ok"), bool):
        raise CommandError("internal", "reply has no boolean 'ok'")
    return data
