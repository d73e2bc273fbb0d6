"""`virgort` — one command, subcommands sharing config and logging options.

Each subcommand lives in its own module under `virgort.cli` with a `register(sub,
parents)` function that adds its parser and sets `func(args) -> int`. Only the chosen
subcommand's module is imported (`virgort cmd` must not wait for the simulator's
imports); the top-level help, or a word that is no subcommand, imports them all.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from virgort import __version__
from virgort.cli.common import EXIT_USAGE, ArgumentParser, common_parser, setup_logging
from virgort.errors import VirgortError

# The module that registers each subcommand (some register several), in help order.
SUBCOMMANDS = {
    "config": "virgort.cli.config_cmd",
    "design": "virgort.cli.design",
    "scenario": "virgort.cli.scenario",
    "batch": "virgort.cli.scenario",
    "demo": "virgort.cli.scenario",
    "sim": "virgort.cli.sim",
    "run": "virgort.cli.run",
    "cmd": "virgort.cli.cmd",
    "watch": "virgort.cli.watch",
    "record": "virgort.cli.record",
    "view": "virgort.cli.record",
    "router": "virgort.cli.router",
    "bridge": "virgort.cli.bridge",
    "replay": "virgort.cli.replay",
    "plot": "virgort.cli.replay",
}
SUBCOMMAND_MODULES = list(dict.fromkeys(SUBCOMMANDS.values()))


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; when `argv` starts with a subcommand's name, only that one's."""
    parser = ArgumentParser(
        prog="virgort",
        description="Runtime for VIRGO miniature spherical robots: magnetic obstacle "
        "detection and stop-turn-go avoidance.",
    )
    parser.add_argument("--version", action="version", version=f"virgort {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    parents = [common_parser()]
    chosen = SUBCOMMANDS.get(argv[0]) if argv else None
    for name in [chosen] if chosen else SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub, parents)
    return parser


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    setup_logging(getattr(args, "log_level", "warning"))
    try:
        return int(args.func(args) or 0)
    except VirgortError as exc:
        sys.stderr.write(f"virgort: error: {exc}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # stdout went away (e.g. `| head`): not an error of ours; silence the flush.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
