"""Fleet commands: `virgort cmd --robot 'r*' estop` (or `--all`) reaches every matching
robot's runtime in one query and lists each reply; a robot whose runtime is alive but
does not answer is named, and the exit status says so. Real processes on loopback."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from tests.helpers import ROOT, Procs, ready
from virgort.transport import client
from virgort.transport.keys import RobotKeys, robot_chunk

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def _cmd(p: Procs, *words: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "virgort", "cmd", *words, *p.common],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)


@pytest.fixture
def two() -> Procs:
    p = Procs("r1", sim_args=["--robot", "r2"], run_args=["--robot", "r2"])
    yield p
    p.close()


def test_a_pattern_estops_every_matching_robot_in_one_command(two: Procs) -> None:
    p = two
    for rid in ("r1", "r2"):
        ready(p, rid)
    out = _cmd(p, "--robot", "r*", "--json", "estop")
    assert out.returncode == 0, out.stdout + out.stderr
    got = json.loads(out.stdout)
    assert set(got["robots"]) == {"r1", "r2"} and got["no_reply"] == []
    assert all(r["ok"] for r in got["robots"].values()), got
    with p.session() as s:
        for rid in ("r1", "r2"):
            st = client.data_or_raise(client.call(s, rid, "status", timeout_s=3.0))
            assert st["estop"] is True, (rid, st)
    # --all and status: one line per robot, each its own status
    status = _cmd(p, "--all", "status")
    assert status.returncode == 0, status.stdout + status.stderr
    lines = sorted(status.stdout.splitlines())
    assert [ln.split(":", 1)[0] for ln in lines] == ["r1", "r2"], lines
    assert all(json.loads(ln.split(": ", 1)[1])["estop"] for ln in lines)
    # a pattern that matches one of them reaches only that one
    reset = _cmd(p, "--robot", "*2", "--json", "reset")
    assert set(json.loads(reset.stdout)["robots"]) == {"r2"}, reset.stdout


def test_an_alive_robot_that_does_not_answer_is_named(two: Procs) -> None:
    p = two
    for rid in ("r1", "r2"):
        ready(p, rid)
    with p.session() as s:
        # r9 "has a runtime" (its token is alive) but no command server answers for it
        token = s.liveliness().declare_token(RobotKeys("r9").runtime_token("ghost"))
        # until another session sees it (under load the token takes a while to spread)
        with p.session() as other:
            deadline = time.monotonic() + 10
            while "r9" not in client.live_runtimes(other, robot_chunk("r*")):
                assert time.monotonic() < deadline, "the r9 token never became visible"
                time.sleep(0.1)
        out = _cmd(p, "--robot", "r*", "--timeout", "2", "estop")
        token.undeclare()
    assert out.returncode == 1, out.stdout + out.stderr
    assert "r9: no reply" in out.stdout, out.stdout
    assert "r1: {\"accepted\":\"estop\"}" in out.stdout, out.stdout
    assert "r2: {\"accepted\":\"estop\"}" in out.stdout, out.stdout


@pytest.mark.parametrize(("argv", "field"), [
    (["--robot", "r*", "goto", "1", "0"], "goes to one robot"),
    (["--robot", "r/1*", "estop"], "invalid robot pattern"),
    (["--robot", "r**", "estop"], "invalid robot pattern"),
    (["--robot", "r*", "--all", "estop"], "not both"),
])
def test_bad_fleet_requests_are_refused_in_one_line(argv: list[str], field: str) -> None:
    out = subprocess.run([sys.executable, "-m", "virgort", "cmd", *argv], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert field in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


@pytest.mark.zenoh
def test_robot_chunks() -> None:
    assert robot_chunk("r*") == "r$*"
    assert robot_chunk("*") == "*"
    assert robot_chunk("lab-*-a") == "lab-$*-a"
    for bad in ("r/1", "r**", "", "é*"):
        with pytest.raises(ValueError, match="invalid robot pattern"):
            robot_chunk(bad)
