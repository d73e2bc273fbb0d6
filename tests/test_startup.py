"""The operator's commands start fast (issue 14): `virgort cmd` and `virgort watch`
import neither numpy nor pydantic's config model, the runtime, the simulator, the
magnetics model nor matplotlib before they talk to Zenoh (`python -X importtime`)."""

from __future__ import annotations

import subprocess
import sys

from tests.helpers import ROOT
from virgort.transport.session import free_tcp_port

# What `virgort cmd --robot r1 status` took 0.6 s to import before issue 14.
HEAVY = ("numpy", "matplotlib", "pydantic", "virgort.config", "virgort.sim",
         "virgort.magnetics", "virgort.runtime", "virgort.harness", "virgort.control",
         "virgort.detector", "virgort.record")


def imported(*argv: str, timeout: float = 60.0) -> tuple[subprocess.CompletedProcess, set[str]]:
    """Run `python -X importtime -m virgort ARGV`; its result and every module it imported."""
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "virgort", *argv],
                       cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    mods = {line.rsplit("|", 1)[1].strip() for line in r.stderr.splitlines()
            if line.startswith("import time:") and line.count("|") == 2}
    return r, mods


def heavy_in(mods: set[str]) -> list[str]:
    return sorted(m for m in mods if any(m == h or m.startswith(h + ".") for h in HEAVY))


def test_the_probe_sees_heavy_imports() -> None:
    """The probe works: `virgort scenario --help` does import the runtime and numpy."""
    r, mods = imported("scenario", "--help")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "numpy" in mods and "virgort.runtime" in mods, sorted(mods)[:50]


def test_cmd_help_imports_nothing_heavy() -> None:
    """`virgort cmd --help` prints its help without importing any heavy module."""
    r, mods = imported("cmd", "--help")
    assert r.returncode == 0 and "wait-idle" in r.stdout, r.stderr[-2000:]
    assert "virgort.cli.fleet_cmd" in mods  # cmd's module itself is not listed (importlib)
    assert heavy_in(mods) == []


def test_cmd_status_path_imports_nothing_heavy() -> None:
    """A real `cmd status` (to an endpoint nobody listens on: no reply, exit 2) goes the
    whole way — session, query, error — with nothing heavy imported."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    r, mods = imported("cmd", "--robot", "r1", "--connect", ep, "--timeout", "0.3", "status")
    assert r.returncode == 2 and "no reply" in r.stderr, r.stderr[-2000:]
    assert "zenoh" in mods and "virgort.transport.client" in mods
    assert heavy_in(mods) == []


def test_watch_imports_nothing_heavy() -> None:
    """`virgort watch` (one second, nobody publishing) imports nothing heavy either."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    r, mods = imported("watch", "--robot", "r1", "--connect", ep, "--duration", "0.3")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "zenoh" in mods and "virgort.transport.codec" in mods  # (main imports
    # the subcommand's own module with importlib, which -X importtime does not list)
    assert heavy_in(mods) == []


def test_config_flags_still_validate_the_whole_config() -> None:
    """With --set (or --config) the whole config is validated as before: the model is
    imported then, and a bad key is still refused naming it."""
    r, mods = imported("cmd", "--robot", "r1", "--set", "controller.nope=1",
                       "--connect", "tcp/127.0.0.1:1", "--timeout", "0.3", "status")
    assert r.returncode == 2 and "controller.nope" in r.stderr, r.stderr[-2000:]
    assert "virgort.config" in mods


def test_plain_settings_equal_the_config_model_defaults() -> None:
    """The pydantic-free defaults `cmd` and `watch` use are the config model's own."""
    from virgort.cli import remote
    from virgort.config import VirgoConfig
    from virgort.transport.session import ZenohSettings

    cfg = VirgoConfig()
    plain = ZenohSettings()._asdict()
    plain.pop("explicit")
    assert plain == cfg.zenoh.model_dump()
    assert cfg.robot_id == remote.DEFAULT_ROBOT_ID
    assert cfg.commands.reply_timeout_s == remote.DEFAULT_REPLY_TIMEOUT_S


def test_every_subcommand_is_mapped_to_the_module_that_registers_it() -> None:
    """The lazy dispatch knows every subcommand: the full parser's are exactly the
    table's, and each name's module alone registers it."""
    import argparse

    from virgort.cli.main import SUBCOMMANDS, build_parser

    def names(parser: argparse.ArgumentParser) -> set[str]:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return set(sub.choices)

    assert names(build_parser()) == set(SUBCOMMANDS)
    for name in SUBCOMMANDS:
        assert name in names(build_parser([name])), name
