"""`virgort record` and `virgort view`: processes on Zenoh, like `cmd`, that follow the
robots' keys and write every sample to an MCAP file (`record`), stream it live to
Foxglove over WebSocket (`view`), or both (`record --foxglove PORT`). Read-only on the
wire: a viewer's credentials are enough (the runtime's `config` verb, which an operator
may query, only adds the live run-time parameters to the recorded config)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import functools
import sys
from collections.abc import Coroutine, Iterator
from pathlib import Path
from typing import Any

import zenoh
from foxglove import messages as fm

from virgort.cli.common import EXIT_OK, EXIT_USAGE, ranged, refuse_duplicates, robot_cfg
from virgort.config import VirgoConfig, ZenohConfig, with_overrides
from virgort.daemon import install_stop_signals, serve
from virgort.errors import CommandError, UsageError, VirgortError
from virgort.record.wire import WireRecorder
from virgort.record.world import scene_of, world_of
from virgort.record.writer import Recording, wall_ns
from virgort.runtime.clock import run_real
from virgort.sim.scenario import Scenario, load_scenario
from virgort.transport import client
from virgort.transport.session import add_session_args, open_session, zenoh_config_from_args

CONFIG_ASK_EVERY_S = 2.0  # how often the runtime's `config` verb is asked until it answers
CONFIG_TIMEOUT_S = 1.0
SCENE_EVERY_S = 2.0  # a live viewer that connects later still gets the scene this soon
SOURCE_FLAGS = "recorder"  # the recorder's own --config/--set/--scenario
SOURCE_RUNTIME = "recorder+runtime"  # ... with the runtime's live parameters over them


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", action="append", default=None, metavar="ID",
                   help="robot id to follow (repeatable; default: config robot_id)")
    p.add_argument("--duration", type=ranged(float, 0, lo_open=True), default=None,
                   metavar="S", help="stop after this many seconds (default: until signalled)")
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario TOML: its obstacles, walls and plans go into the scene "
                   "(and the world metadata), its config into the recorded config")
    add_session_args(p)


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("record", parents=parents, help="record robots' keys to MCAP",
                       description="Subscribe to each robot's keys over Zenoh and write "
                       "every sample to an MCAP file in Foxglove's schemas "
                       "(docs/recording.md). Ends on --duration or a signal, the file "
                       "closed, with a one-line summary.")
    p.add_argument("-o", "--output", required=True, metavar="FILE.mcap",
                   help="the MCAP file to write (replaced if it exists)")
    p.add_argument("--foxglove", type=ranged(int, 0, 65535), default=None, metavar="PORT",
                   help="also serve the channels live to Foxglove on ws://127.0.0.1:PORT")
    _common(p)
    p.set_defaults(func=cmd_record)
    v = sub.add_parser("view", parents=parents, help="live Foxglove view of robots' keys",
                       description="Subscribe to each robot's keys over Zenoh and serve "
                       "them live to Foxglove (WebSocket on 127.0.0.1), in the channels of "
                       "a recording (docs/recording.md).")
    v.add_argument("--port", type=ranged(int, 0, 65535), default=8765, metavar="PORT",
                   help="WebSocket port on 127.0.0.1 (default 8765; 0: any free one)")
    _common(v)
    v.set_defaults(func=cmd_view)


def _configs(args: argparse.Namespace) -> tuple[list[VirgoConfig], Scenario | None]:
    """Each robot's config as `virgort run` with the same flags would build it."""
    scen = None
    cfgs = []
    for robot in args.robot or [None]:
        cfg = robot_cfg(args, robot)
        if args.scenario:
            scen = load_scenario(args.scenario, cfg)
            cfg = scen.config(cfg)
            if robot:
                cfg = with_overrides(cfg, {"robot_id": robot})
        cfgs.append(cfg)
    refuse_duplicates([c.robot_id for c in cfgs])
    return cfgs, scen


def cmd_record(args: argparse.Namespace) -> int:
    return _main(args, "record", args.output, args.foxglove)


def cmd_view(args: argparse.Namespace) -> int:
    return _main(args, "view", None, args.port)


def _main(args: argparse.Namespace, prog: str, output: str | None, port: int | None) -> int:
    try:
        cfgs, scen = _configs(args)
        zc = zenoh_config_from_args(cfgs[0].zenoh, args)
        world = None if scen is None else world_of(scen, cfgs[0].robot_id)
        try:
            rec = Recording(output, kind="recorder")
        except UsageError as exc:
            raise UsageError(f"-o: {exc}", field="output") from exc
        try:
            return run_real(_record(rec, cfgs, zc, world, args.duration, port, prog))
        finally:
            rec.close()
    except VirgortError as exc:
        sys.stderr.write(f"virgort {prog}: error: {exc}\n")
        return EXIT_USAGE


def _serve_live(rec: Recording, port: int, prog: str) -> None:
    flag = "--port" if prog == "view" else "--foxglove"
    try:
        actual = rec.serve(port)
    except Exception as exc:  # the SDK's own error (port taken, bad address)
        raise UsageError(f"{flag}: cannot serve on 127.0.0.1:{port}: {exc}",
                         field=flag.lstrip("-")) from exc
    sys.stderr.write(f"virgort {prog}: Foxglove live view on ws://127.0.0.1:{actual}\n")


async def _ask_configs(session: zenoh.Session, cfgs: list[VirgoConfig],
                       got: dict[str, dict[str, Any]], stop: asyncio.Event) -> None:
    """Ask each runtime's `config` verb (operator credentials) until it answers; its
    live parameters go over the recorder's own config in `got`."""
    loop = asyncio.get_running_loop()
    waiting = list(cfgs)
    while waiting and not stop.is_set():
        for cfg in list(waiting):
            try:
                reply = await loop.run_in_executor(None, functools.partial(
                    client.call, session, cfg.robot_id, "config", timeout_s=CONFIG_TIMEOUT_S))
                params = client.data_or_raise(reply)
            except CommandError:
                continue  # no runtime yet, or not allowed to ask: the flags' config stands
            nested: dict[str, dict[str, Any]] = {}
            for key, value in (params or {}).items():
                section, name = str(key).split(".", 1)
                nested.setdefault(section, {})[name] = value
            try:
                got[cfg.robot_id] = with_overrides(cfg, nested).model_dump(mode="json")
            except VirgortError:
                continue
            waiting.remove(cfg)
        if waiting:
            await asyncio.sleep(CONFIG_ASK_EVERY_S)
    await stop.wait()  # a part that ends ends the daemon: wait for the others


def add_foxglove_arg(p: argparse.ArgumentParser) -> None:
    """`--foxglove PORT` for a daemon that also serves a live view (`sim`, `run`)."""
    p.add_argument("--foxglove", type=ranged(int, 0, 65535), default=None, metavar="PORT",
                   help="also serve the robots' keys live to Foxglove on "
                   "ws://127.0.0.1:PORT (as `virgort view` does)")


@contextlib.contextmanager
def live_view(session: zenoh.Session, robots: list[str], port: int | None, prog: str,
              stop: asyncio.Event, world: dict[str, Any] | None = None
              ) -> Iterator[dict[str, Coroutine[Any, Any, None]]]:
    """A daemon's `--foxglove PORT`: the parts (for `daemon.serve`) that follow
    `robots`' keys on `session` into a live Foxglove server, until `stop` (so a
    graceful daemon does not wait on them); none when `port` is None. The drain runs on
    the daemon's loop every 50 ms (a runtime's loop too)."""
    if port is None:
        yield {}
        return
    rec = Recording(None)
    wire = WireRecorder(rec, robots)
    try:
        _serve_live(rec, port, prog)
        if world is not None:
            for rid in robots:
                wire.set_scene(rid, scene_of(world, rid, _stamp(wall_ns())))
        wire.subscribe(session)
        yield {"foxglove": wire.run(stop=stop), "foxglove-scene": _scenes(wire, stop)}
    finally:
        wire.close()
        rec.close()


async def _scenes(wire: WireRecorder, stop: asyncio.Event) -> None:
    """The scene at once (its channel is advertised from its first message), then again
    every SCENE_EVERY_S, for a viewer that connected since."""
    while not stop.is_set():
        wire.scene()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(stop.wait(), SCENE_EVERY_S)


async def _record(rec: Recording, cfgs: list[VirgoConfig], zc: ZenohConfig,
                  world: dict[str, Any] | None, duration: float | None, port: int | None,
                  prog: str) -> int:
    stop = asyncio.Event()
    install_stop_signals(stop)  # from the start: a signal while opening still stops
    robots = [c.robot_id for c in cfgs]
    wire = WireRecorder(rec, robots)
    if world is not None:
        rec.world(world)
        t = wall_ns()
        for rid in robots:
            wire.set_scene(rid, scene_of(world, rid, _stamp(t)))
    got: dict[str, dict[str, Any]] = {}
    with open_session(zc) as session:
        wire.subscribe(session)
        try:
            if port is not None:
                _serve_live(rec, port, prog)
            wire.scene()
            where = "" if rec.path is None else f" to {rec.path}"
            sys.stderr.write(f"virgort {prog}: following {', '.join(robots)}{where}\n")
            sys.stderr.flush()
            parts = {"write": wire.run()}
            if rec.path is not None:
                parts["config"] = _ask_configs(session, cfgs, got, stop)
            if port is not None:
                parts["scene"] = _scenes(wire, stop)
            await serve(parts, name=prog, stop=stop, duration_s=duration)
        finally:
            wire.close()
    wire.drain()
    for cfg in cfgs:
        if cfg.robot_id in got:
            rec.config(cfg.robot_id, got[cfg.robot_id], source=SOURCE_RUNTIME)
        else:
            rec.config(cfg.robot_id, cfg.model_dump(mode="json"), source=SOURCE_FLAGS)
    rec.close()
    size = "" if rec.path is None else f"{rec.path} ({_size(rec.path)} bytes): "
    sys.stdout.write(f"virgort {prog}: {size}{wire.summary()}\n")
    sys.stdout.flush()
    return EXIT_OK


def _stamp(log_ns: int) -> fm.Timestamp:
    return fm.Timestamp(log_ns // 1_000_000_000, log_ns % 1_000_000_000)


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0
