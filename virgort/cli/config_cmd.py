"""`virgort config show|check` — the effective config, and validation of a config or
scenario file."""

from __future__ import annotations

import argparse
import sys

from virgort.cli.common import EXIT_OK, EXIT_USAGE, config_from_args, print_json
from virgort.config import load_config, read_toml, to_toml
from virgort.errors import ConfigError


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("config", help="show or check configuration")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    show = csub.add_parser("show", parents=parents, help="print the effective config")
    show.add_argument("--json", action="store_true", help="JSON instead of documented TOML")
    show.add_argument("--no-comments", action="store_true", help="TOML without comments")
    show.set_defaults(func=_show)
    check = csub.add_parser(
        "check", parents=parents, help="validate a config or scenario file",
        description="Validate FILE as the commands would, without running anything. A file "
        "with [[waypoints]], [[robots]], [[obstacles]], [set], name or description is a "
        "scenario: it is checked over the effective config (--config, its [set], --set), "
        "layout included.",
    )
    check.add_argument("file", help="TOML config or scenario file to validate")
    check.set_defaults(func=_check)


def _show(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    if args.json:
        print_json(cfg.model_dump(mode="json"))
    else:
        sys.stdout.write(to_toml(cfg, comments=not args.no_comments))
    return EXIT_OK


# Top-level keys only a scenario has (a config has none of them).
SCENARIO_TABLES = ("waypoints", "robots", "obstacles", "set", "name", "description")


def _check(args: argparse.Namespace) -> int:
    try:
        data = read_toml(args.file)
        if any(k in data for k in SCENARIO_TABLES):
            from virgort.harness import scenario_config, split_overrides
            from virgort.sim.scenario import load_scenario

            base = load_config(args.config)
            scen, rest = split_overrides(load_scenario(args.file, base), args.overrides)
            scenario_config(scen, base=base, overrides=rest, source=args.file)
            kind = "scenario"
        else:
            load_config(args.file, args.overrides)
            kind = "config"
    except ConfigError as exc:
        sys.stderr.write(f"invalid: {exc}\n")
        return EXIT_USAGE
    sys.stdout.write(f"{args.file}: ok ({kind})\n")
    return EXIT_OK
