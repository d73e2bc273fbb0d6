"""Options every subcommand shares: config, overrides, logging; and the exit codes."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Any

from virgort.config import VirgoConfig, load_config

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_USAGE = 2


def common_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("common options")
    g.add_argument("--config", metavar="FILE", help="TOML config file (defaults built in)")
    g.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="override one config key (repeatable), e.g. --set controller.cruise_speed_mps=0.04",
    )
    g.add_argument(
        "--log-level", default="warning",
        choices=["debug", "info", "warning", "error"], help="stderr log level",
    )
    return p


def setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper()),
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )


def config_from_args(args: argparse.Namespace) -> VirgoConfig:
    return load_config(args.config, args.overrides)


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, sort_keys=False, default=str)
    sys.stdout.write("\n")


def progress(msg: str) -> None:
    """Progress for long jobs goes to stderr, so stdout stays clean for --json."""
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()
