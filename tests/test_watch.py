"""`virgort watch`: a robot's status, events and pose as they are published, a line each
(or JSON lines), from subscriptions only — so a `viewer` under the shipped access
control watches while its commands stay denied. Real processes on loopback."""

from __future__ import annotations

import contextlib
import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.helpers import ROOT, Procs, ready, wait
from virgort.transport.session import free_tcp_port

pytestmark = [pytest.mark.zenoh]

ZDIR = ROOT / "config" / "zenoh"
WATCH = [sys.executable, "-m", "virgort", "watch"]


class Lines:
    """A `virgort watch` process and its stdout lines, read as they come."""

    def __init__(self, *argv: str) -> None:
        self.proc = subprocess.Popen([*WATCH, *argv], cwd=ROOT, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def records(self) -> list[dict]:
        return [json.loads(ln) for ln in list(self.lines)]

    def of(self, stream: str) -> list[dict]:
        return [r for r in self.records() if r["stream"] == stream]

    def interrupt(self) -> tuple[int, str]:
        """SIGINT, as Ctrl-C does: its exit status and stderr."""
        self.proc.send_signal(signal.SIGINT)
        _, err = self.proc.communicate(timeout=15)
        self._reader.join(5)
        return self.proc.returncode, err

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        with contextlib.suppress(Exception):
            self.proc.communicate(timeout=5)


@pytest.mark.parametrize(("argv", "flag"), [
    (["--only", "status,nope"], "--only"),
    (["--only", ","], "--only"),
    (["--count", "0"], "--count"),
    (["--duration", "-1"], "--duration"),
    (["--duration", "0"], "--duration"),
    (["--pose-hz", "nan"], "--pose-hz"),
    (["--robot", "bad/id"], "--robot"),
    (["--robot", "r**"], "--robot"),
    (["--robot", "r*", "--all"], "--all"),
])
def test_bad_input_is_one_line_naming_the_flag(argv: list[str], flag: str) -> None:
    """Bad input: exit 2, one line on stderr naming the flag, nothing on stdout."""
    r = subprocess.run([*WATCH, *argv, "--connect", f"tcp/127.0.0.1:{free_tcp_port()}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert flag in r.stderr and r.stdout == "", r.stderr


@pytest.mark.slow
def test_json_lines_carry_status_events_and_every_pose(procs) -> None:
    """--json: status records, the estop event `cmd estop` causes (and the status that
    follows shows the latch), every pose (no thinning: ≥ 30 a second from a 100 Hz
    plant); each line parses; Ctrl-C ends it with exit 0 and no traceback."""
    p: Procs = procs()
    ready(p)
    w = Lines("--robot", "r1", "--json", *p.common)
    try:
        assert wait(lambda: w.of("status") and w.of("pose"), 20), (w.lines[-5:],)
        assert w.of("status")[-1]["data"]["estop"] is False
        n0, t0 = len(w.of("pose")), time.monotonic()
        r = p.cmd("estop")
        assert r.returncode == 0, r.stdout + r.stderr
        assert wait(lambda: any(e["data"]["kind"] == "estop" for e in w.of("events")), 10), \
            w.of("events")
        assert wait(lambda: w.of("status")[-1]["data"]["estop"] is True, 5)
        rate = (len(w.of("pose")) - n0) / (time.monotonic() - t0)
        assert rate >= 30, rate
        pose = w.of("pose")[-1]
        assert pose["robot"] == "r1" and all(math.isfinite(pose["data"][k])
                                             for k in ("x", "y", "yaw", "v"))
        seqs = [q["data"]["seq"] for q in w.of("pose")]
        assert seqs == sorted(seqs), "poses out of order"
        code, err = w.interrupt()
        assert code == 0 and "Traceback" not in err, err
        for ln in w.lines:  # every line is one JSON object naming robot and stream
            rec = json.loads(ln)
            assert set(rec) == {"robot", "stream", "data"} and rec["robot"] == "r1"
    finally:
        w.close()


@pytest.mark.slow
def test_human_lines_thin_poses_and_name_each_robot_of_a_pattern(procs) -> None:
    """Human form with `--robot 'r*'`: each line names its robot (both robots seen),
    poses are thinned to --pose-hz per robot, and --duration ends it (exit 0)."""
    p: Procs = procs("r1", sim_args=["--robot", "r2"], run_args=["--robot", "r2"])
    for rid in ("r1", "r2"):
        ready(p, rid)
    t0 = time.monotonic()
    r = subprocess.run([*WATCH, "--robot", "r*", "--pose-hz", "1", "--duration", "4",
                        *p.common], cwd=ROOT, capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    lines = r.stdout.splitlines()
    for rid in ("r1", "r2"):
        status = [ln for ln in lines if ln.startswith(f"{rid} status: ")]
        poses = [ln for ln in lines if ln.startswith(f"{rid} pose: ")]
        assert len(status) >= 5 and "estop no" in status[-1], lines[-10:]
        assert 2 <= len(poses) <= 5, poses  # 1 Hz for ~4 s, not the plant's 100 Hz
        assert " m, yaw " in poses[-1] and "°" in poses[-1]
    assert all(ln.split(" ", 1)[0] in ("r1", "r2") for ln in lines), lines[:5]
    assert took < 30


@pytest.mark.slow
def test_count_and_only_select_what_is_printed(procs) -> None:
    """--only pose --count 5: five pose lines, then exit 0 at once."""
    p: Procs = procs()
    ready(p)
    r = subprocess.run([*WATCH, "--only", "pose", "--count", "5", "--json", *p.common],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    recs = [json.loads(ln) for ln in r.stdout.splitlines()]
    assert len(recs) == 5 and {x["stream"] for x in recs} == {"pose"}, recs


def _listening(ep: str) -> bool:
    host, port = ep.removeprefix("tcp/").rsplit(":", 1)
    with socket.socket() as sock:
        return sock.connect_ex((host, int(port))) == 0


@pytest.mark.slow
def test_viewer_watches_through_the_secured_router_and_still_cannot_command() -> None:
    """Router with the shipped ACL; sim as plant, run as runtime. The viewer's watch sees
    status and poses, and the estop event once the operator sends one; the viewer's own
    `cmd status` and `cmd estop` get no reply (exit 2), and its estop did not latch."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    base = [sys.executable, "-m", "virgort"]

    def role(name: str) -> list[str]:
        return ["--zenoh-config", str(ZDIR / f"client-{name}.json5"), "--connect", ep]

    def cmd(who: str, *words: str, timeout: str = "3") -> subprocess.CompletedProcess:
        return subprocess.run([*base, "cmd", "--robot", "r1", *role(who), "--timeout",
                               timeout, *words], cwd=ROOT, capture_output=True, text=True,
                              timeout=60)

    procs = [subprocess.Popen([*base, "router", "--zenoh-config", str(ZDIR / "router.json5"),
                               "--listen", ep], cwd=ROOT, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)]
    w = None
    try:
        assert wait(lambda: _listening(ep), 15), "the router never listened"
        for name, who in (("sim", "plant"), ("run", "runtime")):
            procs.append(subprocess.Popen([*base, name, "--robot", "r1", *role(who)],
                                          cwd=ROOT, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.PIPE, text=True))
        w = Lines("--robot", "r1", "--json", *role("viewer"))
        assert wait(lambda: cmd("operator", "status").returncode == 0, 30), "no runtime"
        assert wait(lambda: w.of("status") and w.of("pose"), 15), (
            w.lines[-3:], w.proc.poll())
        for words in (("status",), ("estop",)):
            denied = cmd("viewer", *words, timeout="1.5")
            assert denied.returncode == 2 and "no reply" in denied.stderr, denied.stderr
        st = cmd("operator", "--json", "status")
        assert st.returncode == 0 and json.loads(st.stdout)["data"]["estop"] is False
        assert not any(e["data"]["kind"] == "estop" for e in w.of("events"))
        ok = cmd("operator", "estop")
        assert ok.returncode == 0, ok.stderr
        assert wait(lambda: any(e["data"]["kind"] == "estop" for e in w.of("events")), 10)
        assert wait(lambda: w.of("status")[-1]["data"]["estop"] is True, 5)
        code, err = w.interrupt()
        assert code == 0 and "Traceback" not in err, err
    finally:
        if w is not None:
            w.close()
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.communicate(timeout=10)


def test_readme_names_the_watch_command() -> None:
    """The README's command list describes `virgort watch`."""
    assert "virgort watch" in Path(ROOT / "README.md").read_text()
