"""Options every subcommand shares: config, overrides, logging; and the exit codes."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NoReturn

from virgort.errors import UsageError
from virgort.transport.keys import check_robot_id

if TYPE_CHECKING:  # the config model (pydantic) is imported only by the commands using it
    from virgort.config import VirgoConfig

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_USAGE = 2


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the project's one error line, `PROG: error: --flag: what is wrong`,
    and exit 2 (argparse's own prints the whole usage first and says `argument --flag`).
    `--help` still shows the usage."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message.removeprefix('argument ')}\n")


def _bound(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    def num(x: float) -> str:
        return str(x) if isinstance(x, int) else f"{x:g}"

    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{num(lo)}, {num(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '≥'} {num(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '≤'} {num(hi)}"
    return ""


def ranged(kind: type = float, lo: float | None = None, hi: float | None = None, *,
           lo_open: bool = False, hi_open: bool = False) -> Callable[[str], Any]:
    """An argparse `type=` that parses an int or a finite float and range-checks it, so
    that `--duration -1` reads `--duration: must be a finite number ≥ 0 (got -1)`.

    `lo`/`hi` are inclusive unless `lo_open`/`hi_open`; None means unbounded. NaN and
    ±inf are never accepted.
    """
    what = "an integer" if kind is int else "a finite number"
    bound = _bound(lo, hi, lo_open, hi_open)
    expect = f"must be {what}" + (f" {bound}" if bound else "")

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{expect} (got {text!r})") from None
        ok = math.isfinite(value)
        if ok and lo is not None:
            ok = value > lo if lo_open else value >= lo
        if ok and hi is not None:
            ok = value < hi if hi_open else value <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"{expect} (got {text})")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in some messages
    return parse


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
    """Log to stderr at `level`, if logging is in use: when a level other than the
    default is asked for, or the chosen subcommand imported `logging` (every one but
    `cmd` and `watch`, which log nothing at the default level and start faster without
    it)."""
    if level == "warning" and "logging" not in sys.modules:
        return
    import logging

    logging.basicConfig(
        level=getattr(logging, level.upper()),
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )


def config_from_args(args: argparse.Namespace) -> VirgoConfig:
    from virgort.config import load_config

    return load_config(args.config, args.overrides)


def check_robot_flag(robot: str) -> str:
    """`--robot ID` checked as a robot id (UsageError naming the flag)."""
    try:
        return check_robot_id(robot)
    except ValueError as exc:
        raise UsageError(f"--robot (robot_id): {exc}", field="robot") from exc


def robot_cfg(args: argparse.Namespace, robot: str | None) -> VirgoConfig:
    """The config from `args` for robot `robot` (None: the config's own robot_id)."""
    from virgort.config import with_overrides

    cfg = config_from_args(args)
    if robot is not None:  # an empty id is an error, not the default robot
        cfg = with_overrides(cfg, {"robot_id": check_robot_flag(robot)})
    return cfg


def refuse_duplicates(ids: list[str]) -> None:
    """One process must not serve a robot twice (checked after every override)."""
    twice = sorted({r for r in ids if ids.count(r) > 1})
    if twice:
        raise UsageError(f"robot id {', '.join(twice)} given twice "
                         f"(robots: {', '.join(ids)})", field="robot")


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, sort_keys=False, default=str)
    sys.stdout.write("\n")


def progress(msg: str) -> None:
    """Progress for long jobs goes to stderr, so stdout stays clean for --json."""
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()


def check_output_file(path: str, flag: str) -> None:
    """Refuse, before any work, an output file that cannot be written: its folder
    missing or not writable, or the path a folder (UsageError naming `flag`)."""
    from pathlib import Path

    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    why = None
    if p.is_dir():
        why = "is a directory"
    elif not folder.is_dir():
        why = f"no such directory: {folder}"
    else:
        try:  # (as root, os.access says yes to /proc: try it)
            existed = p.exists()
            with p.open("ab"):
                pass
            if not existed:
                p.unlink()
        except OSError as exc:
            why = f"cannot write: {exc.strerror or exc}"
    if why is not None:
        raise UsageError(f"{flag} {path}: {why}", field=flag.lstrip("-"))


def check_output_dir(path: str, flag: str) -> None:
    """Refuse a folder for output files that is a file, or cannot be made or written."""
    import os
    from pathlib import Path

    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{flag} {path}: cannot create the folder: {exc.strerror or exc}",
                         field=flag.lstrip("-")) from exc
    if not os.access(p, os.W_OK):
        raise UsageError(f"{flag} {path}: not writable", field=flag.lstrip("-"))
