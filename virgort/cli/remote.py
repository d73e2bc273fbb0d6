"""What the operator's commands (`virgort cmd`, `virgort watch`) need of the config —
the robot id, the Zenoh settings and the reply timeout — read without the config model.

The config model (pydantic, and through it the magnet catalogue) takes ten times as
long to import as Zenoh itself; these commands need three of its values. Given a
`--config` or a `--set`, the whole config is still loaded and validated, exactly as
every other command does (a bad key anywhere is refused, naming it); without them the
built-in defaults below (the model's own, tests/test_startup.py) and the flags suffice.
"""

from __future__ import annotations

import argparse
from typing import NamedTuple

from virgort.cli.common import check_robot_flag, robot_cfg
from virgort.transport.session import ZenohSettings, settings_from_args

DEFAULT_ROBOT_ID = "r1"  # VirgoConfig.robot_id
DEFAULT_REPLY_TIMEOUT_S = 3.0  # CommandsConfig.reply_timeout_s


class Remote(NamedTuple):
    """The robot to talk to and how to reach it."""

    robot_id: str
    zenoh: ZenohSettings
    reply_timeout_s: float


def remote_from_args(args: argparse.Namespace, robot: str | None) -> Remote:
    """The `Remote` for `args` and robot `robot` (None: the config's own robot id; a
    pattern is the caller's to check). UsageError or ConfigError on bad input."""
    if args.config or args.overrides:
        cfg = robot_cfg(args, robot)
        return Remote(cfg.robot_id, settings_from_args(cfg.zenoh, args),
                      cfg.commands.reply_timeout_s)
    rid = DEFAULT_ROBOT_ID if robot is None else check_robot_flag(robot)
    return Remote(rid, settings_from_args(ZenohSettings(), args), DEFAULT_REPLY_TIMEOUT_S)
