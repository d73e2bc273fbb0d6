"""The test kit: one copy of what many test files need.

- `ROOT`, the repository root, and `RELAX`, the `--set` flags that relax the runtime's
  input ages for processes started on a busy 2-core machine;
- `until` (async) and `wait` (sync): poll a predicate until it holds or a timeout passes;
- loopback Zenoh: `hub_endpoint`, `client_session` (127.0.0.1, multicast scouting off,
  as every session from `virgort.transport.session`), `loop_thread`;
- `Watch`: a subscriber to one robot's keys, recording what arrives and when;
- `Procs`: `virgort sim` and `virgort run` as processes on a private endpoint, and
  `ready`/`start_mission` to wait for them;
- `plant_link`: a `ZenohPlant` with its ports and task, as the runtime side of a plant
  (a `virgort sim` or a `virgort bridge`) sees it; `start_bridge` starts the mock
  firmware and a bridge; `firmware_events` reads the firmware's JSON event lines;
- `NotifySocket`: the socket systemd would give a daemon (NOTIFY_SOCKET), recording
  what it is told;
- `closing_all`: a factory whose products are all closed at the end (the `procs`
  fixture in `conftest.py` is one).

Fixtures live in `tests/conftest.py`; the helpers here are plain functions and classes,
so a test file imports them by name."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import Any, Protocol, TypeVar

import zenoh

from virgort.config import ZenohConfig
from virgort.runtime.clock import MonotonicClock
from virgort.runtime.plant import PlantPorts
from virgort.transport import client, codec
from virgort.transport.keys import RobotKeys
from virgort.transport.session import free_tcp_port, open_session
from virgort.transport.zenoh_plant import ZenohPlant

__all__ = [
    "RELAX",
    "ROOT",
    "NotifySocket",
    "Procs",
    "Watch",
    "client_session",
    "closing_all",
    "firmware_events",
    "free_tcp_port",
    "hub_endpoint",
    "loop_thread",
    "plant_link",
    "ready",
    "start_bridge",
    "start_mission",
    "until",
    "wait",
]

ROOT = Path(__file__).resolve().parents[1]

# Process start-up on a busy 2-core machine can starve the others for ~100 ms; the
# runtime's input ages are relaxed so such a hiccup does not cause a safe stop.
RELAX = ["--set", "safety.sensor_max_age_s=0.3", "--set", "safety.pose_max_age_s=0.3",
         "--set", "safety.wheels_max_age_s=0.3", "--set", "safety.link_max_age_s=0.3"]

T = TypeVar("T")


# --------------------------------------------------------------------------- polling


async def until(pred: Callable[[], object], timeout: float = 3.0,
                step: float = 0.005) -> bool:
    """Await until `pred()` is true (True) or `timeout` seconds pass (False)."""
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            return False
        await asyncio.sleep(step)
    return True


def wait(pred: Callable[[], object], timeout: float = 3.0, step: float = 0.01) -> bool:
    """Sleep-poll until `pred()` is true or `timeout` seconds pass; its last answer."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


# --------------------------------------------------------------------------- loopback Zenoh


def hub_endpoint() -> str:
    """A fresh `tcp/127.0.0.1:PORT` endpoint for a private router or listener."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"


def client_session(hub: str) -> zenoh.Session:
    """A session that listens on an ephemeral loopback port and connects to `hub`."""
    return open_session(ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(hub,)))


@contextlib.contextmanager
def loop_thread() -> Iterator[asyncio.AbstractEventLoop]:
    """An event loop running on a daemon thread (for servers called from this thread);
    stopped, joined and closed at the end."""
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    try:
        yield loop
    finally:
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)
        loop.close()


@contextlib.contextmanager
def closing_all(factory: Callable[..., T]) -> Iterator[Callable[..., T]]:
    """`make(...)` builds with `factory`; everything made is closed at the end."""
    made: list[Any] = []

    def make(*args: Any, **kw: Any) -> T:
        obj = factory(*args, **kw)
        made.append(obj)
        return obj

    try:
        yield make
    finally:
        for obj in made:
            obj.close()


class Watch:
    """Subscribe to a robot's mag, pose, plant status, wheels, events and runtime
    liveliness; each list holds (arrival time on the monotonic clock, decoded value),
    `events` the decoded events and `mag` the arrival times."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        k = RobotKeys(robot)
        self.mag: list[float] = []
        self.poses: list[tuple[float, Any]] = []
        self.status: list[tuple[float, Any]] = []
        self.wheels: list[tuple[float, Any]] = []
        self.events: list[dict] = []
        self.runtime_alive: list[tuple[float, bool]] = []
        now = time.monotonic
        self._subs = [
            session.declare_subscriber(k.mag, lambda s: self.mag.append(now())),
            session.declare_subscriber(k.pose, lambda s: self.poses.append(
                (now(), codec.decode_pose(s.payload.to_bytes())))),
            session.declare_subscriber(k.plant_status, lambda s: self.status.append(
                (now(), codec.decode_plant_status(s.payload.to_bytes())))),
            session.declare_subscriber(k.wheels, lambda s: self.wheels.append(
                (now(), codec.decode_wheels(s.payload.to_bytes())))),
            session.declare_subscriber(k.events, lambda s: self.events.append(
                codec.decode_event(s.payload.to_bytes()))),
            session.liveliness().declare_subscriber(
                k.alive_runtime, lambda s: self.runtime_alive.append(
                    (now(), s.kind == zenoh.SampleKind.PUT)), history=True),
        ]

    def moving(self) -> bool:
        return bool(self.poses) and abs(self.poses[-1][1].v) > 0.01

    def x(self) -> float:
        return self.poses[-1][1].x if self.poses else float("nan")

    def max_jump_m(self) -> float:
        """Largest step between consecutive poses (a re-anchoring error shows here)."""
        ps = [p for _, p in self.poses]
        return max((abs(b.x - a.x) + abs(b.y - a.y) for a, b in itertools.pairwise(ps)),
                   default=0.0)

    def watchdog_stop_after(self, t0: float) -> float | None:
        for t, st in self.status:
            if t >= t0 and st.watchdog_stopped:
                return t - t0
        return None

    def stopped_after(self, t0: float) -> float | None:
        """First time after t0 the plant reports it stopped (watchdog or zero speed)."""
        for t, p in self.poses:
            if t >= t0 and abs(p.v) < 1e-3:
                return t - t0
        return None


# --------------------------------------------------------------------------- systemd


class NotifySocket:
    """A bound AF_UNIX datagram socket and a thread recording (arrival, fields)."""

    def __init__(self) -> None:
        self.dir = tempfile.mkdtemp(prefix="vnotify", dir="/tmp")  # short: sun_path ≤ 108
        self.path = str(Path(self.dir) / "notify")
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.1)
        self.got: list[tuple[float, list[str]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(TimeoutError):
                data = self.sock.recv(65536)
                self.got.append((time.monotonic(), data.decode().split("\n")))

    def times(self, field: str, start: float = 0.0, end: float = float("inf")) -> list[float]:
        return [t for t, fs in list(self.got) if field in fs and start <= t < end]

    def statuses(self) -> list[str]:
        return [f[7:] for _, fs in list(self.got) for f in fs if f.startswith("STATUS=")]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()
        with contextlib.suppress(OSError):
            os.unlink(self.path)
            os.rmdir(self.dir)


# --------------------------------------------------------------------------- processes


class Procs:
    """sim and run processes sharing a private discovery endpoint on 127.0.0.1."""

    def __init__(self, robot: str = "r1", sim_args: list[str] | None = None,
                 run_args: list[str] | None = None, *, run_env: dict[str, str] | None = None,
                 sim: bool = True, run: bool = True) -> None:
        """`run_env`: added to the run process's environment only; `sim=False`: no sim
        yet (the test starts it with `start_sim`); `run=False`: no runtime process (the
        test runs one otherwise, e.g. under systemd)."""
        self.robot = robot
        self.port = free_tcp_port()
        self.common = ["--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{self.port}"']
        self.procs: dict[str, subprocess.Popen] = {}
        self.sim_args = sim_args or []
        if sim:
            self.start_sim()
        if run:
            self.start("run", ["run", "--robot", robot, *RELAX, *(run_args or [])], run_env)

    def start_sim(self) -> None:
        self.start("sim", ["sim", "--robot", self.robot, *self.sim_args])

    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None) -> None:
        self.procs[name] = subprocess.Popen(
            [sys.executable, "-m", "virgort", *argv, *self.common],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=None if env is None else {**os.environ, **env})

    def cmd(self, *words: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "virgort", "cmd", "--robot", self.robot, *words,
             *self.common], cwd=ROOT, capture_output=True, text=True, timeout=timeout)

    def session(self) -> zenoh.Session:
        return client_session(f"tcp/127.0.0.1:{self.port}")

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(p.pid, signal.SIGCONT)
                    p.kill()
            with contextlib.suppress(Exception):
                p.communicate(timeout=5)


class _HasSession(Protocol):
    robot: str

    def session(self) -> zenoh.Session: ...


def ready(p: _HasSession, robot: str | None = None, timeout: float = 20.0) -> None:
    """Until `robot`'s runtime (default `p.robot`) would accept a goto: a goto while it
    is held (no plant link yet, inputs not fresh: `hold` not null) is refused, not
    queued. Asks on a session of `p.session()`."""
    robot = robot or p.robot
    with p.session() as s:
        t0 = time.monotonic()
        while True:
            try:
                st = client.data_or_raise(client.call(s, robot, "status", timeout_s=2.0))
                if st.get("hold") is None:
                    return
            except Exception as exc:  # not up yet
                st = {"error": str(exc)}
            assert time.monotonic() - t0 < timeout, f"{robot} never ready: {st}"
            time.sleep(0.1)


def start_mission(p: Procs, w: Watch, x: str = "0.6", y: str = "0.0") -> None:
    """Wait for the runtime, send `goto x y` and wait until the robot moves."""
    assert wait(lambda: any(a for _, a in w.runtime_alive), 15), "runtime never came up"
    ready(p)
    r = p.cmd("goto", x, y)
    assert r.returncode == 0, r.stdout + r.stderr
    assert wait(w.moving, 10), "robot never moved"


# --------------------------------------------------------------------------- plant side


@contextlib.asynccontextmanager
async def plant_link(hub: str, robot: str) -> AsyncIterator[tuple[ZenohPlant, PlantPorts]]:
    """A `ZenohPlant` for `robot` on a session connected to `hub`, running into fresh
    ports: what a runtime sees of a `virgort sim` or `virgort bridge`. Cancelled and
    closed at the end."""
    with client_session(hub) as session:
        plant = ZenohPlant(session, robot)
        ports = PlantPorts.create(MonotonicClock())
        task = asyncio.create_task(plant.run(ports))
        try:
            yield plant, ports
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            plant.close()


def start_bridge(fw_args: list[str], hub: str, robot: str, *bridge_args: str,
                 serial: Callable[[str], str] | None = None,
                 env: dict[str, str] | None = None) -> tuple[subprocess.Popen, subprocess.Popen]:
    """The mock firmware on a pty and `virgort bridge` for it listening on `hub`; the
    bridge is given `serial(pty path)` as its port when `serial` is set, and `env` on
    top of this environment."""
    fw = subprocess.Popen([sys.executable, "-m", "hil.mock_firmware", *fw_args],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert fw.stdout is not None
    path = fw.stdout.readline().strip()
    br = subprocess.Popen(
        [sys.executable, "-m", "virgort", "bridge", "--robot", robot, "--serial",
         serial(path) if serial else path,
         "--listen", hub, "--no-multicast-scouting", "--set", "zenoh.connect=[]",
         *bridge_args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=None if env is None else {**os.environ, **env})
    return fw, br


def firmware_events(err: str) -> list[dict]:
    """The mock firmware's JSON event lines in its stderr."""
    return [json.loads(x) for x in err.splitlines() if x.startswith("{")]
