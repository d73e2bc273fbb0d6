"""The whole chain as on hardware, each part its own process: mock firmware (SimWorld) ↔
pty ↔ `virgort bridge` ↔ Zenoh (127.0.0.1, scouting off, a free port per test) ↔
`virgort run`, driven by `virgort cmd`. Missions complete through line faults in both
directions, a firmware reset and an unplugged port. Run with -s to see the figures."""

from __future__ import annotations

import contextlib
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import RELAX, ROOT, Watch, client_session, closing_all, ready, wait
from virgort.config import VirgoConfig
from virgort.transport import codec
from virgort.transport.keys import RobotKeys
from virgort.transport.session import free_tcp_port

pytestmark = [pytest.mark.hil, pytest.mark.zenoh]

class Chain:
    """Firmware, bridge and runtime for one robot on a private Zenoh endpoint."""

    def __init__(self, robot: str, fw_args: list[str], run_args: list[str] = ()):
        self.robot = robot
        self.port = free_tcp_port()
        self.common = ["--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{self.port}"']
        self.fw = subprocess.Popen(
            [sys.executable, "-m", "hil.mock_firmware", *fw_args], cwd=ROOT,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.tty = self.fw.stdout.readline().strip()
        assert self.tty, self.fw.communicate(timeout=5)
        self.t_fw = time.monotonic()
        self.bridge = self._virgort("bridge", "--robot", robot, "--serial", self.tty)
        self.run = self._virgort("run", "--robot", robot, *RELAX, *run_args)
        self.fw_err = ""

    def _virgort(self, *argv: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "virgort", *argv, *self.common],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)

    def cmd(self, *words: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "virgort", "cmd", "--robot", self.robot, *words,
             *self.common], cwd=ROOT, capture_output=True, text=True, timeout=timeout)

    def status(self) -> dict:
        out = self.cmd("status", "--json")
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)["data"]

    def ready(self, timeout: float = 30.0) -> None:
        """Until the runtime would accept a goto (a goto while it is held, before the
        bridge's link is up, is refused rather than queued)."""
        ready(self, timeout=timeout)

    def session(self):
        return client_session(f"tcp/127.0.0.1:{self.port}")

    def stop_firmware(self) -> list[dict]:
        """SIGINT the firmware; its JSON events (the last is `exit`, with totals)."""
        if self.fw.poll() is None:
            self.fw.send_signal(signal.SIGINT)
        _, self.fw_err = self.fw.communicate(timeout=10)
        return [json.loads(x) for x in self.fw_err.splitlines() if x.startswith("{")]

    def close(self) -> None:
        for p in (self.run, self.bridge, self.fw):
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.send_signal(signal.SIGINT)
        for p in (self.run, self.bridge, self.fw):
            try:
                p.communicate(timeout=5)
            except (subprocess.TimeoutExpired, ValueError):
                p.kill()
                with contextlib.suppress(Exception):
                    p.communicate(timeout=5)


@pytest.fixture
def chain():
    with closing_all(Chain) as make:
        yield make


def _paper_variant(tmp_path: Path) -> Path:
    """paper_right.toml with the start moved 0.2 m along the run and 0.04 m/s cruise:
    same cube, same side, same avoidance, ~25 s instead of ~37 s."""
    text = (ROOT / "config/scenarios/paper_right.toml").read_text()
    text, n = re.subn(r"(?m)^x_m = 0\.0$", "x_m = 0.2", text, count=1)
    assert n == 1
    text = text.replace("cruise_speed_mps = 0.03", "cruise_speed_mps = 0.04")
    f = tmp_path / "paper_right_short.toml"
    f.write_text(text)
    return f


def _exit(events: list[dict]) -> dict:
    ex = [e for e in events if e["event"] == "exit"]
    assert ex, "firmware did not report its totals"
    return ex[-1]


def test_paper_scenario_through_faulty_serial_reaches_its_target(chain, tmp_path):
    """The paper's right-hand scenario run through the serial chain, with 1 % of frames
    corrupted and 1 % dropped in both directions, avoids the cube (CCW) and reaches its
    target with no contact; both sides count the CRC errors they caught."""
    scen = _paper_variant(tmp_path)
    faults = ["--corrupt-rate", "0.01", "--drop-rate", "0.01",
              "--rx-corrupt-rate", "0.01", "--rx-drop-rate", "0.01"]
    c = chain("hilp", ["--scenario", str(scen), *faults], ["--scenario", str(scen)])
    c.ready()
    out = c.cmd("goto", "0.8", "0.0")
    assert out.returncode == 0, out.stdout + out.stderr
    t_go = time.monotonic()
    idle = c.cmd("wait-idle", "--timeout", "60", "--json", timeout=70)
    t_done = time.monotonic()
    st = c.status()
    events = c.stop_firmware()
    assert idle.returncode == 0, idle.stdout + idle.stderr
    assert json.loads(idle.stdout)["state"] == "reached"
    robot = _exit(events)["robot"]
    assert robot["contacts"] == 0 and not robot["tumbled"]
    assert abs(robot["x_m"] - 0.8) < 0.05 and abs(robot["y_m"]) < 0.05
    assert robot["min_clearance_m"] > 0.0
    assert st["avoidance_events"] >= 1
    plant = st["plant"]
    assert plant["contact"] is False and plant["tumbled"] is False
    cnt = plant["counters"]
    assert cnt["crc_errors"] + cnt["framing_errors"] > 0 and cnt["lost_frames"] > 0
    assert cnt["fw_crc_errors"] + cnt["fw_framing_errors"] > 0
    ex = _exit(events)
    fps = ex["tx"]["frames"] / ex["elapsed_s"]
    print(f"\npaper_right (start 0.2 m, 0.04 m/s) reached in {t_done - t_go:.1f} s; "
          f"clearance {robot['min_clearance_m'] * 100:.2f} cm; firmware→host {fps:.0f} "
          f"frames/s; host caught {cnt['crc_errors']} CRC + {cnt['framing_errors']} framing "
          f"errors, lost {cnt['lost_frames']}; firmware caught {cnt['fw_crc_errors']} CRC + "
          f"{cnt['fw_framing_errors']} framing (injected {ex['rx_line']['corrupted']} "
          f"corrupt, {ex['rx_line']['dropped']} dropped of {ex['rx_line']['frames']})")


def test_corrupt_commands_are_counted_and_never_acted_on(chain):
    """With 10 % of bridge→firmware frames hit by a bit error, the firmware counts CRC
    errors, reports them on Zenoh, and only ever applies wheel targets the runtime sent:
    every target the firmware logs is one of the runtime's commands as they are on the
    wire (or the firmware's own zero)."""
    from virgort.serial.protocol import Wheels

    c = chain("hilc", ["--rx-corrupt-rate", "0.1", "--log-targets"])
    sent: list[tuple[float, float]] = []
    with c.session() as s:
        sub = s.declare_subscriber(RobotKeys("hilc").wheels, lambda smp: sent.append(
            (lambda w: (w.left, w.right))(codec.decode_wheels(smp.payload.to_bytes()))))
        # The subscription is live once it sees the runtime's idle keepalive.
        assert wait(lambda: bool(sent), 20), "no wheel commands seen on Zenoh"
        c.ready()
        out = c.cmd("goto", "0.1", "0.0")
        assert out.returncode == 0, out.stdout + out.stderr
        idle = c.cmd("wait-idle", "--timeout", "30", timeout=40)
        st = c.status()
        events = c.stop_firmware()
        sub.undeclare()
    assert idle.returncode == 0, idle.stdout + idle.stderr
    rx = _exit(events)["rx"]
    corrupted = _exit(events)["rx_line"]["corrupted"]
    assert corrupted > 10
    caught = sum(rx[k] for k in ("crc_errors", "framing_errors", "version_errors",
                                 "length_errors", "type_errors"))
    # Each damaged frame is at least one counted error, except a damaged first fragment
    # after the firmware starts, which is taken for a frame joined halfway.
    assert caught >= corrupted - 1
    assert st["plant"]["counters"]["fw_crc_errors"] > 0
    # What the bridge was given, as the firmware decodes it (10 µm/s steps on the wire).
    vmax = VirgoConfig().robot.max_wheel_speed_mps  # the firmware clamps to it
    wire = {(lambda m: (max(-vmax, min(vmax, m.left)), max(-vmax, min(vmax, m.right))))(
        Wheels.unpack(Wheels(a, b).pack())) for a, b in sent} | {(0.0, 0.0)}
    targets = [(e["left"], e["right"]) for e in events if e["event"] == "target"]
    assert len(targets) > 5 and any(a > 0.01 for a, _ in targets)
    strange = [t for t in targets if t not in wire]
    assert not strange, strange[:5]
    print(f"\n{corrupted} corrupted commands injected; firmware caught {rx['crc_errors']} "
          f"CRC + {rx['framing_errors']} framing errors; {len(targets)} target changes, "
          f"all among the {len(wire)} distinct commands the runtime sent")


def test_chain_recovers_after_a_firmware_reset(chain):
    """A firmware reset mid-mission stops the wheels; the bridge re-anchors odometry, the
    pose on Zenoh does not jump, and the goto still completes."""
    c = chain("hilr", ["--log-targets"])
    with c.session() as s:
        w = Watch(s, "hilr")
        c.ready()
        assert c.cmd("goto", "0.2", "0.0").returncode == 0
        assert wait(lambda: w.x() > 0.06, 20)
        c.fw.send_signal(signal.SIGUSR1)
        t_reset = time.monotonic()
        idle = c.cmd("wait-idle", "--timeout", "30", timeout=40)
        st = c.status()
        jump = w.max_jump_m()
        after = [t for t in w.mag if t > t_reset]
    events = c.stop_firmware()
    assert idle.returncode == 0, idle.stdout + idle.stderr
    boots = [i for i, e in enumerate(events) if e["event"] == "boot" and e.get("cause") == 2]
    assert boots
    # The reset stops the wheels: the next target the firmware logs is zero, at once, and
    # the robot was moving before it.
    before = [e for e in events[: boots[0]] if e["event"] == "target"]
    assert before and before[-1]["left"] > 0.01
    after_boot = next(e for e in events[boots[0]:] if e["event"] == "target")
    assert (after_boot["left"], after_boot["right"]) == (0.0, 0.0), after_boot
    assert after_boot["t"] - events[boots[0]]["t"] < 0.1
    robot = _exit(events)["robot"]
    assert abs(robot["x_m"] - 0.2) < 0.05
    assert st["plant"]["counters"]["firmware_resets"] == 1
    assert jump < 0.005
    assert after and after[0] - t_reset < 2.0  # generous: a loaded 2-core machine
    print(f"\nreset: mag again after {(after[0] - t_reset) * 1000:.0f} ms; largest pose "
          f"step {jump * 1000:.1f} mm; final x {robot['x_m']:.3f} m")


def test_chain_recovers_after_the_port_disappears(chain):
    """The port vanishes for 1.2 s mid-mission: the bridge reopens it, data flows on Zenoh
    again soon after the port is back, and the goto still completes."""
    c = chain("hild", ["--disconnect-for", "1.2"])  # not a multiple of the 0.5 s retry
    with c.session() as s:
        w = Watch(s, "hild")
        c.ready()
        assert c.cmd("goto", "0.2", "0.0").returncode == 0
        assert wait(lambda: w.x() > 0.06, 20)
        c.fw.send_signal(signal.SIGUSR2)
        idle = c.cmd("wait-idle", "--timeout", "30", timeout=40)
        st = c.status()
        mags = list(w.mag)
    events = c.stop_firmware()
    assert idle.returncode == 0, idle.stdout + idle.stderr
    back = [e["t"] for e in events if e["event"] == "reconnect"]
    gone = [e["t"] for e in events if e["event"] == "disconnect"]
    assert back and gone
    first = [t for t in mags if t > back[0]]
    assert first, "no data on Zenoh after the port came back"
    reconnect_s = first[0] - back[0]
    # Nothing can arrive while the port is away, except a sample written just before
    # it went and still in flight (pty → bridge → Zenoh → here; tens of ms on a loaded
    # machine, seen once in CI): the port is away 1.2 s, so 0.25 s of grace still fails
    # a bridge that invents data.
    gap = [t - gone[0] for t in mags if gone[0] + 0.25 < t < back[0]]
    assert not gap, gap
    # Retry every serial.reconnect_s = 0.5 s, plus the open (~0.6 s measured); generous
    # for a loaded 2-core machine.
    assert reconnect_s < 3.0
    assert st["plant"]["counters"]["reconnects"] == 1
    robot = _exit(events)["robot"]
    assert abs(robot["x_m"] - 0.2) < 0.05 and robot["contacts"] == 0
    print(f"\nport back → mag on Zenoh after {reconnect_s * 1000:.0f} ms; "
          f"final x {robot['x_m']:.3f} m")
