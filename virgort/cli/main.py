"""`virgort` — one command, subcommands sharing config and logging options.

Each subcommand lives in its own module under `virgort.cli` with a `register(sub,
parents)` function that adds its parser and sets `func(args) -> int`.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from virgort import __version__
from virgort.cli.common import EXIT_USAGE, ArgumentParser, common_parser, setup_logging
from virgort.errors import VirgortError

# Modules that register subcommands, in help order.
SUBCOMMAND_MODULES = [
    "virgort.cli.config_cmd",
    "virgort.cli.design",
    "virgort.cli.scenario",
    "virgort.cli.sim",
    "virgort.cli.run",
    "virgort.cli.cmd",
    "virgort.cli.record",
    "virgort.cli.router",
    "virgort.cli.bridge",
    "virgort.cli.replay",
]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="virgort",
        description="Runtime for VIRGO miniature spherical robots: magnetic obstacle "
        "detection and stop-turn-go avoidance.",
    )
    parser.add_argument("--version", action="version", version=f"virgort {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    parents = [common_parser()]
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub, parents)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
