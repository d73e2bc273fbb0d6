"""The README's and the docs' headline claims, each guarded by a test that fails when the
claim breaks (test audit 2026-12-16, §2): the plant's 200 ms watchdog pinned from both
sides, NaN/inf refused in every config field, the demo's printed numbers, a stale
controller output stopping the robot and the mission resuming, the detector's
false-alarm figure, and the ±90° sector's batch record.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import subprocess
import sys
import typing

import pytest
from pydantic import BaseModel

from tests.helpers import ROOT, client_session, wait
from virgort.config import VirgoConfig, load_config, with_overrides
from virgort.errors import ConfigError
from virgort.messages import WheelCommand
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.runtime.runtime import Runtime
from virgort.sim.plant import InProcessPlant, run_world
from virgort.sim.world import SimWorld

WATCHDOG_S = 0.2  # README: "stops its wheels by itself when commands stop for 200 ms"


# --------------------------------------------------------------------------- watchdog


@pytest.mark.parametrize("physics_hz", [None, 1000.0])
@pytest.mark.parametrize("speed", [0.03, 0.06])
def test_sim_watchdog_trips_200ms_after_the_last_command(physics_hz, speed) -> None:
    """On the virtual clock, the in-process plant commanded once: not tripped at
    t_last + 0.199 s, tripped (wheels heading for zero) by t_last + 0.2 s + one physics
    step (0.201 s at 1 kHz), and the wheels at rest by 0.2 + v/decel (+ a step), where
    decel is the motors' own below the stability speed and the watchdog's braking
    deceleration above it; no tumble either way."""
    over = {} if physics_hz is None else {"sim": {"physics_hz": physics_hz}}
    cfg = with_overrides(VirgoConfig(), over)  # sim.watchdog_s left at its default
    sim = cfg.sim
    dt = 1.0 / sim.physics_hz

    async def main():
        clock = LoopClock()
        world = SimWorld(cfg, [], seed=1)
        robot = world.add_robot("r1", 0.0, 0.0, 0.0)
        plant = InProcessPlant(world, "r1", clock, steps_world=False)
        task = asyncio.create_task(run_world(world, clock))
        # Keep commanding at 50 Hz for 1 s (up to speed), then stop at t_last.
        t = 0.0
        while t < 1.0:
            plant.command_wheels(WheelCommand(clock.now(), 0, speed, speed))
            t += 0.02
            await clock.sleep_until(t)
        t_last = world.robots["r1"].cmd_t

        async def at(when: float) -> None:
            # The world steps lazily (when a sample falls due): catch it up to `when`.
            await clock.sleep_until(when)
            world.advance_to(when)

        await at(t_last)
        assert robot.v == pytest.approx(speed)
        await at(t_last + WATCHDOG_S - 0.001)
        early = (robot.watchdog_stopped, robot.left, robot.v)
        await at(t_last + WATCHDOG_S + dt + 1e-6)
        tripped = (robot.watchdog_stopped, robot.left, robot.watchdog_trips)
        decel = sim.watchdog_decel_mps2 if speed > sim.tumble_speed_mps else sim.motor_accel_mps2
        await at(t_last + WATCHDOG_S + speed / decel + 2 * dt)
        rest = (robot.v, robot.left, robot.right, robot.tumbled)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        return early, tripped, rest

    early, tripped, rest = run_virtual(main())
    assert early == (False, pytest.approx(speed), pytest.approx(speed)), early
    stopped, left, trips = tripped
    assert stopped and trips == 1, tripped
    assert left < speed  # the wheel target is zero: already ramping down
    assert rest == (0.0, 0.0, 0.0, False), rest


@pytest.mark.zenoh
@pytest.mark.slow
def test_sim_process_watchdog_200ms_by_the_plants_own_clock() -> None:
    """`virgort sim` over Zenoh, commanded by this test then left alone: its watchdog
    trips at least 200 ms and at most ~300 ms after the last command arrived, measured
    on the plant's own timestamps (its status, at 100 Hz, counts the commands), not a
    cross-process wall clock."""
    import zenoh  # noqa: F401  (the marker's dependency)

    from virgort.transport import codec
    from virgort.transport.keys import RobotKeys
    from virgort.transport.session import free_tcp_port

    port = free_tcp_port()
    hub = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "virgort", "sim", "--robot", "r1", "--set",
         f'zenoh.discovery_endpoint="{hub}"', "--set", "sim.status_hz=100"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    status: list = []
    try:
        with client_session(hub) as s:
            keys = RobotKeys("r1")
            s.declare_subscriber(keys.plant_status, lambda smp: status.append(
                codec.decode_plant_status(smp.payload.to_bytes())))
            pub = s.declare_publisher(keys.wheels)
            wait(lambda: bool(status), 20)
            assert status, "the sim never published its status"
            sent = 0
            # Command until the plant has counted at least 20 of our commands (the route
            # is proven by the plant's own counter, not by a sleep).
            import time

            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                sent += 1
                pub.put(codec.encode_wheels(WheelCommand(0.0, sent, 0.02, 0.02, "test")))
                time.sleep(0.02)
                if status[-1].counters.get("commands", 0) >= 20:
                    break
            final = sent
            assert wait(lambda: any(st.watchdog_stopped for st in status), 5), \
                "the watchdog never tripped"
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
    counted = [st for st in status if not st.watchdog_stopped]
    n_last = max(st.counters["commands"] for st in status)
    assert n_last <= final
    # The last command arrived after the last status that had not counted it yet
    # (t_before) and no later than the first that had (t_after).
    t_before = max(st.t for st in counted if st.counters["commands"] < n_last)
    t_after = min(st.t for st in status if st.counters["commands"] == n_last)
    t_trip = min(st.t for st in status if st.watchdog_stopped)
    lo, hi = t_trip - t_after, t_trip - t_before
    print(f"\nsim watchdog: tripped {lo * 1e3:.0f}–{hi * 1e3:.0f} ms after the last command "
          f"(plant clock)")
    assert hi >= WATCHDOG_S  # not before 200 ms
    assert lo <= WATCHDOG_S + 0.1  # and not much later (generous: a loaded 2-core box)


# --------------------------------------------------------------------------- NaN / inf


def _float_fields(model: type[BaseModel], prefix: str = "") -> list[tuple[str, object, int]]:
    """Every float field of the config models, recursively: (dotted key, default, width)
    with width 0 for a scalar and n for a tuple of n floats."""
    out: list[tuple[str, object, int]] = []
    for name, info in model.model_fields.items():
        key = f"{prefix}{name}"
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out.extend(_float_fields(ann, key + "."))
            continue
        options = typing.get_args(ann) if typing.get_origin(ann) in (typing.Union,
                                                                     type(int | None)) else (ann,)
        for opt in options:
            if opt is float:
                out.append((key, info.default, 0))
                break
            if typing.get_origin(opt) is tuple:
                args = typing.get_args(opt)
                if args and all(a is float for a in args if a is not Ellipsis):
                    width = len(args) if Ellipsis not in args else 2
                    out.append((key, info.default, width))
                    break
    return out


FLOAT_FIELDS = _float_fields(VirgoConfig)
BAD = ("nan", "inf", "-inf")


def _cases() -> list[tuple[str, str]]:
    """(dotted key, TOML value) for every float field × {nan, inf, -inf}; in a tuple,
    each position in turn (the others at their default or 1.0)."""
    cases = []
    for key, default, width in FLOAT_FIELDS:
        for bad in BAD:
            if width == 0:
                cases.append((key, bad))
                continue
            base = list(default) if isinstance(default, tuple) else [1.0] * width
            for i in range(width):
                vals = [repr(float(v)) for v in base]
                vals[i] = bad
                cases.append((key, "[" + ", ".join(vals) + "]"))
    return cases


def test_the_field_walk_finds_the_known_float_fields() -> None:
    """The walk is not vacuous: it finds scalars and tuples in every section."""
    keys = {k for k, _, _ in FLOAT_FIELDS}
    sections = {k.split(".")[0] for k in keys}
    assert {"robot", "magnets", "detector", "rates", "controller", "avoidance", "drivetrain",
            "safety", "sim", "commands", "serial"} <= sections
    assert {"sim.watchdog_s", "magnets.sensor_offset_m", "sim.earth_field_ut",
            "detector.earth_prior_ut", "safety.target_max_age_s"} <= keys
    assert len(FLOAT_FIELDS) > 60


def _refused(load, key: str) -> str | None:
    """None if `load()` raised a ConfigError naming `key`, else what went wrong."""
    try:
        load()
    except ConfigError as exc:
        field = exc.field or ""
        if field == key or field.startswith(key + "."):
            return None
        return f"refused but names {field!r}: {exc}"
    return "accepted"


def test_nan_and_inf_refused_in_every_config_field_of_a_file(tmp_path) -> None:
    """Every float (and tuple-of-float) field of VirgoConfig, walked from the models,
    refuses nan, inf and -inf in a config file, naming the field (so a new field or
    section without the check is caught)."""
    bad: list[str] = []
    f = tmp_path / "bad.toml"
    cases = _cases()
    for key, value in cases:
        section, name = key.rsplit(".", 1)
        f.write_text(f"[{section}]\n{name} = {value}\n")
        why = _refused(lambda: load_config(f), key)
        if why:
            bad.append(f"{key} = {value}: {why}")
    assert not bad, f"{len(bad)} of {len(cases)}: " + "; ".join(bad[:10])


def test_nan_and_inf_refused_in_every_config_field_by_set() -> None:
    """The same cases as `--set section.key=value` (parsed as the CLI parses it)."""
    bad: list[str] = []
    cases = _cases()
    for key, value in cases:
        why = _refused(lambda k=key, v=value: load_config(None, [f"{k}={v}"]), key)
        if why:
            bad.append(f"--set {key}={value}: {why}")
    assert not bad, f"{len(bad)} of {len(cases)}: " + "; ".join(bad[:10])


def test_nan_refused_through_the_cli(tmp_path) -> None:
    """Through the real CLI: `config check` on a file with an infinity and `config show
    --set …=nan` exit 2 with one line naming the field and no traceback."""
    f = tmp_path / "inf.toml"
    f.write_text("[sim]\nearth_field_ut = [30.0, inf, -40.0]\n")
    run = [sys.executable, "-m", "virgort", "config"]
    res = subprocess.run([*run, "check", str(f)], capture_output=True, text=True)
    assert res.returncode == 2 and "sim.earth_field_ut" in res.stderr and str(f) in res.stderr
    res2 = subprocess.run([*run, "show", "--set", "safety.recover_s=nan"],
                          capture_output=True, text=True)
    assert res2.returncode == 2 and "safety.recover_s" in res2.stderr
    for r in (res, res2):
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


# --------------------------------------------------------------------------- demo numbers


def _readme_demo() -> tuple[list[list[str]], list[str]]:
    """The Quick start's demo output in README.md: table rows and the sentence lines."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```\n((?:running [^\n]*\n)*scenario .*?)```", text, re.S)
    assert block, "README.md: no demo output block"
    lines = [ln for ln in block.group(1).splitlines() if ln.strip()]
    rows = [ln.split() for ln in lines if re.match(r"^paper_\w+\s+(yes|no)\s", ln)]
    sentences = [ln for ln in lines if re.match(r"^paper_\w+: ", ln)]
    return rows, sentences


@pytest.mark.slow
def test_demo_prints_the_readme_numbers(tmp_path) -> None:
    """`virgort demo` prints exactly the README's table (all but the machine-dependent
    `x RT` column) and sentences, and its JSON carries the same numbers."""
    rows, sentences = _readme_demo()
    assert len(rows) == 2 and len(sentences) == 2
    res = subprocess.run([sys.executable, "-m", "virgort", "demo", "--out", str(tmp_path)],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    out = res.stdout.splitlines()
    got_rows = {ln.split()[0]: ln.split() for ln in out if re.match(r"^paper_\w+\s+(yes|no)\s",
                                                                       ln)}
    for row in rows:
        assert got_rows[row[0]][:-1] == row[:-1], (got_rows[row[0]], row)
    for line in sentences:
        assert line in out, (line, out)
    # The JSON summaries: clearance, sim time, α and detection time as printed.
    for row, line in zip(rows, sentences, strict=True):
        name = row[0]
        summary = json.loads((tmp_path / f"{name}.json").read_text())
        assert f"{summary['min_clearance_cm']:.2f}" == row[4]
        assert f"{summary['sim_time_s']:.1f}" == row[8]
        m = re.search(r"obstacle at ([+\-−]?[\d.]+)° .* at t = ([\d.]+) s", line)
        assert m, line
        ev = summary["avoidance_events"][0]
        assert float(m.group(1).replace("−", "-")) == pytest.approx(ev["alpha_deg"], abs=0.05)
        assert float(m.group(2)) == pytest.approx(ev["t_s"], abs=0.005)
        assert ev["turn"] == row[6]


# --------------------------------------------------------------------------- stale controller


class StallingRuntime(Runtime):
    """The real runtime whose controller step is skipped between two times (test-only:
    stands for a controller that hangs; what is under test is the drivetrain's and the
    safety logic's reaction)."""

    stall: tuple[float, float] = (math.inf, math.inf)

    def _controller_tick(self, now: float) -> None:
        if self.stall[0] <= now < self.stall[1]:
            return
        super()._controller_tick(now)


def test_stale_controller_output_stops_the_robot_and_the_mission_resumes() -> None:
    """A controller whose output stops coming for 2 s mid-motion: within
    `safety.wheels_max_age_s` (+ a drivetrain period) the drivetrain commands a stop
    named after the stale controller and the robot comes to rest without tumbling; the
    safety logic reports a safe stop; once the controller is back, the mission resumes
    no sooner than `safety.recover_s` later and reaches its target."""
    cfg = load_config()
    stall = (4.0, 6.0)
    period = 1.0 / cfg.rates.drivetrain_hz

    async def main():
        clock = LoopClock()
        world = SimWorld(cfg, [], seed=3)
        robot = world.add_robot("r1", 0.0, 0.0, 0.0)
        commands: list[WheelCommand] = []
        plant = InProcessPlant(world, "r1", clock)
        inner = plant.command_wheels
        plant.command_wheels = lambda c: (commands.append(c), inner(c))[1]  # type: ignore
        rt = StallingRuntime(cfg, plant, clock)
        rt.stall = stall
        rt.goto(0.6, 0.0)
        task = asyncio.create_task(rt.run())
        speeds: list[tuple[float, float]] = []
        while clock.now() < 60.0 and not (rt.mission_state != "active" and clock.now() > 1):
            await clock.sleep(0.01)
            speeds.append((clock.now(), robot.v))
        rt.shutdown()
        await task
        return robot, rt, commands, speeds

    robot, rt, commands, speeds = run_virtual(main())
    stale_cmds = [c for c in commands if "controller" in c.reason and c.t >= stall[0]]
    assert stale_cmds, {c.reason for c in commands}
    t_stop = stale_cmds[0].t
    age = cfg.safety.wheels_max_age_s
    assert stall[0] + age - 1e-9 <= t_stop <= stall[0] + age + 2 * period + 1e-9
    # At rest (and no tumble) while stalled.
    assert all(abs(v) < 1e-6 for t, v in speeds if t_stop + 0.2 <= t < stall[1])
    assert not robot.tumbled
    events = list(rt.events)
    safe = [e for e in events if e["type"] == "safe_stop" and "controller" in e["reason"]]
    rec = [e for e in events if e["type"] == "recovered"]
    assert safe and rec, events
    assert stall[0] <= safe[0]["t_s"] <= stall[1] + 0.1
    assert rec[0]["t_s"] >= stall[1] + cfg.safety.recover_s - 0.05
    assert rec[0]["t_s"] <= stall[1] + cfg.safety.recover_s + 0.2
    # Moving again only after the recovery, and the mission ends reached.
    moving_again = next(t for t, v in speeds if t > stall[1] and abs(v) > 0.005)
    assert moving_again >= rec[0]["t_s"]
    assert rt.mission_state == "reached" and robot.contacts == 0
    print(f"\nstale controller at {stall[0]} s: stop commanded at {t_stop:.2f} s, safe stop "
          f"{safe[0]['t_s']} s, recovered {rec[0]['t_s']} s, moving again {moving_again:.2f} s")


# --------------------------------------------------------------------------- ±90° sector


SECTOR_SEED, SECTOR_RUNS = 7, 6  # run 3 of seed 7 is a grazing box that ±60° misses


def _sector_batch(sector_deg: float) -> list:
    """The batch's own placements (as `virgort batch paper_right.toml --seed 7` makes
    them with the default ±90° sector), each run with the detector's frontal sector at
    `sector_deg`: the same boxes for both sectors."""
    import numpy as np

    from virgort.harness import run_scenario, scenario_config
    from virgort.sim.scenario import load_scenario, randomize

    base = load_scenario(ROOT / "config" / "scenarios" / "paper_right.toml")
    cfg = scenario_config(base)
    rng = np.random.default_rng(SECTOR_SEED)
    results = []
    for i in range(SECTOR_RUNS):
        variant = randomize(base, rng, sector_deg=90.0, shell_radius_m=cfg.robot.shell_radius_m)
        vcfg = with_overrides(variant.config(cfg), [f"detector.frontal_sector_deg={sector_deg}"])
        results.append(run_scenario(variant, vcfg, name=f"run{i}"))
    return results


@pytest.mark.slow
def test_frontal_sector_90_avoids_the_boxes_that_60_side_swipes() -> None:
    """README: with ±90° every random placement is avoided, with ±60° a box met at a
    grazing angle is side-swiped. On a fixed set of the batch's placements: ±90° (the
    default) succeeds in every run with no contact; the same boxes with ±60° do not."""
    assert VirgoConfig().detector.frontal_sector_deg == 90.0
    wide = _sector_batch(90.0)
    summaries = [r.summary() for r in wide]
    success_rate = sum(r.success for r in wide) / len(wide)
    contact_rate = sum(s["contacts"] > 0 for s in summaries) / len(wide)
    assert success_rate == 1.0 and contact_rate == 0.0, summaries
    assert all(s["avoidance_events"] for s in summaries)  # every box was met and avoided
    narrow = _sector_batch(60.0)
    assert sum(r.success for r in narrow) < len(narrow), "±60° should side-swipe one"
    assert any(r.summary()["contacts"] > 0 for r in narrow)


# --------------------------------------------------------------------------- detector


@pytest.mark.slow
@pytest.mark.parametrize("noise_ut", [3.0, 10.0])
def test_detector_no_false_alarm_on_the_documented_patrols(noise_ut: float) -> None:
    """docs/detector.md: no false alarm in 10-minute obstacle-free patrols with turns,
    seeds 1–5, at 3 and 10 µT noise (the figures `_figures()` prints)."""
    from tests.test_detector import default_detector, run_patrol

    alarms = {seed: run_patrol(default_detector(), seed, 10.0, noise_ut) for seed in range(1, 6)}
    assert alarms == dict.fromkeys(range(1, 6), 0), alarms


# --------------------------------------------------------------------------- commands


@pytest.mark.zenoh
def test_command_server_with_a_real_runtime_refuses_motion_while_estopped() -> None:
    """The command server in front of a real, running Runtime (in-process plant, real
    time): after `estop`, a `goto` answers `estopped` and starts no mission; after
    `reset` the same goto is accepted and the mission becomes active."""
    import threading
    import time

    from virgort.config import CommandsConfig
    from virgort.errors import CommandError
    from virgort.runtime.clock import MonotonicClock
    from virgort.transport import client
    from virgort.transport.commands import CommandServer
    from virgort.transport.session import free_tcp_port, loopback_pair, open_session

    cfg = load_config()
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    clock = MonotonicClock()
    world = SimWorld(cfg, [], seed=1)
    world.add_robot("r1", 0.0, 0.0, 0.0)
    rt = Runtime(cfg, InProcessPlant(world, "r1", clock), clock)
    running = asyncio.run_coroutine_threadsafe(rt.run(), loop)
    a, b = loopback_pair(free_tcp_port())
    s_server, s_client = open_session(a), open_session(b)
    server = CommandServer(s_server, "r1", rt, CommandsConfig(), loop)

    def call(verb, body=None):
        return client.call(s_client, "r1", verb, body, timeout_s=2.0)

    def on_loop(fn):
        return asyncio.run_coroutine_threadsafe(_call_soon(fn), loop).result(5)

    try:
        rep = None
        deadline = time.monotonic() + 10
        while rep is None and time.monotonic() < deadline:  # the queryable's route
            try:
                rep = call("status")
            except CommandError:
                time.sleep(0.05)
        assert rep is not None and rep["ok"] and rep["data"]["estop"] is False
        assert call("estop")["ok"]
        assert on_loop(lambda: rt.status()["estop"]) is True
        mission_id = on_loop(lambda: rt.status()["mission"]["id"])
        refused = call("goto", {"x_m": 0.3, "y_m": 0.0})
        assert refused["ok"] is False and refused["error"]["code"] == "estopped", refused
        # The goto never reached the runtime's mission.
        assert on_loop(lambda: rt.status()["mission"]["id"]) == mission_id
        assert on_loop(lambda: rt.mission_state) == "idle"
        assert call("reset")["ok"]
        accepted = call("goto", {"x_m": 0.3, "y_m": 0.0})
        assert accepted["ok"], accepted
        deadline = time.monotonic() + 5
        while on_loop(lambda: rt.mission_state) != "active" and time.monotonic() < deadline:
            time.sleep(0.02)
        assert on_loop(lambda: rt.mission_state) == "active"
    finally:
        server.close()
        s_client.close()
        s_server.close()
        loop.call_soon_threadsafe(rt.shutdown)
        running.result(10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)
        loop.close()


async def _call_soon(fn):
    return fn()
