"""`virgort watch`: print a robot's runtime status, events and pose as they are published.

Read-only: it only subscribes (no query, no put), so a `viewer` identity under the
shipped access control (config/zenoh/router.json5) may use it while its commands are
denied. Zenoh's callbacks only decode and hand each line to a bounded queue (drops
counted); the main thread prints, so lines never interleave.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import zenoh

from virgort.cli.common import EXIT_OK, EXIT_USAGE, ranged
from virgort.cli.fleet_cmd import is_fleet
from virgort.cli.remote import remote_from_args
from virgort.errors import TransportError, UsageError
from virgort.transport import codec
from virgort.transport.keys import (
    ROOT,
    RUNTIME_EVENTS,
    RUNTIME_STATUS,
    STATE_POSE,
    robot_chunk,
    robot_of,
)
from virgort.transport.session import add_session_args, open_session

STREAMS = {"status": RUNTIME_STATUS, "events": RUNTIME_EVENTS, "pose": STATE_POSE}
HUMAN_POSE_HZ = 2.0  # a terminal cannot follow the plant's 100 poses a second
QUEUE_SIZE = 1000


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "watch", parents=parents, help="print a robot's status, events and pose (read-only)",
        description="Print the runtime's status, its events and the pose as they are "
        "published, a line each (--json: one JSON object a line). Only subscribes, so a "
        "viewer may use it. Stops at --count lines, after --duration, or on Ctrl-C (exit 0).")
    p.add_argument("--robot", metavar="ID", help="robot id (default: config robot_id); a "
                   "pattern with '*' (e.g. 'r*') watches every matching robot")
    p.add_argument("--all", action="store_true", dest="all_robots",
                   help="every robot: the same as --robot '*'")
    p.add_argument("--only", default=",".join(STREAMS), metavar="LIST",
                   help=f"comma-separated streams to print, of {', '.join(STREAMS)} "
                   "(default: all)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object a line: {robot, stream, data} (data as on the wire)")
    p.add_argument("--pose-hz", type=ranged(float, 0), default=None, metavar="HZ",
                   help=f"print at most HZ poses a second per robot, 0: every one (default "
                   f"{HUMAN_POSE_HZ:g}, with --json every one)")
    p.add_argument("--count", type=ranged(int, 1), default=None, metavar="N",
                   help="stop after N lines")
    p.add_argument("--duration", type=ranged(float, 0, lo_open=True), default=None,
                   metavar="S", help="stop after S seconds")
    add_session_args(p)
    p.set_defaults(func=cmd_watch)


def _streams(text: str) -> list[str]:
    names = [w.strip() for w in text.split(",") if w.strip()]
    bad = [w for w in names if w not in STREAMS]
    if bad or not names:
        raise UsageError(f"--only: unknown stream {', '.join(bad) or repr(text)}; "
                         f"choose from {', '.join(STREAMS)}", field="only")
    return list(dict.fromkeys(names))


def _decode(stream: str, payload: bytes) -> dict[str, Any]:
    if stream == "pose":
        return asdict(codec.decode_pose(payload))
    if stream == "events":
        return codec.decode_event(payload)
    return codec.decode_record(payload)


def _num(x: Any, fmt: str) -> str:
    return format(x, fmt) if isinstance(x, (int, float)) and math.isfinite(x) else "?"


def _yes(flag: Any) -> str:
    return {True: "yes", False: "no"}.get(flag, "?") if isinstance(flag, bool) else "?"


def human(robot: str, stream: str, d: dict[str, Any]) -> str:
    """One line for a person (cm and degrees only here, each with its unit)."""
    if stream == "pose":
        return (f"{robot} pose: x {_num(d['x'], '.3f')} m, y {_num(d['y'], '.3f')} m, "
                f"yaw {_num(math.degrees(d['yaw']), '.1f')}°, v {_num(d['v'], '.3f')} m/s")
    if stream == "events":
        rest = {k: v for k, v in d.items() if k not in ("t", "seq", "kind")}
        return f"{robot} event {d['kind']}: {json.dumps(rest, separators=(',', ':'))}"
    m, p = (v if isinstance(v := d.get(k), dict) else {} for k in ("mission", "pose"))
    return (f"{robot} status: mode {d.get('mode')}, mission {m.get('id')} {m.get('state')}, "
            f"at ({_num(p.get('x_m'), '.3f')}, {_num(p.get('y_m'), '.3f')}) m, "
            f"yaw {_num(p.get('yaw_deg'), '.1f')}°, estop {_yes(d.get('estop'))}, "
            f"safe_stop {d.get('safe_stop') or '-'}")


class _Feed:
    """Zenoh callbacks → one bounded queue of (robot, stream, data); counts what it
    drops (queue full) and what it cannot decode."""

    def __init__(self) -> None:
        self.lines: queue.Queue[tuple[str, str, dict[str, Any]]] = queue.Queue(QUEUE_SIZE)
        self.dropped = 0
        self.undecodable = 0

    def handler(self, stream: str) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            robot = robot_of(str(sample.key_expr)) or "?"
            try:
                data = _decode(stream, sample.payload.to_bytes())
            except TransportError:
                self.undecodable += 1
                return
            try:
                self.lines.put_nowait((robot, stream, data))
            except queue.Full:
                self.dropped += 1
        return on_sample


def cmd_watch(args: argparse.Namespace) -> int:
    try:
        streams = _streams(args.only)
        if is_fleet(args.robot, args.all_robots):
            if args.all_robots and args.robot is not None:
                raise UsageError("give --robot PATTERN or --all, not both", field="all")
            try:
                chunk = robot_chunk("*" if args.all_robots else str(args.robot))
            except ValueError as exc:
                raise UsageError(f"--robot: {exc}", field="robot") from exc
            remote = remote_from_args(args, None)
        else:
            remote = remote_from_args(args, args.robot)
            chunk = remote.robot_id
    except UsageError as exc:
        sys.stderr.write(f"virgort watch: error: {exc}\n")
        return EXIT_USAGE
    pose_hz = args.pose_hz if args.pose_hz is not None else (0.0 if args.json else HUMAN_POSE_HZ)
    stop = threading.Event()
    # Ctrl-C and SIGTERM end a watch normally. Set here, not left to Python's default,
    # so that SIGINT works in a child of a shell's background job too (inherited ignored).
    old = {sig: signal.signal(sig, lambda *_: stop.set())
           for sig in (signal.SIGINT, signal.SIGTERM)}
    feed = _Feed()
    try:
        with open_session(remote.zenoh) as session:
            for s in streams:
                session.declare_subscriber(f"{ROOT}/{chunk}/{STREAMS[s]}", feed.handler(s))
            _print_until(feed, stop, args, pose_hz)
    except KeyboardInterrupt:
        pass  # a Ctrl-C before the handlers were set
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if feed.dropped or feed.undecodable:
        sys.stderr.write(f"virgort watch: {feed.dropped} samples dropped (output too slow), "
                         f"{feed.undecodable} undecodable\n")
    return EXIT_OK


def _print_until(feed: _Feed, stop: threading.Event, args: argparse.Namespace,
                 pose_hz: float) -> None:
    """Print lines until --count, --duration or `stop`; poses thinned to `pose_hz`."""
    deadline = math.inf if args.duration is None else time.monotonic() + args.duration
    last_pose: dict[str, float] = {}
    printed = 0
    while not stop.is_set() and (args.count is None or printed < args.count):
        left = deadline - time.monotonic()
        if left <= 0:
            return
        try:
            robot, stream, data = feed.lines.get(timeout=min(0.1, left))
        except queue.Empty:
            continue
        if stream == "pose" and pose_hz > 0:
            now = time.monotonic()
            if now - last_pose.get(robot, -math.inf) < 1.0 / pose_hz:
                continue
            last_pose[robot] = now
        if args.json:
            line = json.dumps({"robot": robot, "stream": stream, "data": data},
                              separators=(",", ":"))
        else:
            line = human(robot, stream, data)
        sys.stdout.write(line + "\n")
        sys.stdout.flush()
        printed += 1
