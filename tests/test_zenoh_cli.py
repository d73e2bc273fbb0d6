"""`virgort sim`, `virgort run` and `virgort cmd` as separate processes on loopback:
missions complete, and killing, freezing or stopping either side ends in stopped wheels.
Each test prints the delays it measured (run pytest with -s to see them)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from tests.helpers import ROOT, Watch, client_session, free_tcp_port, ready, start_mission, wait

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def test_goto_then_wait_idle_reaches_target(procs):
    """`cmd goto` then `cmd wait-idle` exits 0 with the robot within the waypoint zone."""
    p = procs()
    with p.session() as s:
        w = Watch(s, "r1")
        assert wait(lambda: any(a for _, a in w.runtime_alive), 15)
        ready(p)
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
        start_mission(p, w)
        t0 = time.monotonic()
        p.procs["run"].send_signal(signal.SIGTERM)
        rc = p.procs["run"].wait(5)
        dt = time.monotonic() - t0
        assert rc == 0 and dt < 2.0
        assert wait(lambda: w.stopped_after(t0) is not None, 2)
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
        start_mission(p, w)
        t0 = time.monotonic()
        p.procs["run"].kill()
        assert wait(lambda: w.watchdog_stop_after(t0) is not None, 2)
        dt = w.watchdog_stop_after(t0)
        assert wait(lambda: any(not a for t, a in w.runtime_alive if t >= t0), 2)
        gone = next(t for t, a in w.runtime_alive if t >= t0 and not a) - t0
        assert wait(lambda: w.stopped_after(t0) is not None, 2)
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
        start_mission(p, w)
        t0 = time.monotonic()
        p.procs["run"].send_signal(signal.SIGSTOP)
        try:
            assert wait(lambda: w.watchdog_stop_after(t0) is not None, 2)
            assert wait(lambda: any(not a for t, a in w.runtime_alive if t >= t0), 3)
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
        start_mission(p, w)
        t0 = time.monotonic()
        p.procs["sim"].kill()
        assert wait(lambda: any(e.get("type") == "plant_link" and e.get("alive") is False
                                 for e in w.events), 3)
        seen = time.monotonic() - t0
        assert wait(lambda: bool(w.wheels) and w.wheels[-1][1].is_stop, 3)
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
        assert wait(lambda: any(a for _, a in w.runtime_alive), 15)
        ready(p)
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
        with client_session(hub) as s:
            wa, wb = Watch(s, "a"), Watch(s, "b")
            assert wait(lambda: len(wa.poses) > 5 and len(wb.poses) > 5, 15)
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
    ready(p, "r1")
    ready(p, "r2")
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
