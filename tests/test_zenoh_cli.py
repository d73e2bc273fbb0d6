"""`virgort sim`, `virgort run` and `virgort cmd` as separate processes on loopback:
missions complete, and killing, freezing or stopping either side ends in stopped wheels.
Each test prints the delays it measured (run pytest with -s to see them)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from virgort.config import ZenohConfig
from virgort.transport import codec
from virgort.transport.keys import RobotKeys
from virgort.transport.session import free_tcp_port, open_session

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
# Process start-up on a busy 2-core machine can starve the others for ~100 ms; the
# runtime's input ages are relaxed here so such a hiccup does not abort the mission.
RELAX = ["--set", "safety.sensor_max_age_s=0.3", "--set", "safety.pose_max_age_s=0.3",
         "--set", "safety.wheels_max_age_s=0.3"]


class Procs:
    """sim and run processes sharing a private discovery endpoint on 127.0.0.1."""

    def __init__(self, robot: str = "r1", sim_args: list[str] | None = None,
                 run_args: list[str] | None = None):
        self.robot = robot
        self.port = free_tcp_port()
        self.common = ["--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{self.port}"']
        self.procs: dict[str, subprocess.Popen] = {}
        self.start("sim", ["sim", "--robot", robot, *(sim_args or [])])
        self.start("run", ["run", "--robot", robot, *RELAX, *(run_args or [])])

    def start(self, name: str, argv: list[str]) -> None:
        self.procs[name] = subprocess.Popen(
            [sys.executable, "-m", "virgort", *argv, *self.common],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def cmd(self, *words: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "virgort", "cmd", "--robot", self.robot, *words,
             *self.common], cwd=ROOT, capture_output=True, text=True, timeout=timeout)

    def session(self) -> zenoh.Session:
        hub = f"tcp/127.0.0.1:{self.port}"
        return open_session(ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(hub,)))

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(p.pid, signal.SIGCONT)
                    p.kill()
            with contextlib.suppress(Exception):
                p.communicate(timeout=5)


@pytest.fixture
def procs(request):
    made: list[Procs] = []

    def make(**kw) -> Procs:
        p = Procs(**kw)
        made.append(p)
        return p

    yield make
    for p in made:
        p.close()


def _wait(pred, timeout: float, step: float = 0.01) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return True
        time.sleep(step)
    return pred()


class Watch:
    """Subscribe to a robot's pose, plant status, wheels, events and runtime liveliness."""

    def __init__(self, session: zenoh.Session, robot: str):
        k = RobotKeys(robot)
        self.poses: list[tuple[float, object]] = []
        self.status: list[tuple[float, object]] = []
        self.wheels: list[tuple[float, object]] = []
        self.events: list[dict] = []
        self.runtime_alive: list[tuple[float, bool]] = []
        now = time.monotonic
        self._subs = [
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


def _ready(p: Procs, robot: str | None = None, timeout: float = 20.0) -> None:
    """Until the runtime would accept a goto: a goto while it is held (no plant link
    yet, inputs not fresh) is refused, not queued."""
    from virgort.transport import client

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


def _start_mission(p: Procs, w: Watch, x: str = "0.6", y: str = "0.0") -> None:
    assert _wait(lambda: any(a for _, a in w.runtime_alive), 15), "runtime never came up"
    _ready(p)
    r = p.cmd("goto", x, y)
    assert r.returncode == 0, r.stdout + r.stderr
    assert _wait(w.moving, 10), "robot never moved"


def test_goto_then_wait_idle_reaches_target(procs):
    """`cmd goto` then `cmd wait-idle` exits 0 with the robot within the waypoint zone."""
    p = procs()
    with p.session() as s:
        w = Watch(s, "r1")
        assert _wait(lambda: any(a for _, a in w.runtime_alive), 15)
        _ready(p)
        t0 = time.monotonic()
        r = p.cmd("goto", "0.15", "0.05")
        assert r.returncode == 0, r.stdout + r.stderr
        assert json.loads(r.stdout)["accepted"] == "goto"
        r = p.cmd("wait-idle", "--timeout", "40", timeout=60)
        took = time.monotonic() - t0
        assert r.returncode == 0, r.stdout + r.stderr
        out = json.loads(r.stdout)
        assert out["state"] == "reached"
        assert abs(out["pose"]["x_m"] - 0.15) < 0.03 and abs(out["pose"]["y_m"] - 0.05) < 0.03
        print(f"\ngoto (0.15, 0.05) reached in {took:.1f} s")
        # SIGTERM when idle: exit 0 within 2 s. (That the wheels end at zero is shown
        # mid-motion, where it can fail: test_sigterm_mid_motion_stops_wheels.)
        t1 = time.monotonic()
        p.procs["run"].send_signal(signal.SIGTERM)
        rc = p.procs["run"].wait(5)
        dt = time.monotonic() - t1
        assert rc == 0
        assert dt < 2.0, f"run took {dt:.2f} s to exit"
        print(f"SIGTERM → exit 0 in {dt:.2f} s")


def test_sigterm_mid_motion_stops_wheels(procs):
    """SIGTERM while moving: exit 0 within 2 s and the plant's speed falls to zero."""
    p = procs()
    with p.session() as s:
        w = Watch(s, "r1")
        _start_mission(p, w)
        t0 = time.monotonic()
        p.procs["run"].send_signal(signal.SIGTERM)
        rc = p.procs["run"].wait(5)
        dt = time.monotonic() - t0
        assert rc == 0 and dt < 2.0
        assert _wait(lambda: w.stopped_after(t0) is not None, 2)
        assert w.wheels[-1][1].is_stop
        print(f"\nSIGTERM mid-motion: exit in {dt:.2f} s, plant stopped after "
              f"{w.stopped_after(t0):.3f} s")


def test_sigkill_runtime_plant_watchdog_stops(procs):
    """SIGKILL the runtime mid-motion: the plant's watchdog stops the wheels 200 ms after
    the last command it got, on the plant's own clock (its status at 100 Hz counts the
    commands), and the wheels come to rest."""
    p = procs(sim_args=["--set", "sim.status_hz=100"])
    with p.session() as s:
        w = Watch(s, "r1")
        _start_mission(p, w)
        t0 = time.monotonic()
        p.procs["run"].kill()
        assert _wait(lambda: w.watchdog_stop_after(t0) is not None, 2)
        dt = w.watchdog_stop_after(t0)
        assert _wait(lambda: any(not a for t, a in w.runtime_alive if t >= t0), 2)
        gone = next(t for t, a in w.runtime_alive if t >= t0 and not a) - t0
        assert _wait(lambda: w.stopped_after(t0) is not None, 2)
        status = [st for _, st in w.status]
    n_last = max(st.counters["commands"] for st in status)
    t_before = max(st.t for st in status if st.counters["commands"] < n_last)
    t_after = min(st.t for st in status if st.counters["commands"] == n_last)
    t_trip = min(st.t for st in status if st.watchdog_stopped)
    lo, hi = t_trip - t_after, t_trip - t_before
    print(f"\nSIGKILL: plant watchdog {lo * 1e3:.0f}–{hi * 1e3:.0f} ms after the last "
          f"command (plant clock), {dt * 1e3:.0f} ms after the kill; runtime liveliness "
          f"lost after {gone * 1e3:.0f} ms")
    assert hi >= 0.2 and lo <= 0.3
    assert dt < 1.0  # across processes only loosely: a loaded 2-core machine


def test_sigstop_runtime_stops_within_1_5_s(procs):
    """SIGSTOP the runtime mid-motion: the wheels stop (watchdog) and its liveliness goes
    within ~1.5 s (the lowered lease)."""
    p = procs()
    with p.session() as s:
        w = Watch(s, "r1")
        _start_mission(p, w)
        t0 = time.monotonic()
        p.procs["run"].send_signal(signal.SIGSTOP)
        try:
            assert _wait(lambda: w.watchdog_stop_after(t0) is not None, 2)
            assert _wait(lambda: any(not a for t, a in w.runtime_alive if t >= t0), 3)
        finally:
            p.procs["run"].send_signal(signal.SIGCONT)
        dt = w.watchdog_stop_after(t0)
        gone = next(t for t, a in w.runtime_alive if t >= t0 and not a) - t0
        print(f"\nSIGSTOP: plant watchdog stop after {dt * 1e3:.0f} ms, runtime "
              f"liveliness lost after {gone * 1e3:.0f} ms")
        assert dt < 1.5
        assert gone < 1.5


def test_plant_killed_runtime_reports_safe_stop(procs):
    """Killing the sim mid-motion: the runtime commands zero, reports a safe stop with its
    reason in status, and publishes a plant_link event."""
    p = procs()
    with p.session() as s:
        w = Watch(s, "r1")
        _start_mission(p, w)
        t0 = time.monotonic()
        p.procs["sim"].kill()
        assert _wait(lambda: any(e.get("type") == "plant_link" and e.get("alive") is False
                                 for e in w.events), 3)
        seen = time.monotonic() - t0
        assert _wait(lambda: bool(w.wheels) and w.wheels[-1][1].is_stop, 3)
        r = p.cmd("status", "--json")
        assert r.returncode == 0, r.stderr
        st = json.loads(r.stdout)["data"]
        assert st["link_ok"] is False
        assert st["safe_stop"], st
        print(f"\nplant killed: runtime saw it after ≤{seen * 1e3:.0f} ms; "
              f"safe_stop={st['safe_stop']!r}")


@pytest.mark.parametrize("name", ["paper_right"])
def test_paper_scenario_over_zenoh(procs, name):
    """The paper's scenario in real time over Zenoh: target reached, no contact, no tumble."""
    scen = str(ROOT / "config" / "scenarios" / f"{name}.toml")
    p = procs(sim_args=["--scenario", scen], run_args=["--scenario", scen])
    from virgort.sim.scenario import load_scenario

    plan = load_scenario(scen).plans()[0]
    words = [f"{c}" for wp in plan.waypoints for c in (wp.x_m, wp.y_m)]
    with p.session() as s:
        w = Watch(s, "r1")
        assert _wait(lambda: any(a for _, a in w.runtime_alive), 15)
        _ready(p)
        t0 = time.monotonic()
        r = p.cmd("waypoints", *words)
        assert r.returncode == 0, r.stdout + r.stderr
        r = p.cmd("wait-idle", "--timeout", "60", timeout=90)
        took = time.monotonic() - t0
        assert r.returncode == 0, r.stdout + r.stderr
        avoid = [e for e in w.events if e.get("type") == "transition"
                 and e.get("intermediate")]
        p.procs["sim"].send_signal(signal.SIGTERM)
        _, err = p.procs["sim"].communicate(timeout=5)
    summary = json.loads(err.strip().splitlines()[-1].split("virgort sim: ", 1)[1])["r1"]
    print(f"\n{name} over Zenoh: reached in {took:.1f} s, contacts {summary['contacts']}, "
          f"tumbled {summary['tumbled']}, min clearance {summary['min_clearance_m']} m, "
          f"detours {len(avoid)}")
    assert summary["contacts"] == 0
    assert summary["tumbled"] is False
    # The obstacle was really met: a stop-turn-go detour happened, and the robot kept off it.
    assert len(avoid) >= 1, w.events
    assert summary["min_clearance_m"] is not None and summary["min_clearance_m"] > 0


def test_sim_serves_several_robots_and_exits_on_sigint():
    """One `virgort sim --robot a --robot b` serves both robots' keys; SIGINT → exit 0."""
    port = free_tcp_port()
    common = ["--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{port}"']
    proc = subprocess.Popen([sys.executable, "-m", "virgort", "sim", "--robot", "a",
                             "--robot", "b", *common], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        hub = f"tcp/127.0.0.1:{port}"
        with open_session(ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(hub,))) as s:
            wa, wb = Watch(s, "a"), Watch(s, "b")
            assert _wait(lambda: len(wa.poses) > 5 and len(wb.poses) > 5, 15)
            ya = wa.poses[-1][1].y
            yb = wb.poses[-1][1].y
            assert abs(ya - yb) > 0.1  # two distinct balls, side by side
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(5)
    assert rc == 0


def test_one_run_process_serves_several_robots(procs) -> None:
    """`virgort run --robot r1 --robot r2` runs both runtimes in one process: each answers
    its own commands and reaches its own target in its own lane; SIGTERM stops both and exits 0."""
    p = procs(robot="r1", sim_args=["--robot", "r2"], run_args=["--robot", "r2"])
    _ready(p, "r1")
    _ready(p, "r2")
    assert p.cmd("goto", "0.12", "0.0").returncode == 0
    other = subprocess.run(
        [sys.executable, "-m", "virgort", "cmd", "--robot", "r2", "goto", "0.12", "0.17",
         *p.common], cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert other.returncode == 0, other.stderr
    assert p.cmd("wait-idle", "--timeout", "40", timeout=60).returncode == 0
    done = subprocess.run(
        [sys.executable, "-m", "virgort", "cmd", "--robot", "r2", "wait-idle", "--timeout",
         "40", "--json", *p.common], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and json.loads(done.stdout)["state"] == "reached"
    run = p.procs["run"]
    run.send_signal(signal.SIGTERM)
    assert run.wait(timeout=5) == 0
    err = run.stderr.read() if run.stderr else ""
    assert "robot r1 up" in err and "robot r2 up" in err
