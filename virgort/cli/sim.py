"""`virgort sim`: a simulated world in real time, each robot's plant keys served over
Zenoh (sensor/mag, state/pose, plant/status in; drive/wheels out)."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import sys
from typing import Any

from virgort.cli.common import EXIT_OK, config_from_args, ranged, refuse_duplicates
from virgort.cli.record import add_foxglove_arg, live_view
from virgort.config import VirgoConfig, ZenohConfig, with_overrides
from virgort.daemon import install_stop_signals, serve
from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand
from virgort.record.world import world_of
from virgort.runtime.clock import MonotonicClock, run_real
from virgort.sim.plant import run_world
from virgort.sim.scenario import load_scenario
from virgort.sim.world import SimWorld
from virgort.transport.codec import jsonable
from virgort.transport.plant_server import PlantServer
from virgort.transport.session import add_session_args, open_session, zenoh_config_from_args

log = logging.getLogger("virgort.net")


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("sim", parents=parents, help="simulated plant(s) served over Zenoh",
                       description="Run a simulated world in real time and serve each robot's "
                       "plant keys (sensor/mag, state/pose, plant/status, drive/wheels).")
    p.add_argument("--robot", action="append", default=None, metavar="ID",
                   help="robot id to simulate (repeatable; default: config robot_id)")
    p.add_argument("--scenario", metavar="FILE", help="scenario TOML (robots and obstacles)")
    p.add_argument("--duration", type=ranged(float, 0, lo_open=True), default=None, metavar="S",
                   help="stop after this many seconds (default: run until signalled)")
    add_foxglove_arg(p)
    add_session_args(p)
    p.set_defaults(func=cmd_sim)


def build_world(cfg: VirgoConfig, robots: list[str] | None,
                scenario: str | None) -> tuple[VirgoConfig, SimWorld]:
    """The config in force (a scenario may change it) and the world to simulate."""
    if scenario:
        if robots:  # a single-robot scenario's robot takes the first --robot id
            cfg = with_overrides(cfg, {"robot_id": robots[0]})
        sc = load_scenario(scenario, cfg)
        cfg = sc.config(cfg)
        if robots:  # ... even over the scenario's own [set] robot_id
            cfg = with_overrides(cfg, {"robot_id": robots[0]})
        refuse_duplicates(list(robots or []))
        world = sc.build_world(cfg, keep_trace=False)  # runs for days: no trace
        extra = [r for r in robots or [] if r not in world.robots]
        for i, rid in enumerate(extra):
            world.add_robot(rid, 0.0, -0.15 * (i + 1), 0.0)
        return cfg, world
    refuse_duplicates(list(robots or []))
    world = SimWorld(cfg, keep_trace=False)
    for i, rid in enumerate(robots or [cfg.robot_id]):
        # Side by side, 15 cm apart: far enough not to touch, near enough to sense.
        world.add_robot(rid, 0.0, 0.15 * i, 0.0)
    return cfg, world


def cmd_sim(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    cfg, world = build_world(cfg, args.robot, args.scenario)
    zc = zenoh_config_from_args(cfg.zenoh, args)
    robots = [rid for rid, r in world.robots.items() if not r.parked]
    view = None if not args.scenario else world_of(load_scenario(args.scenario, cfg),
                                                    cfg.robot_id)
    return run_real(sim_main(zc, world, robots, args.duration, foxglove=args.foxglove,
                             view_world=view))


def _wire(world: SimWorld, rid: str, server: PlantServer, clock: MonotonicClock,
          loop: asyncio.AbstractEventLoop) -> None:
    """Robot `rid`'s samples out through `server`, its wheel commands into `world`."""
    def on_mag(_rid: str, m: MagSample) -> None:
        server.publish_mag(m)

    def on_pose(_rid: str, p: Pose) -> None:
        server.publish_pose(p)

    def on_status(_rid: str, st: PlantStatus) -> None:
        server.publish_status(st)

    def on_wheels(cmd: WheelCommand) -> None:
        world.command(rid, cmd.left, cmd.right, now=clock.now())

    world.subscribe(rid, on_mag=on_mag, on_pose=on_pose, on_status=on_status)
    server.on_wheels(on_wheels, loop=loop)


async def sim_main(zc: ZenohConfig, world: SimWorld, robots: list[str],
                   duration: float | None, *, foxglove: int | None = None,
                   view_world: dict[str, Any] | None = None) -> int:
    """Serve `robots` of `world` until a stop signal or `duration` seconds (and, with
    `foxglove`, a live Foxglove view of their keys on that port)."""
    clock = MonotonicClock()
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    install_stop_signals(stop)  # from the start: a signal while opening still stops
    with contextlib.ExitStack() as stack:
        session = stack.enter_context(open_session(zc))
        for rid in robots:
            server = stack.enter_context(PlantServer(session, rid))
            _wire(world, rid, server, clock, loop)
        log.info("sim: serving %s", ", ".join(robots))
        sys.stderr.write(f"virgort sim: serving {', '.join(robots)}\n")
        sys.stderr.flush()
        serving = f"serving {', '.join(robots)}"
        view = stack.enter_context(live_view(session, robots, foxglove, "sim", stop,
                                               view_world))
        await serve({"world": run_world(world, clock), **view}, name="sim", stop=stop,
                    duration_s=duration, state=lambda: (True, serving))
        summary = jsonable(world.summary())
        sys.stderr.write("virgort sim: " + json.dumps(summary, default=str) + "\n")
        return EXIT_OK
