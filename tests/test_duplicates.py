"""A2/A8: one robot, one runtime, one plant. Real processes (and, for the race, two
runtimes on two Zenoh sessions in this process) on loopback: a second `virgort run` for
a robot refuses to start; two runtimes that start together both hold the robot until one
is gone; two plants for one robot hold it too."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time

import pytest

from tests.helpers import ROOT, Watch, client_session, start_mission, wait
from virgort.config import load_config
from virgort.runtime.clock import MonotonicClock
from virgort.runtime.runtime import Runtime
from virgort.transport import client
from virgort.transport.zenoh_plant import ZenohPlant

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def _status(p) -> dict:
    from virgort.cli.cmd import _call_retrying  # asks again while routes are forming

    with p.session() as s:
        return client.data_or_raise(_call_retrying(s, p.robot, "status", None, None, 15.0))


def test_second_runtime_for_one_robot_refuses_to_start(procs):
    p = procs()
    with p.session() as s:
        w = Watch(s, p.robot)
        assert wait(lambda: any(a for _, a in w.runtime_alive), 15), "runtime never came up"
        second = subprocess.run(
            [sys.executable, "-m", "virgort", "run", "--robot", p.robot, *p.common],
            cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert second.returncode == 2, second.stderr
    assert "robot r1 already has a runtime" in second.stderr
    assert "Traceback" not in second.stderr
    assert p.procs["run"].poll() is None, "the first runtime must keep running"


def test_two_runtimes_racing_both_hold_until_one_is_gone(procs):
    """The start-up check cannot catch two runtimes starting at the same instant: two
    ZenohPlants on two sessions stand in for them (the check skipped)."""
    p = procs()
    cfg = load_config(None, ["safety.sensor_max_age_s=0.3", "safety.pose_max_age_s=0.3",
                             "safety.wheels_max_age_s=0.3", "safety.recover_s=0.3"])
    hub = f"tcp/127.0.0.1:{p.port}"
    with p.session() as s:
        w = Watch(s, p.robot)
        start_mission(p, w)  # the process runtime drives the robot

        async def main() -> tuple[dict, dict, dict]:
            with client_session(hub) as sb:
                plant = ZenohPlant(sb, p.robot)
                rt = Runtime(cfg, plant, MonotonicClock())
                task = asyncio.create_task(rt.run())
                try:
                    t0 = time.monotonic()
                    while "conflict:runtime" not in (rt.safe_stop or ""):
                        assert time.monotonic() - t0 < 10, rt.status()
                        await asyncio.sleep(0.02)
                    # Both sides hold: this one and the process runtime.
                    t0 = time.monotonic()
                    while "conflict:runtime" not in str(
                            (await asyncio.to_thread(_status, p)).get("safe_stop")):
                        assert time.monotonic() - t0 < 10
                        await asyncio.sleep(0.05)
                    await asyncio.sleep(0.5)  # long enough to brake to zero
                    ours = rt.status()
                    theirs = await asyncio.to_thread(_status, p)
                finally:
                    rt.shutdown()
                    await task
                    plant.close()
            # This one is gone: the process runtime lifts its hold.
            t0 = time.monotonic()
            while True:
                after = await asyncio.to_thread(_status, p)
                if not after.get("conflicts"):
                    break
                assert time.monotonic() - t0 < 10, after
                await asyncio.sleep(0.1)
            return ours, theirs, after

        ours, theirs, after = asyncio.run(main())
        # The hold lifted, the mission carries on.
        assert wait(w.moving, 10), "robot never moved again"
    for st in (ours, theirs):
        assert "conflict:runtime" in str(st["safe_stop"]), st
        assert st["wheels"] == {"left_mps": 0.0, "right_mps": 0.0}, st
    assert after["conflicts"] == [], after


def test_two_plants_for_one_robot_hold_it(procs):
    p = procs()
    with p.session() as s:
        w = Watch(s, p.robot)
        assert wait(lambda: any(a for _, a in w.runtime_alive), 15)
        p.start("sim2", ["sim", "--robot", p.robot])
        t0 = time.monotonic()
        while "conflict:plant" not in str(_status(p).get("safe_stop")):
            assert time.monotonic() - t0 < 15, _status(p)
            time.sleep(0.1)
        r = p.cmd("goto", "0.5", "0.0")
        assert r.returncode == 2 and "held" in r.stdout + r.stderr, r.stdout + r.stderr
        time.sleep(1.0)
        assert not w.moving()
        st = _status(p)
        assert "plant" in st["conflicts"] and st["wheels"] == {"left_mps": 0.0,
                                                               "right_mps": 0.0}, st


# ---------------------------------------------------------------------------
# A6: --robot wins over a scenario's [set] robot_id; one process serves an id once

SETRID = '[[waypoints]]\nx_m = 0.3\ny_m = 0.0\n[set]\nrobot_id = "r2"\n'


def _first_lines(argv: list[str], want: list[str], tmp_path, timeout: float = 30.0) -> str:
    """Start `virgort ARGV`, wait until each of `want` is on its stderr, SIGINT it."""
    import os
    import signal

    log = tmp_path / f"err-{argv[0]}.log"
    with log.open("w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "virgort", *argv], cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=err, text=True)
        try:
            assert wait(lambda: all(w in log.read_text() for w in want)
                         or proc.poll() is not None, timeout)
        finally:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGINT)
            proc.wait(15)
    return log.read_text()


@pytest.mark.parametrize("robots", [["r1"], ["r1", "r3"]])
def test_run_robot_flag_wins_over_scenario_set(tmp_path, robots):
    from virgort.transport.session import free_tcp_port

    sc = tmp_path / "setrid2.toml"
    sc.write_text(SETRID)
    common = ["--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{free_tcp_port()}"']
    argv = ["run", *[w for r in robots for w in ("--robot", r)], "--scenario", str(sc),
            *common]
    err = _first_lines(argv, [f"robot {r} up" for r in robots], tmp_path)
    for r in robots:
        assert f"robot {r} up" in err, err
    assert "robot r2 up" not in err, err


def test_sim_robot_flag_wins_over_scenario_set(tmp_path):
    from virgort.transport.session import free_tcp_port

    sc = tmp_path / "setrid2.toml"
    sc.write_text(SETRID)
    common = ["--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{free_tcp_port()}"']
    err = _first_lines(["sim", "--robot", "r1", "--scenario", str(sc), *common],
                       ["serving"], tmp_path)
    assert "virgort sim: serving r1\n" in err, err


@pytest.mark.parametrize("cmd", ["run", "sim"])
def test_duplicate_robot_ids_refused(cmd):
    r = subprocess.run([sys.executable, "-m", "virgort", cmd, "--robot", "r1", "--robot",
                        "r1"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "r1 given twice" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
