"""`virgort bridge --robot ID --serial PORT`: put a real robot's serial link on Zenoh.

Wires `SerialLink` + `SerialBridge` to a `PlantServer` on a session opened with the
common Zenoh flags. SIGINT, SIGTERM, SIGHUP (every catchable terminating signal, see
`virgort.cli.net.STOP_SIGNALS`) send zero wheels, then exit 0.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import sys

from virgort.cli.common import EXIT_OK, EXIT_USAGE, config_from_args, ranged
from virgort.cli.net import STOP_SIGNALS
from virgort.config import with_overrides
from virgort.errors import TransportError
from virgort.serial.link import BAUD_MAX, BAUD_MIN

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    from virgort.transport.session import add_session_args

    p = sub.add_parser("bridge", parents=parents, help="serial robot ↔ Zenoh bridge",
                       description=__doc__)
    p.add_argument("--robot", metavar="ID", help="robot id (default: config robot_id)")
    p.add_argument("--serial", metavar="PORT", help="serial device (default: serial.port)")
    p.add_argument("--baud", type=ranged(int, BAUD_MIN, BAUD_MAX), metavar="BIT/S",
                   help="baud rate (default: serial.baud)")
    add_session_args(p)
    p.set_defaults(func=run)


def _say(msg: str) -> None:
    """Start-up and port state for the operator's console, at any log level."""
    sys.stderr.write(f"virgort bridge: {msg}\n")
    sys.stderr.flush()


async def _serve(cfg, robot_id: str, port: str, baud: int, zc) -> int:
    from virgort.serial.bridge import SerialBridge
    from virgort.serial.link import SerialLink
    from virgort.transport.plant_server import PlantServer
    from virgort.transport.session import open_session

    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in STOP_SIGNALS:  # SIGHUP and the rest too: zero wheels, exit 0
        loop.add_signal_handler(sig, stop.set)
    session = await asyncio.to_thread(open_session, zc)
    with session, PlantServer(session, robot_id) as server:
        def on_state(up: bool) -> None:
            if up:
                _say(f"serial {port} open")
            elif not stop.is_set():
                _say(f"serial {port} closed; reopening every {cfg.serial.reconnect_s:g} s")

        link = SerialLink(port, baud, reconnect_s=cfg.serial.reconnect_s, on_state=on_state)
        bridge = SerialBridge(cfg, link, server)
        server.on_wheels(bridge.on_wheels, loop=loop)
        task = asyncio.create_task(bridge.run(), name="bridge")
        _say(f"robot {robot_id} up, serial {port} at {baud} baud")
        waiter = asyncio.create_task(stop.wait(), name="stop-signal")
        done, _ = await asyncio.wait({task, waiter}, return_when=asyncio.FIRST_COMPLETED)
        await bridge.stop_wheels()
        waiter.cancel()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        if task in done and task.exception() is not None:
            raise TransportError(f"bridge failed: {task.exception()}")
    log.info("bridge stopped; counters %s", link.counters())
    return EXIT_OK


def run(args: argparse.Namespace) -> int:
    from virgort.transport.session import zenoh_config_from_args

    cfg = config_from_args(args)
    port = args.serial or cfg.serial.port
    if not port:
        sys.stderr.write("virgort bridge: error: --serial: no port given, and serial.port "
                         "is empty\n")
        return EXIT_USAGE
    if args.robot is not None:  # validated as run and cmd do: robot_id is a config key
        cfg = with_overrides(cfg, {"robot_id": args.robot})
    baud = args.baud or cfg.serial.baud
    robot_id = cfg.robot_id
    zc = zenoh_config_from_args(cfg.zenoh, args)
    return asyncio.run(_serve(cfg, robot_id, port, baud, zc))
