"""`virgort router`: a Zenoh router for clients, on loopback unless told otherwise."""

from __future__ import annotations

import argparse
import asyncio
import sys
from typing import Any

from virgort.cli.common import EXIT_OK, EXIT_USAGE, config_from_args
from virgort.config import ZenohConfig
from virgort.daemon import install_stop_signals, serve
from virgort.errors import VirgortError
from virgort.runtime.clock import run_real
from virgort.transport.session import add_session_args, open_session, zenoh_config_from_args


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("router", parents=parents, help="run a Zenoh router (loopback)",
                       description="A Zenoh router for clients; listens on --listen "
                       "(default: the discovery endpoint, tcp/127.0.0.1:7447).")
    add_session_args(p)
    p.set_defaults(func=cmd_router)


def cmd_router(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    zc = zenoh_config_from_args(cfg.zenoh, args)
    changes: dict[str, Any] = {"mode": "router"}
    if not zc.listen and not zc.config_file:
        changes["listen"] = (zc.discovery_endpoint,)
    zc = zc.model_copy(update=changes)
    return run_real(router_main(zc))


async def router_main(zc: ZenohConfig) -> int:
    """Hold a router session open until a stop signal."""
    stop = asyncio.Event()
    install_stop_signals(stop)  # from the start: a signal while opening still stops
    try:
        session = open_session(zc)
    except VirgortError as exc:
        sys.stderr.write(f"virgort router: error: {exc}\n")
        return EXIT_USAGE
    with session:  # the router is the open session: nothing else to run
        where = ", ".join(zc.listen) if zc.listen else "(from config file)"
        sys.stderr.write(f"virgort router: listening on {where}\n")
        sys.stderr.flush()
        await serve({}, name="router", stop=stop,
                    state=lambda: (True, f"listening on {where}"))
        return EXIT_OK
