"""The network of the fault tests: `virgort router` processes, a `virgort sim` and a
`virgort run` as Zenoh clients, each connecting to a router directly or through a
`FaultProxy`, and a watcher on the sim's side of the proxy.

Every process is a client, so no two of them link directly (peers would gossip and go
round the proxy); all of them listen on nothing and connect on 127.0.0.1 only. Output
goes to files (a process that logs a lot under a bad link must never block on a full
pipe); `log(name)` reads it.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import zenoh

from tests.helpers import RELAX, ROOT, Watch, wait
from virgort.config import ZenohConfig
from virgort.transport import client
from virgort.transport.keys import RobotKeys
from virgort.transport.session import open_session

PAPER = ROOT / "config" / "scenarios" / "paper_right.toml"


def ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class Net:
    """Processes of one fault test, killed at `close()`."""

    def __init__(self, robot: str = "nf1") -> None:
        self.robot = robot
        self.procs: dict[str, subprocess.Popen[str]] = {}
        self._dir = Path(tempfile.mkdtemp(prefix="faultnet-"))
        self.hub = ""  # where `cmd`, `session()` and `ready()` connect
        self._kept: list[zenoh.Session] = []  # sessions of `observer()`, closed last

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[str]:
        out = (self._dir / f"{name}.log").open("a")
        p = subprocess.Popen([sys.executable, "-m", "virgort", *argv], cwd=ROOT,
                             stdout=out, stderr=subprocess.STDOUT, text=True)
        out.close()
        self.procs[name] = p
        return p

    def log(self, name: str) -> str:
        return (self._dir / f"{name}.log").read_text()

    def router(self, name: str, port: int, *connect: str) -> subprocess.Popen[str]:
        argv = ["router", "--listen", ep(port)]
        for c in connect:
            argv += ["--connect", c]
        p = self.start(name, argv)
        assert wait(lambda: "listening on" in self.log(name) or p.poll() is not None, 10), \
            self.log(name)
        assert p.poll() is None, self.log(name)
        return p

    def sim(self, connect: str, *args: str) -> subprocess.Popen[str]:
        return self.start("sim", ["sim", "--robot", self.robot, "--mode", "client",
                                  "--connect", connect, *args])

    def run(self, connect: str, *args: str) -> subprocess.Popen[str]:
        # The input ages relaxed for a busy machine, but the link's age is under test:
        # it keeps the shipped limit.
        return self.start("run", ["run", "--robot", self.robot, "--mode", "client",
                                  "--connect", connect, *RELAX,
                                  "--set", "safety.link_max_age_s=0.25", *args])

    def kill(self, name: str) -> None:
        p = self.procs[name]
        p.send_signal(signal.SIGKILL)
        p.wait(5)

    def cmd(self, *words: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "virgort", "cmd", "--robot", self.robot, *words,
             "--mode", "client", "--connect", self.hub], cwd=ROOT, capture_output=True,
            text=True, timeout=timeout)

    def session(self) -> zenoh.Session:
        return open_session(ZenohConfig(mode="client", connect=(self.hub,)))

    def observer(self) -> Observer:
        """An `Observer` on a session to `hub` that lives until `close()`."""
        s = self.session()
        self._kept.append(s)
        return Observer(s, self.robot)

    def status(self) -> dict[str, Any]:
        with self.session() as s:
            return client.data_or_raise(client.call(s, self.robot, "status", timeout_s=3.0))

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(p.pid, signal.SIGCONT)
                    p.kill()
            with contextlib.suppress(Exception):
                p.wait(5)
        for s in self._kept:
            with contextlib.suppress(Exception):
                s.close()


class Observer(Watch):
    """A `Watch` that also keeps the runtime's published status (arrival, record)."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        super().__init__(session, robot)
        self.runtime: list[tuple[float, dict[str, Any]]] = []
        k = RobotKeys(robot)
        self._subs.append(session.declare_subscriber(k.runtime_status, lambda s: (
            self.runtime.append((time.monotonic(), json.loads(s.payload.to_bytes()))))))

    def runtime_since(self, t0: float) -> list[dict[str, Any]]:
        return [st for t, st in self.runtime if t >= t0]


def log_times(text: str, needle: str) -> list[float]:
    """Wall-clock times (time.time()) of the log lines containing `needle` (logging's
    default `asctime`, local time, ms)."""
    out = []
    for line in text.splitlines():
        if needle in line and len(line) > 23 and line[4] == "-" and line[19] == ",":
            t = time.mktime(time.strptime(line[:19], "%Y-%m-%d %H:%M:%S"))
            out.append(t + int(line[20:23]) / 1000)
    return out
