"""`virgort run`: the runtime daemon. Each robot's four control tasks run against its
plant over Zenoh and answer remote commands under `virgo/<robot>/cmd/*`; several
`--robot`s share one event loop and one Zenoh session."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import sys
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

import zenoh

from virgort.cli.common import (
    EXIT_OK,
    EXIT_USAGE,
    check_output_file,
    refuse_duplicates,
    robot_cfg,
)
from virgort.cli.record import add_foxglove_arg, live_view
from virgort.config import VirgoConfig, ZenohConfig, with_overrides
from virgort.daemon import install_stop_signals, serve
from virgort.errors import UsageError
from virgort.runtime.clock import MonotonicClock, run_real
from virgort.runtime.plant import Plant
from virgort.runtime.runtime import Runtime
from virgort.sim.scenario import load_scenario
from virgort.transport.commands import CommandServer
from virgort.transport.keys import RobotKeys
from virgort.transport.publisher import RuntimePublisher
from virgort.transport.session import add_session_args, open_session, zenoh_config_from_args
from virgort.transport.zenoh_plant import ZenohPlant

if TYPE_CHECKING:
    from virgort.record.writer import Recording

log = logging.getLogger("virgort.net")

STARTUP_QUERY_S = 1.0  # how long `virgort run` asks who else runs its robot
STARTUP_QUERIES = 3  # asked this many times within it (peers connect one by one)
CONNECT_WAIT_S = 3.0  # at most this long for a first peer or router before asking


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("run", parents=parents, help="the runtime daemon for one robot",
                       description="Run the four control tasks against the robot's plant "
                       "over Zenoh and answer remote commands under virgo/<robot>/cmd/*. "
                       "Repeat --robot to run several robots' runtimes in one process "
                       "(one event loop, one Zenoh session: far less CPU per robot).")
    p.add_argument("--robot", metavar="ID", action="append",
                   help="robot id (default: config robot_id); repeatable")
    p.add_argument("--scenario", metavar="FILE",
                   help="apply this scenario's config (speeds, [set]) to the runtime")
    p.add_argument("--record", metavar="FILE.mcap",
                   help="record the runtime's own view of every robot to this MCAP file "
                   "(wall time as log time; docs/recording.md)")
    add_foxglove_arg(p)
    add_session_args(p)
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    robots = args.robot or [None]
    cfgs = []
    for robot in robots:
        cfg = robot_cfg(args, robot)
        if args.scenario:
            cfg = load_scenario(args.scenario, cfg).config(cfg)
            if robot:  # --robot on the command line wins over the scenario's [set]
                cfg = with_overrides(cfg, {"robot_id": robot})
        cfgs.append(cfg)
    refuse_duplicates([c.robot_id for c in cfgs])
    if args.record:
        check_output_file(args.record, "--record")
    zc = zenoh_config_from_args(cfgs[0].zenoh, args)
    return run_real(run_main(cfgs, zc, args.record, foxglove=args.foxglove))


async def serve_robot(session: zenoh.Session, cfg: VirgoConfig, stop: asyncio.Event,
                      runtimes: list[Runtime], rec: Recording | None = None) -> None:
    """One robot's runtime with its plant link, status publisher and command server,
    until the runtime's `run()` returns (after `shutdown()`: the wheels are at zero);
    with `rec`, its own view recorded there too."""
    rid = cfg.robot_id
    loop = asyncio.get_running_loop()
    pub: RuntimePublisher | None = None

    def on_link(alive: bool) -> None:
        if pub is not None:
            pub.publish_event({"type": "plant_link", "alive": alive,
                               "reason": None if alive else "plant liveliness lost"})
        if alive:
            log.info("plant %s: alive", rid)
        else:
            log.warning("plant %s: GONE (liveliness lost)", rid)

    async with contextlib.AsyncExitStack() as stack:  # closed in reverse: server, pub, plant
        plant: Plant = await stack.enter_async_context(
            ZenohPlant(session, rid, on_link_change=on_link,
                       max_unacked_s=cfg.safety.link_max_age_s,
                       neighbours=cfg.right_of_way.enabled))
        tap = None
        if rec is not None:
            from virgort.record.tap import RuntimeTap
            from virgort.record.writer import wall_ns

            tap = RuntimeTap(rec, rid, wall_ns)
            plant = tap.plant(plant)
        clock = MonotonicClock()
        runtime = Runtime(cfg, plant, clock)
        if tap is not None:
            tap.attach(runtime)
        runtimes.append(runtime)
        if stop.is_set():  # stopped while this robot was being set up
            runtime.shutdown()
        pub = await stack.enter_async_context(RuntimePublisher(session, rid, runtime, clock))
        runtime.add_event_listener(pub.publish_event)
        await stack.enter_async_context(
            CommandServer(session, rid, runtime, cfg.commands, loop))
        sys.stderr.write(f"virgort run: robot {rid} up\n")
        sys.stderr.flush()
        async with pub.publishing(cfg.commands.status_hz), asyncio.TaskGroup() as tg:
            sampling = None if tap is None else tg.create_task(tap.sampling(),
                                                               name=f"record:{rid}")
            await runtime.run()
            if sampling is not None:
                sampling.cancel()  # (its last status record is written as it ends)


def live_runtimes(session: zenoh.Session, robot_id: str, timeout_s: float) -> list[str]:
    """Keys of the runtime liveliness tokens alive for `robot_id` now.

    A query sent before the session has any peer or router reaches nobody and finds
    nothing (seen on a loaded machine: 3 of 4 duplicates started). So first wait, up to
    CONNECT_WAIT_S, for a first connection, then ask a few times over `timeout_s`: a peer
    learnt by gossip may connect a moment after the first one."""
    deadline = time.monotonic() + CONNECT_WAIT_S
    while not (list(session.info.peers_zid()) or list(session.info.routers_zid())):
        if time.monotonic() >= deadline:
            return []  # alone: nobody to ask (a later one is caught as a conflict)
        time.sleep(0.02)
    found: set[str] = set()
    end = time.monotonic() + timeout_s
    for _ in range(STARTUP_QUERIES):
        try:
            for reply in session.liveliness().get(RobotKeys(robot_id).alive_runtime,
                                                  timeout=max(0.1, end - time.monotonic())):
                if reply.ok is not None:
                    found.add(str(reply.ok.key_expr))
        except Exception as exc:  # zenoh.ZError; the conflict check in the loop still holds
            log.warning("run: liveliness query for %s failed: %s", robot_id, exc)
        if found or time.monotonic() >= end:
            break
        time.sleep(timeout_s / (2 * STARTUP_QUERIES))
    return sorted(found)


async def run_main(cfgs: list[VirgoConfig], zc: ZenohConfig, record: str | None = None, *,
                   foxglove: int | None = None) -> int:
    loop = asyncio.get_running_loop()
    with open_session(zc) as session:
        # One runtime per robot: refuse to start beside a live one. (Two starting at
        # the same instant both pass this; each then sees the other's token and holds
        # the robot in a `conflict:runtime` safe stop until one is gone.)
        for cfg in cfgs:
            live = await loop.run_in_executor(None, live_runtimes, session, cfg.robot_id,
                                              STARTUP_QUERY_S)
            if live:
                sys.stderr.write(f"virgort run: error: robot {cfg.robot_id} already has a "
                                 f"runtime ({', '.join(live)}); stop it first\n")
                return EXIT_USAGE
        runtimes: list[Runtime] = []
        stop = asyncio.Event()
        install_stop_signals(stop)

        def shutdown() -> None:
            log.warning("run: stopping: the wheels brake to zero, then exit")
            for rt in runtimes:
                rt.shutdown()

        # Graceful: a stop shuts every runtime down, and each brakes to a standstill
        # before its part ends. A part that fails cancels the others; a cancelled
        # runtime still brakes before its `run()` ends.
        with contextlib.ExitStack() as files:
            rec = None if record is None else files.enter_context(
                _recording(record, cfgs[0].robot_id))
            parts = {f"robot:{cfg.robot_id}": serve_robot(session, cfg, stop, runtimes, rec)
                     for cfg in cfgs}
            # A live view (--foxglove) follows the keys until the stop: graceful waits
            # for every part, so its parts end themselves then, as the runtimes brake.
            view = files.enter_context(
                live_view(session, [c.robot_id for c in cfgs], foxglove, "run", stop))
            await serve({**parts, **view}, name="run", stop=stop, on_stop=shutdown,
                        graceful=True, state=lambda: run_state(cfgs, runtimes),
                        alive=LoopsAlive(runtimes))
        return EXIT_OK


@contextlib.contextmanager
def _recording(path: str, robot: str) -> Iterator[Recording]:
    """The `--record` file, with the process's log lines on `robot`'s log channel."""
    from virgort.record.tap import LogTap
    from virgort.record.writer import Recording, wall_ns

    try:
        rec = Recording(path, kind="runtime")
    except UsageError as exc:
        raise UsageError(f"--record {path}: {exc}", field="record") from exc
    logs = LogTap(rec, robot, wall_ns).install()
    try:
        yield rec
    finally:
        logs.remove()
        try:
            rec.close()
        except Exception as exc:  # the wheels are at zero already: say it, exit as we would
            log.warning("--record %s: the file could not be finished: %s", path, exc)


def run_state(cfgs: list[VirgoConfig], runtimes: list[Runtime]) -> tuple[bool, str]:
    """Ready (for systemd) once every robot's runtime runs with its plant link up; the
    status line says, per robot, what it waits for or why it is held."""
    by_id = {rt.cfg.robot_id: rt for rt in runtimes}
    ready, words = True, []
    for cfg in cfgs:
        rt = by_id.get(cfg.robot_id)
        if rt is None or not rt.running:
            ready, say = False, "starting"
        elif not rt.plant.link_ok():
            ready, say = False, "waiting for its plant (no plant link)"
        else:
            say = f"held: {rt.safe_stop}" if rt.safe_stop else "plant link up"
        words.append(f"{cfg.robot_id} {say}")
    return ready, "; ".join(words)


class LoopsAlive:
    """True when every runtime's periodic loops (commander, controller, drivetrain) have
    each ticked since the last call: a task stuck in an await stops the systemd
    watchdog pings as a frozen event loop does. (Sensing is paced by the plant's data,
    which a missing plant stops; that is a held robot, not a hung daemon.)"""

    LOOPS = ("commander", "controller", "drivetrain")

    def __init__(self, runtimes: list[Runtime]) -> None:
        self._runtimes = runtimes
        self._seen: dict[tuple[int, str], int] = {}

    def __call__(self) -> bool:
        alive = bool(self._runtimes)
        for rt in self._runtimes:
            for loop in self.LOOPS:
                cycles = rt.stats[loop].cycles
                key = (id(rt), loop)
                alive = alive and rt.running and cycles > self._seen.get(key, -1)
                self._seen[key] = cycles
        return alive
