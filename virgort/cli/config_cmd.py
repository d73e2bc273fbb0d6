"""`virgort config show|check` — the effective config, and validation of a file."""

from __future__ import annotations

import argparse
import sys

from virgort.cli.common import EXIT_OK, EXIT_USAGE, config_from_args, print_json
from virgort.config import load_config, to_toml
from virgort.errors import ConfigError


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("config", help="show or check configuration")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    show = csub.add_parser("show", parents=parents, help="print the effective config")
    show.add_argument("--json", action="store_true", help="JSON instead of documented TOML")
    show.add_argument("--no-comments", action="store_true", help="TOML without comments")
    show.set_defaults(func=_show)
    check = csub.add_parser("check", parents=parents, help="validate a config file")
    check.add_argument("file", help="TOML config file to validate")
    check.set_defaults(func=_check)


def _show(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    if args.json:
        print_json(cfg.model_dump(mode="json"))
    else:
        sys.stdout.write(to_toml(cfg, comments=not args.no_comments))
    return EXIT_OK


def _check(args: argparse.Namespace) -> int:
    try:
        load_config(args.file, args.overrides)
    except ConfigError as exc:
        sys.stderr.write(f"invalid: {exc}\n")
        return EXIT_USAGE
    sys.stdout.write(f"{args.file}: ok\n")
    return EXIT_OK
