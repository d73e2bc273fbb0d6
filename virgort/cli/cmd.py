"""`virgort cmd`: send one remote command to a robot's runtime and print the reply
(`call` sends a raw payload). `wait-idle` goes through `virgort.client` and waits for
the runtime's own events (cli/wait_idle.py); the one-shot verbs and the fleet form use
the synchronous `virgort.transport.client`: importing asyncio alone adds about as much
start-up as the whole of `python -c "import zenoh"` (docs/client.md has the figures)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

import zenoh

from virgort.cli import fleet_cmd
from virgort.cli.common import EXIT_OK, EXIT_USAGE
from virgort.cli.remote import remote_from_args
from virgort.errors import CommandError, UsageError
from virgort.transport import client
from virgort.transport.keys import VERB_RE, VERBS
from virgort.transport.replies import PRIORITY_VERBS
from virgort.transport.session import add_session_args, open_session


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("cmd", parents=parents, help="send a remote command to a runtime",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Send one remote command and print the reply.",
                       epilog="verbs:\n"
                       "  goto X Y                 go to (X, Y) in metres\n"
                       "  waypoints X1 Y1 X2 Y2 …  follow these waypoints\n"
                       "  stop | resume | estop | reset | status\n"
                       "  config [KEY=VALUE …]     show or change run-time parameters\n"
                       "  wait-idle [--timeout S] [--mission ID]\n"
                       "                           wait for the mission (ID: the one a goto\n"
                       "                           replied with) to end (exit 0 reached,\n"
                       "                           1 not or superseded, 2 timeout/error)\n"
                       "  call VERB --payload TEXT send TEXT unchanged, print the raw reply\n"
                       "  call VERB --payload-file FILE|-  the same, read from FILE or stdin")
    p.add_argument("--robot", metavar="ID", help="robot id (default: config robot_id); "
                   "a pattern with '*' (e.g. 'r*') sends stop/resume/estop/reset/status "
                   "to every matching robot in one query and lists each reply")
    p.add_argument("--all", action="store_true", dest="all_robots",
                   help="every robot: the same as --robot '*'")
    p.add_argument("--json", action="store_true", help="print the reply as JSON")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="reply timeout (wait-idle: mission timeout, default 60 s)")
    p.add_argument("--payload", default=None, metavar="TEXT", help="payload for `call`")
    p.add_argument("--payload-file", default=None, metavar="FILE",
                   help="payload for `call`, read from FILE ('-': stdin)")
    p.add_argument("--mission", type=int, default=None, metavar="ID",
                   help="wait-idle: wait for this mission (its id from the goto reply)")
    p.add_argument("verb", nargs="?", help="command verb (see below)")
    p.add_argument("args", nargs="*", help="verb arguments")
    add_session_args(p)
    p.set_defaults(func=cmd_cmd)


def _floats(args: list[str], what: str) -> list[float]:
    try:
        vals = [float(a) for a in args]
    except ValueError as exc:
        raise UsageError(f"{what}: numbers expected, got {args}") from exc
    if not all(math.isfinite(v) for v in vals):
        raise UsageError(f"{what}: finite numbers expected")
    return vals


def _request(verb: str, rest: list[str]) -> tuple[str, Any]:
    """CLI words → (verb, JSON body)."""
    if verb == "goto":
        if len(rest) != 2:
            raise UsageError("usage: goto X Y (metres)")
        x, y = _floats(rest, "goto")
        return verb, {"x_m": x, "y_m": y}
    if verb == "waypoints":
        vals = _floats(rest, "waypoints")
        if not vals or len(vals) % 2:
            raise UsageError("usage: waypoints X1 Y1 [X2 Y2 ...] (metres)")
        return verb, {"points": [{"x_m": vals[i], "y_m": vals[i + 1]}
                                 for i in range(0, len(vals), 2)]}
    if verb == "config":
        if not rest:
            return verb, {}
        changes: dict[str, Any] = {}
        for word in rest:
            if "=" not in word:
                raise UsageError(f"config: KEY=VALUE expected, got {word!r}")
            k, v = word.split("=", 1)
            try:
                changes[k] = json.loads(v)
            except ValueError:
                changes[k] = v
        return verb, {"set": changes}
    if rest:
        raise UsageError(f"{verb} takes no arguments")
    return verb, None


def _call_retrying(session: zenoh.Session, rid: str, verb: str, body: Any, raw: bytes | None,
                   timeout_s: float) -> dict[str, Any]:
    """One command; while nobody answers yet (routes still forming just after the session
    opened), ask again until `timeout_s`. An empty answer means it was not delivered.
    `estop` and `stop` are also asked again while the answer is `busy` (an older runtime
    rate-limits them with everything else): a stop must get through."""
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    while True:
        left = deadline - time.monotonic()
        try:
            reply = client.call(session, rid, verb, body, raw=raw, timeout_s=max(0.2, left))
        except CommandError as exc:
            if time.monotonic() + 0.1 >= deadline:
                if exc.code != "internal":
                    raise
                raise CommandError(
                    "internal", f"no reply from {rid}/cmd/{verb} in "
                    f"{time.monotonic() - t0:.1f} s (runtime not running, or access denied)"
                ) from exc
            time.sleep(0.1)
            continue
        busy = not reply.get("ok") and (reply.get("error") or {}).get("code") == "busy"
        if not (busy and verb in PRIORITY_VERBS) or time.monotonic() + 0.02 >= deadline:
            return reply
        time.sleep(0.02)


def print_reply(reply: dict[str, Any], as_json: bool) -> None:
    if as_json:
        json.dump(reply, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif reply.get("ok"):
        data = reply.get("data")
        sys.stdout.write(("ok" if data is None else json.dumps(data, indent=2)) + "\n")
    else:
        err = reply.get("error") or {}
        field = f" [{err.get('field')}]" if err.get("field") else ""
        sys.stdout.write(f"error {err.get('code')}{field}: {err.get('message')}\n")


CMD_USAGE = ("usage: virgort cmd [--robot ID] VERB [ARGS]; VERB is one of goto X Y, "
             "waypoints X1 Y1 …, stop, resume, estop, reset, status, config [KEY=VALUE …], "
             "wait-idle, call VERB --payload TEXT (virgort cmd --help for more)")
CLI_VERBS = (*VERBS, "wait-idle", "call")


def _check_cmd_args(args: argparse.Namespace) -> None:
    """Refuse what `virgort cmd` would otherwise ignore or misread (one-line errors)."""
    if not args.verb:
        raise UsageError(CMD_USAGE, field="verb")
    if args.verb not in CLI_VERBS:
        raise UsageError(f"unknown verb {args.verb!r}; known: "
                         f"{', '.join(CLI_VERBS)}", field="verb")
    t = args.timeout
    if t is not None and not (math.isfinite(t) and t >= 0):
        raise UsageError(f"--timeout: a finite number ≥ 0 expected, got {t}",
                         field="timeout")
    if args.verb != "call" and (args.payload is not None or args.payload_file is not None):
        raise UsageError("--payload/--payload-file are only for `call`",
                         field="payload")
    if args.verb != "wait-idle" and args.mission is not None:
        raise UsageError("--mission is only for `wait-idle`",
                         field="mission")
    if args.verb == "wait-idle" and args.args:
        raise UsageError(f"wait-idle takes no arguments, got {args.args}")
    if args.mission is not None and args.mission < 0:
        raise UsageError("--mission: an id ≥ 0 expected", field="mission")


def _call_payload(args: argparse.Namespace) -> tuple[str, bytes]:
    """`call VERB` and its raw payload bytes (argv bytes kept as they came)."""
    if len(args.args) != 1:
        raise UsageError("usage: call VERB --payload TEXT")
    verb = args.args[0]
    if not VERB_RE.match(verb):
        raise UsageError(f"call: invalid verb {verb!r} (lower-case "
                         "letters, digits, '_' and '-', up to 32)", field="verb")
    if args.payload is not None and args.payload_file is not None:
        raise UsageError("give --payload or --payload-file, not both",
                         field="payload")
    if args.payload_file is not None:
        try:
            if args.payload_file == "-":
                return verb, sys.stdin.buffer.read()
            with open(args.payload_file, "rb") as f:
                return verb, f.read()
        except OSError as exc:
            raise UsageError(f"--payload-file {args.payload_file}: "
                             f"{exc.strerror or exc}", field="payload_file") from exc
    try:
        return verb, (args.payload or "").encode("utf-8")
    except UnicodeEncodeError as exc:  # argv bytes that are not UTF-8 (surrogate escapes)
        raise UsageError("--payload: not UTF-8 text (send raw bytes with "
                         "--payload-file FILE or -)", field="payload") from exc


def cmd_cmd(args: argparse.Namespace) -> int:
    fleet = fleet_cmd.is_fleet(args.robot, args.all_robots)
    try:
        _check_cmd_args(args)
        chunk = fleet_cmd.chunk_of(args.robot, args.all_robots, args.verb) if fleet else ""
        remote = remote_from_args(args, None if fleet else args.robot)
    except UsageError as exc:
        sys.stderr.write(f"virgort cmd: error: {exc}\n")
        return EXIT_USAGE
    zc = remote.zenoh
    rid = remote.robot_id
    timeout_s = remote.reply_timeout_s if args.timeout is None else args.timeout
    if fleet:
        with open_session(zc) as session:
            return fleet_cmd.run_fleet(session, chunk, args.verb, timeout_s, args.json)
    try:
        if args.verb == "call":
            call_verb, raw = _call_payload(args)
            with open_session(zc) as session:
                reply = _call_retrying(session, rid, call_verb, None, raw, timeout_s)
            sys.stdout.write(json.dumps(reply, separators=(",", ":")) + "\n")
            return EXIT_OK if reply.get("ok") else EXIT_USAGE
        if args.verb == "wait-idle":
            with open_session(zc) as session:
                return _wait_idle(session, rid, 60.0 if args.timeout is None else args.timeout,
                                  remote.reply_timeout_s, args.json, args.mission)
        verb, body = _request(args.verb, args.args)
        with open_session(zc) as session:
            reply = _call_retrying(session, rid, verb, body, None, timeout_s)
    except (UsageError, CommandError) as exc:
        sys.stderr.write(f"virgort cmd: error: {exc}\n")
        return EXIT_USAGE
    print_reply(reply, args.json)
    return EXIT_OK if reply.get("ok") else EXIT_USAGE


def _wait_idle(session: zenoh.Session, rid: str, timeout: float, reply_timeout: float,
               as_json: bool, mission: int | None = None) -> int:
    """`wait_idle.wait_idle` (kept under the name tests and older scripts use)."""
    from virgort.cli import wait_idle  # (it imports this module; and asyncio, see there)

    return wait_idle.wait_idle(session, rid, timeout, reply_timeout, as_json, mission)
