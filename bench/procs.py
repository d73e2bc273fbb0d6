"""Child processes for the benchmarks: `virgort sim/run`, the bare loop, the echo peer.

Every child starts in its own process group with stderr to a file (a full pipe would
stall it), and `Fleet.close()` kills every group it started, so nothing outlives a bench.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from virgort.errors import VirgortError
from virgort.transport import client
from virgort.transport.session import free_tcp_port

CLK_TCK = os.sysconf("SC_CLK_TCK")
NO_SCOUT = ["--no-multicast-scouting", "--set", "zenoh.connect=[]"]


class BenchError(RuntimeError):
    """A benchmark could not set itself up (a child died, a peer never answered)."""


def cpu_seconds(pid: int) -> float:
    """utime + stime of `pid` from /proc (psutil is not a dependency), s."""
    with open(f"/proc/{pid}/stat") as f:
        # The command name may hold spaces; fields after the closing parenthesis are fixed.
        rest = f.read().rsplit(")", 1)[1].split()
    return (int(rest[11]) + int(rest[12])) / CLK_TCK


class Child:
    """One child process with its stderr in a temporary file."""

    def __init__(self, name: str, argv: list[str], stdout: int | None = subprocess.DEVNULL) -> None:
        self.name = name
        self._err = tempfile.NamedTemporaryFile(  # noqa: SIM115 - closed in close()
            prefix=f"bench-{name}-", suffix=".log", delete=False)
        self.proc = subprocess.Popen(argv, stdout=stdout, stderr=self._err,
                                     start_new_session=True, text=True)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def stderr_text(self) -> str:
        return Path(self._err.name).read_text(errors="replace")

    def wait_for(self, text: str, timeout: float) -> None:
        """Block until `text` appears in the child's stderr."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.stderr_text():
                return
            if self.proc.poll() is not None:
                raise BenchError(f"{self.name} exited {self.proc.returncode}: "
                                 f"{self.stderr_text()[-2000:]}")
            time.sleep(0.02)
        raise BenchError(f"{self.name}: no {text!r} after {timeout:.0f} s")

    def close(self, grace: float = 3.0) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._err.close()
        with contextlib.suppress(OSError):
            os.unlink(self._err.name)


class Fleet:
    """The children of one benchmark; use as a context manager so all are killed."""

    def __init__(self) -> None:
        self.children: list[Child] = []
        self.port = free_tcp_port()
        self.hub = f"tcp/127.0.0.1:{self.port}"

    def start(self, name: str, argv: list[str], **kw: int | None) -> Child:
        c = Child(name, argv, **kw)
        self.children.append(c)
        return c

    def sim(self, robots: list[str]) -> Child:
        argv = [sys.executable, "-m", "virgort", "sim", "--listen", self.hub, *NO_SCOUT]
        for r in robots:
            argv += ["--robot", r]
        return self.start("sim", argv)

    def runtime(self, robot: str, *extra: str) -> Child:
        return self.start(f"run-{robot}", [
            sys.executable, "-m", "virgort", "run", "--robot", robot,
            "--listen", "tcp/127.0.0.1:0", "--connect", self.hub, *NO_SCOUT, *extra])

    def runtimes(self, robots: list[str], *extra: str) -> Child:
        """Several robots' runtimes in one `virgort run` process."""
        argv = [sys.executable, "-m", "virgort", "run"]
        for r in robots:
            argv += ["--robot", r]
        return self.start("run-all", [*argv, "--listen", "tcp/127.0.0.1:0",
                                      "--connect", self.hub, *NO_SCOUT, *extra])

    def close(self) -> None:
        for c in reversed(self.children):
            c.close()

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def call_retrying(session: Any, rid: str, verb: str, body: Any = None,
                  timeout: float = 15.0) -> Any:
    """One command's reply data, asked again while the runtime is not reachable yet."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return client.data_or_raise(client.call(session, rid, verb, body, timeout_s=2.0))
        except VirgortError as exc:
            if time.monotonic() > deadline:
                raise BenchError(f"{rid} {verb}: {exc}") from exc
            time.sleep(0.2)
