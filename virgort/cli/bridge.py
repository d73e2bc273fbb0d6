"""`virgort bridge --robot ID --serial PORT`: put a real robot's serial link on Zenoh.

Wires `SerialLink` + `SerialBridge` to a `PlantServer` on a session opened with the
common Zenoh flags. SIGINT, SIGTERM, SIGHUP (every catchable terminating signal, see
`virgort.daemon.STOP_SIGNALS`) send zero wheels, then exit 0.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import sys

from virgort.cli.common import EXIT_OK, EXIT_USAGE, config_from_args, ranged
from virgort.config import VirgoConfig, ZenohConfig, with_overrides
from virgort.daemon import install_stop_signals, serve
from virgort.errors import TransportError
from virgort.runtime.clock import run_real
from virgort.serial.bridge import SerialBridge
from virgort.serial.link import BAUD_MAX, BAUD_MIN, SerialLink
from virgort.transport.plant_server import PlantServer
from virgort.transport.session import add_session_args, open_session, zenoh_config_from_args

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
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


def _state(link: SerialLink, port: str) -> tuple[bool, str]:
    """Ready (for systemd) once the serial port is open; the Zenoh session already is."""
    if link.connected:
        return True, f"serial {port} open"
    why = f": {link.last_error}" if link.last_error else ""
    return False, f"waiting for serial {port}{why}"


async def _serve(cfg: VirgoConfig, robot_id: str, port: str, baud: int,
                 zc: ZenohConfig) -> int:
    stop = asyncio.Event()
    install_stop_signals(stop)  # SIGHUP and the rest too: zero wheels, exit 0
    session = await asyncio.to_thread(open_session, zc)

    def on_state(up: bool) -> None:
        if up:
            _say(f"serial {port} open")
        elif not stop.is_set():
            _say(f"serial {port} closed; reopening every {cfg.serial.reconnect_s:g} s")

    async with contextlib.AsyncExitStack() as stack:  # closed in reverse: link, server, session
        stack.enter_context(session)
        server = stack.enter_context(PlantServer(session, robot_id))
        link = await stack.enter_async_context(
            SerialLink(port, baud, reconnect_s=cfg.serial.reconnect_s, on_state=on_state))
        bridge = SerialBridge(cfg, link, server)
        server.on_wheels(bridge.on_wheels, loop=asyncio.get_running_loop())

        async def run_bridge() -> None:
            try:
                await bridge.run()
            except Exception as exc:
                raise TransportError(f"bridge failed: {exc}") from exc

        _say(f"robot {robot_id} up, serial {port} at {baud} baud")
        # On every way out, a stop or a failure, the robot is sent zero wheels first.
        await serve({"bridge": run_bridge()}, name="bridge", stop=stop,
                    on_stop=bridge.stop_wheels, state=lambda: _state(link, port))
    log.info("bridge stopped; counters %s", link.counters())
    return EXIT_OK


def run(args: argparse.Namespace) -> int:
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
    return run_real(_serve(cfg, robot_id, port, baud, zc))
