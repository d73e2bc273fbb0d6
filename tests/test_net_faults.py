"""Runtime <-> router <-> plant under a bad network (issue 15): real `virgort router`,
`virgort sim` and `virgort run` processes as Zenoh clients on loopback, the runtime's
link to the router through `tests/faultproxy.py`, a watcher on the sim's side.

Each test asserts its figure and prints it. Times are compared across processes on
the one CLOCK_MONOTONIC of the machine (a wheel command's `t` and an event's `t_s` are
the runtime's `time.monotonic()`; arrivals are the watcher's). The CI set is marked
`faults`; VIRGORT_FAULTS_LONG=1 adds the longer variants.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator

import pytest

from tests.faultnet import PAPER, Net, Observer, ep, log_times
from tests.faultproxy import FaultProxy
from tests.helpers import closing_all, ready, wait
from virgort.transport.session import free_tcp_port

pytestmark = [pytest.mark.faults, pytest.mark.zenoh, pytest.mark.slow]
LONG = os.environ.get("VIRGORT_FAULTS_LONG") == "1"
long_only = pytest.mark.skipif(not LONG, reason="set VIRGORT_FAULTS_LONG=1")

STILL_MPS = 0.002  # a pose slower than this is a robot standing still (noise is ~0)
WATCHDOG_S = 0.2  # sim.watchdog_s


@pytest.fixture
def net() -> Iterator[type[Net]]:
    with closing_all(Net) as make:
        yield make  # type: ignore[misc]


@pytest.fixture
def proxy_to() -> Iterator[type[FaultProxy]]:
    with closing_all(FaultProxy) as make:
        yield lambda port: make(port).__enter__()  # type: ignore[misc]


def up(n: Net, run_via: str, sim_args: tuple[str, ...] = (),
       run_args: tuple[str, ...] = ()) -> Observer:
    """sim and run started (sim straight to the hub's router, run via `run_via`), an
    observer on `n.hub`, and the runtime ready for a goto."""
    n.sim(n.hub, *sim_args)
    n.run(run_via, *run_args)
    w = n.observer()
    assert wait(lambda: any(a for _, a in w.runtime_alive), 20), n.log("run")
    ready(n, timeout=20)
    return w


def goto(n: Net, w: Observer, x: str = "0.6", y: str = "0.0") -> None:
    r = n.cmd("goto", x, y)
    assert r.returncode == 0, r.stdout + r.stderr
    assert wait(w.moving, 10), "robot never moved"


def events_of(w: Observer, kind: str, t0: float = 0.0) -> list[dict]:
    return [e for e in w.events if e.get("type") == kind and e.get("t_s", 0) >= t0]


def no_motion_between(w: Observer, t0: float, t1: float) -> list[tuple[float, float]]:
    """Poses that arrived in [t0, t1) with the robot moving (should be none)."""
    return [(round(t - t0, 3), p.v) for t, p in w.poses if t0 <= t < t1 and abs(p.v) > STILL_MPS]


def moving_wheels_between(w: Observer, t0: float, t1: float) -> list[tuple[float, str]]:
    return [(round(t - t0, 3), c.reason) for t, c in w.wheels
            if t0 <= t < t1 and not c.is_stop]


# --------------------------------------------------------------------------- delay


def paper_delay(n: Net, px: FaultProxy, w: Observer, delay: float, jitter: float) -> None:
    px.set(delay_s=delay, jitter_s=jitter)
    t_go = time.monotonic()
    r = n.cmd("goto", "0.8", "0.0")
    assert r.returncode == 0, r.stdout + r.stderr
    idle = n.cmd("wait-idle", "--timeout", "90", "--json", timeout=100)
    t_done = time.monotonic()
    assert idle.returncode == 0, idle.stdout + idle.stderr + n.log("run")[-2000:]
    assert json.loads(idle.stdout)["state"] == "reached"
    assert wait(lambda: w.status and w.status[-1][0] > t_done, 2)
    counters = w.status[-1][1].counters
    assert counters["contacts"] == 0 and counters["tumbles"] == 0, counters
    assert events_of(w, "transition", t_go), "the cube was never detected"
    # Detection to stop at the plant: the first brake or stop command after the goto,
    # from its decision at the runtime (the flagged sample's handling: the stop goes
    # out at once) to its arrival on the sim's side of the proxy.
    stops = [(t, c) for t, c in w.wheels if t > t_go and c.reason in ("brake", "stop")]
    assert stops, "no stop command for the cube"
    t_arr, first = stops[0]
    lag = t_arr - first.t
    bound = delay + jitter + 0.005
    poses = [p for t, p in w.poses if t > t_go]
    print(f"\npaper_right over {delay * 1e3:.0f} ± {jitter * 1e3:.0f} ms each way: reached "
          f"in {t_done - t_go:.1f} s, contacts {counters['contacts']}, final pose "
          f"({poses[-1].x:.3f}, {poses[-1].y:.3f}) m; detection → {first.reason} at the "
          f"plant {lag * 1e3:.1f} ms (bound {bound * 1e3:.0f} ms); proxy passed "
          f"{px.stats.bytes_up} B up, {px.stats.bytes_down} B down")
    assert lag <= bound, f"detection-to-stop {lag * 1e3:.1f} ms > {bound * 1e3:.0f} ms"
    assert lag >= delay - jitter - 0.001  # the delay really was on the path


def test_paper_scenario_over_a_20ms_jittery_link(net, proxy_to):
    """20 ms ± 10 ms each way between the runtime and the router: the paper's
    right-hand scenario is still reached with 0 contacts, and a detection's stop
    reaches the plant within the one-way delay (at most 30 ms) + 5 ms."""
    n = net()
    rport = free_tcp_port()
    n.router("router", rport)
    n.hub = ep(rport)
    px = proxy_to(rport)
    w = up(n, px.endpoint, ("--scenario", str(PAPER)), ("--scenario", str(PAPER)))
    paper_delay(n, px, w, 0.020, 0.010)


def test_a_150ms_link_holds_the_robot_in_stale_link_and_recovers(net, proxy_to):
    """150 ms each way: the runtime's commands are acknowledged by the plant only after
    > 300 ms (more than safety.link_max_age_s), so it holds the robot in the named
    safe stop `stale:link` (shown in its status); it resumes by itself when the delay
    goes away."""
    n = net()
    rport = free_tcp_port()
    n.router("router", rport)
    n.hub = ep(rport)
    px = proxy_to(rport)
    w = up(n, px.endpoint)
    goto(n, w)
    time.sleep(0.5)
    t0 = time.monotonic()
    px.set(delay_s=0.150)
    assert wait(lambda: any("stale:link" in (st.get("safe_stop") or "")
                            for st in w.runtime_since(t0)), 3), n.log("run")[-2000:]
    t_stale = next(t for t, st in w.runtime if t >= t0
                   and "stale:link" in (st.get("safe_stop") or ""))
    # the stop travels the delayed link too: wait for the plant to stand (bounded)
    assert wait(lambda: w.stopped_after(t0) is not None, 3), n.log("run")[-2000:]
    stopped = w.stopped_after(t0)
    assert stopped is not None and stopped < 1.5, stopped
    time.sleep(2.0)
    t_still = t0 + stopped + 0.05
    st = n.status()
    assert st["hold"] == "safe_stop:stale:link" and st["link_ok"] is False, st
    assert not events_of(w, "recovered", t0)  # held all along
    assert not no_motion_between(w, t_still, time.monotonic())
    px.set()
    t_clear = time.monotonic()
    assert wait(w.moving, 5), n.log("run")[-2000:]
    rec = events_of(w, "recovered", t_clear)
    assert rec, w.events[-5:]
    assert not no_motion_between(w, t_still, rec[0]["t_s"])
    st = n.status()
    assert st["hold"] is None and st["mission"]["state"] == "active", st
    print(f"\n150 ms each way: stale:link seen {t_stale - t0:.2f} s after the delay began, "
          f"robot still {stopped:.2f} s after; delay removed → recovered "
          f"{rec[0]['t_s'] - t_clear:.2f} s later (recover_s 1.0), moving again")


# --------------------------------------------------------------------------- black hole


def test_a_2s_black_hole_trips_the_plant_watchdog_and_both_recover(net, proxy_to):
    """Nothing passes between the runtime and the router for 2 s: the plant's watchdog
    stops the wheels within its 200 ms of the last command, the runtime reports the
    safe stop `stale:link`, and both recover without a restart: no motion before the
    runtime's `recovered`, then the mission goes on."""
    n = net()
    rport = free_tcp_port()
    n.router("router", rport)
    n.hub = ep(rport)
    px = proxy_to(rport)
    w = up(n, px.endpoint)
    goto(n, w)
    time.sleep(1.0)
    pids = {k: p.pid for k, p in n.procs.items()}
    t_hole = time.monotonic()
    px.black_hole(True)
    time.sleep(0.05)  # what was on its way when the hole opened
    passed = (px.stats.bytes_up, px.stats.bytes_down)
    time.sleep(1.95)
    assert (px.stats.bytes_up, px.stats.bytes_down) == passed  # nothing passed
    px.black_hole(False)
    t_open = time.monotonic()
    t_last = max(t for t, _ in w.wheels if t <= t_hole + 0.05)
    wd = w.watchdog_stop_after(t_hole)
    still = w.stopped_after(t_hole)
    assert wd is not None and still is not None
    wd_after_cmd = t_hole + wd - t_last  # both arrivals at the watcher
    # ...and by the plant's own stamp of the step that stopped it (physics at 200 Hz)
    wd_stamp = next(st.t for t, st in w.status if t >= t_hole and st.watchdog_stopped)
    assert WATCHDOG_S - 0.01 <= wd_stamp - t_last <= WATCHDOG_S + 0.015, wd_stamp - t_last
    assert wd_after_cmd <= WATCHDOG_S + 0.04, wd_after_cmd
    assert not no_motion_between(w, t_hole + still + 0.02, t_open)
    assert wait(w.moving, 8), n.log("run")[-2000:]
    rec = events_of(w, "recovered", t_open)
    assert rec, w.events[-5:]
    assert not no_motion_between(w, t_open, rec[0]["t_s"])
    assert not moving_wheels_between(w, t_open, rec[0]["t_s"])
    log = n.log("run")
    assert "safe stop: stale:link" in log, log[-2000:]
    assert {k: p.pid for k, p in n.procs.items()} == pids
    assert all(n.procs[k].poll() is None for k in ("router", "sim", "run"))
    st = n.status()
    assert st["hold"] is None and st["mission"]["state"] == "active", st
    print(f"\nblack hole 2 s: the plant's watchdog stopped the wheels "
          f"{(wd_stamp - t_last) * 1e3:.0f} ms after the last wheel command by its own "
          f"stamp ({wd_after_cmd * 1e3:.0f} ms as seen by the watcher; watchdog 200 ms), "
          f"pose still {still * 1e3:.0f} ms after the hole began; 0 bytes passed in the "
          f"hole; traffic back → recovered "
          f"{rec[0]['t_s'] - t_open:.2f} s later, same processes")


# --------------------------------------------------------------------------- routers


def restart_router(n: Net, name: str, port: int, *connect: str) -> float:
    n.kill(name)
    t_kill = time.monotonic()
    time.sleep(0.5)
    n.router(name + "-2", port, *connect)
    return t_kill


def survives_restart(n: Net, w: Observer, t_kill: float, what: str) -> None:
    """After a router restart: the plant's watchdog stopped the robot while nothing
    came, every process came back by itself, and the robot did not move before the
    runtime's `recovered` (what happened while the router was down is not seen: the
    watcher's way to the plant went with it; the plant's counters tell)."""
    trips0 = max((st.counters["watchdog_trips"] for t, st in w.status if t < t_kill),
                 default=0)
    assert wait(lambda: any(t > t_kill + 0.5 for t, _ in w.poses), 15), "no poses again"
    t_back, first = next((t, p) for t, p in w.poses if t > t_kill + 0.5)
    assert abs(first.v) <= STILL_MPS, first  # stood still when seen again
    assert wait(lambda: w.moving() and w.poses[-1][0] > t_back, 15), n.log("run")[-2000:]
    trips = max(st.counters["watchdog_trips"] for t, st in w.status if t > t_back)
    assert trips > trips0, (trips0, trips)
    rec = events_of(w, "recovered", t_kill)
    safe = events_of(w, "safe_stop", t_kill)
    assert rec, (w.events[-5:], n.log("run")[-2000:])
    moving = no_motion_between(w, t_back, rec[0]["t_s"])
    assert not moving, moving
    assert not moving_wheels_between(w, t_back, rec[0]["t_s"])
    for k in ("sim", "run"):
        assert n.procs[k].poll() is None, n.log(k)[-2000:]
    st = n.status()
    assert st["hold"] is None and st["mission"]["state"] == "active", st
    print(f"\n{what}: plant seen again {t_back - t_kill:.2f} s after the kill, standing "
          f"(watchdog trips {trips0} → {trips}); safe stop "
          f"{safe[0]['reason'] if safe else '(event lost with the router)'}; recovered "
          f"{rec[0]['t_s'] - t_kill:.2f} s after the kill ({rec[0]['t_s'] - t_back:.2f} s "
          f"after the plant was back), then moving; no motion before it")


def test_the_router_killed_and_restarted_is_survived(net):
    """The router SIGKILLed and a second router started on its port: sim, run and the
    watcher reconnect by themselves and the mission goes on, with no motion before
    the inputs are fresh again."""
    n = net()
    rport = free_tcp_port()
    n.router("router", rport)
    n.hub = ep(rport)
    w = up(n, n.hub)
    goto(n, w)
    time.sleep(0.5)
    t_kill = restart_router(n, "router", rport)
    survives_restart(n, w, t_kill, "router restarted")


def two_routers(n: Net, proxy_to: type[FaultProxy]) -> tuple[Observer, int, int, str]:
    """A robot-side router (sim, run) and an operator-side one (watcher, cmd) that
    connects to it through a 20 ms proxy (the operator's radio link)."""
    robot_port, op_port = free_tcp_port(), free_tcp_port()
    n.router("robot-router", robot_port)
    px = proxy_to(robot_port)
    px.set(delay_s=0.02)
    n.router("op-router", op_port, px.endpoint)
    n.hub = ep(op_port)
    n.sim(ep(robot_port))
    n.run(ep(robot_port))
    w = n.observer()
    assert wait(lambda: any(a for _, a in w.runtime_alive), 20), n.log("run")
    ready(n, timeout=20)
    return w, robot_port, op_port, px.endpoint


def test_two_linked_routers_carry_commands_and_survive_the_robot_router_restart(
        net, proxy_to):
    """Robot-side and operator-side routers linked: a goto from the operator side moves
    the robot and its poses and status come back across; the robot-side router killed
    and restarted is survived as with one router."""
    n = net()
    w, robot_port, _, _ = two_routers(n, proxy_to)
    goto(n, w)
    assert wait(lambda: w.runtime, 3)
    time.sleep(0.5)
    t_kill = restart_router(n, "robot-router", robot_port)
    survives_restart(n, w, t_kill, "robot-side router restarted (two routers)")


@long_only
def test_two_linked_routers_survive_the_operator_router_restart(net, proxy_to):
    """The operator-side router restarted: the robot side never notices (the mission
    goes on, no safe stop), and the operator's commands and telemetry come back."""
    n = net()
    w, _, op_port, link = two_routers(n, proxy_to)
    goto(n, w)
    time.sleep(0.5)
    t_kill = restart_router(n, "op-router", op_port, link)
    assert wait(lambda: any(t > t_kill + 1.0 for t, _ in w.poses), 15), "no poses again"
    assert w.moving()
    assert not events_of(w, "safe_stop", t_kill)
    st = n.status()
    assert st["hold"] is None and st["mission"]["state"] == "active", st
    print("\noperator-side router restarted: telemetry and commands back, robot side "
          "never stopped")


@long_only
def test_paper_scenario_over_a_50ms_link(net, proxy_to):
    """The long set: 50 ms ± 10 ms each way still reaches the paper scenario."""
    n = net()
    rport = free_tcp_port()
    n.router("router", rport)
    n.hub = ep(rport)
    px = proxy_to(rport)
    w = up(n, px.endpoint, ("--scenario", str(PAPER)), ("--scenario", str(PAPER)))
    paper_delay(n, px, w, 0.050, 0.010)


def test_commands_lost_one_way_are_seen_before_the_lease(net, proxy_to):
    """Only the runtime's way to the router is cut (samples still come): its commands go
    unacknowledged, so the runtime stops for `stale:link` within the link's age (0.25 s),
    well before Zenoh's 1 s lease would tell; the plant's watchdog has the wheels."""
    n = net()
    rport = free_tcp_port()
    n.router("router", rport)
    n.hub = ep(rport)
    px = proxy_to(rport)
    w = up(n, px.endpoint)
    goto(n, w)
    time.sleep(1.0)
    t_wall, t_hole = time.time(), time.monotonic()
    px.black_hole(True, "up")
    time.sleep(1.5)
    px.black_hole(False, "up")
    assert wait(lambda: events_of(w, "recovered", t_hole), 8), n.log("run")[-2000:]
    stops = [t - t_wall for t in log_times(n.log("run"), "safe stop: stale:link")
             if t >= t_wall - 0.002]
    wd = w.watchdog_stop_after(t_hole)
    assert stops, n.log("run")[-2000:]
    assert wd is not None and wd <= WATCHDOG_S + 0.04, wd
    print(f"\nup-only black hole 1.5 s: the runtime's stale:link stop "
          f"{stops[0] * 1e3:.0f} ms after the cut (link age 250 ms; lease 1000 ms), plant "
          f"watchdog {wd * 1e3:.0f} ms")
    assert stops[0] < 0.5, stops


def test_a_short_black_hole_releases_no_motion(net, proxy_to):
    """0.6 s of black hole, under the 1 s lease: the links survive and what the proxy
    held is delivered late, the runtime's commands of before its stale stop among it.
    The plant still does not move again before the runtime's `recovered`."""
    n = net()
    rport = free_tcp_port()
    n.router("router", rport)
    n.hub = ep(rport)
    px = proxy_to(rport)
    w = up(n, px.endpoint)
    goto(n, w)
    time.sleep(1.0)
    t_hole = time.monotonic()
    px.black_hole(True)
    time.sleep(0.6)
    px.black_hole(False)
    t_open = time.monotonic()
    assert wait(lambda: events_of(w, "recovered", t_hole), 8), n.log("run")[-2000:]
    t_rec = events_of(w, "recovered", t_hole)[0]["t_s"]
    late = [(round(t - t_open, 3), c.reason, round(c.left, 3)) for t, c in w.wheels
            if t_open <= t < t_rec and not c.is_stop]
    moving = no_motion_between(w, t_open + 0.05, t_rec)
    wd = w.watchdog_stop_after(t_hole)
    print(f"\nblack hole 0.6 s: watchdog {wd}; {len(late)} moving commands delivered late "
          f"after the hole: {late[:6]}; poses moving before recovered: {moving[:6]}")
    assert not moving, moving
    assert wait(w.moving, 5)
