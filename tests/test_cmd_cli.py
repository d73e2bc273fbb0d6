"""`virgort cmd` as a user types it (A7, A13, A16, C4, C5): bad input is one line on
stderr and exit 2, never a traceback; good input against real `virgort sim` and
`virgort run` processes on loopback."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
import zenoh

from tests.helpers import ROOT, Procs, Watch, ready, wait
from virgort.transport import client
from virgort.transport.session import free_tcp_port

pytestmark = [pytest.mark.zenoh]


def _cmd(*words: str, port: int | None = None, stdin: bytes | None = None,
         env: dict | None = None) -> subprocess.CompletedProcess:
    port = port or free_tcp_port()
    argv = [os.fsencode(sys.executable), b"-m", b"virgort", b"cmd",
            *[w if isinstance(w, bytes) else w.encode() for w in words],
            b"--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{port}"'.encode()]
    return subprocess.run(argv, cwd=ROOT, capture_output=True, input=stdin, timeout=60,
                          env=env)


def _one_line_error(r: subprocess.CompletedProcess, *needles: str) -> str:
    err = r.stderr.decode(errors="replace")
    assert r.returncode == 2, (r.returncode, err, r.stdout)
    assert "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert "error" in err, err
    assert r.stdout == b"", r.stdout
    for n in needles:
        assert n in err, err
    return err


@pytest.mark.parametrize(("words", "needles"), [
    ((), ("usage: virgort cmd", "goto X Y")),
    (("GOTO", "1", "2"), ("unknown verb 'GOTO'",)),
    (("--robot", "r1", "call", "GOTO", "--payload", "{}"), ("invalid verb 'GOTO'",)),
    (("call", "go*", "--payload", "{}"), ("invalid verb 'go*'",)),
    (("call", "a/b", "--payload", "{}"), ("invalid verb 'a/b'",)),
    (("--robot", "", "status"), ("--robot", "invalid robot id ''")),
    (("wait-idle", "--timeout", "-1"), ("--timeout",)),
    (("wait-idle", "--timeout", "nan"), ("--timeout",)),
    (("wait-idle", "extra"), ("takes no arguments",)),
    (("status", "--payload", "{}"), ("only for `call`",)),
    (("goto", "1", "2", "--payload-file", "-"), ("only for `call`",)),
    (("status", "--mission", "3"), ("only for `wait-idle`",)),
    (("call", "goto", "--payload-file", "/nonexistent/p.json"), ("--payload-file",
                                                                "No such file")),
])
def test_bad_input_is_one_line_exit_2(words, needles):
    _one_line_error(_cmd(*words), *needles)


def test_wrong_password_says_authentication(tmp_path):
    """A client whose password the secured router refuses: the error names the
    authentication, not a Rust source file."""
    from tests.test_zenoh_security import _conf

    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = zenoh.open(_conf("router.json5", ep))
    try:
        text = (ROOT / "config/zenoh/client-operator.json5").read_text()
        bad = tmp_path / "client-bad.json5"
        bad.write_text(text.replace("operator-secret", "wrong-secret"))
        r = _cmd("--zenoh-config", str(bad), "--connect", ep, "status")
    finally:
        router.close()
    err = _one_line_error(r, "authentication")
    assert ".rs:" not in err, err


# ---------------------------------------------------------------------------
# Against a running robot


@pytest.fixture(scope="module")
def robot():
    p = Procs()
    try:
        with p.session() as s:
            w = Watch(s, p.robot)
            assert wait(lambda: any(a for _, a in w.runtime_alive), 20), "no runtime"
            assert wait(lambda: bool(w.poses), 20), "no plant"
        ready(p)
        yield p
    finally:
        p.close()


def test_non_utf8_payload_is_refused_and_raw_bytes_go_by_file(robot):
    """Bytes that are not UTF-8 in --payload: one line naming the flag; through
    --payload-file they are sent unchanged and the runtime refuses them cleanly."""
    _one_line_error(_cmd(b"call", b"goto", b"--payload", b"\xff\xfe{", port=robot.port),
                    "--payload", "not UTF-8")
    r = _cmd("call", "goto", "--payload-file", "-", port=robot.port, stdin=b"\xff\xfe{")
    assert r.returncode == 2 and b"Traceback" not in r.stderr, r
    reply = json.loads(r.stdout)
    assert reply["ok"] is False and reply["error"]["code"] == "bad_request", reply


def test_payload_file_from_stdin(robot):
    r = _cmd("call", "status", "--payload-file", "-", port=robot.port, stdin=b"{}")
    assert r.returncode == 0, r
    assert json.loads(r.stdout)["ok"] is True


def test_wait_idle_timeout_zero_is_one_check(robot):
    """--timeout 0 is zero (one status check), not the 60 s default."""
    go = _cmd("goto", "0.5", "0.0", port=robot.port)  # ~17 s of driving
    assert go.returncode == 0, go
    t0 = time.monotonic()
    r = _cmd("wait-idle", "--timeout", "0", port=robot.port)
    took = time.monotonic() - t0
    assert r.returncode == 2 and b"still active after 0 s" in r.stderr, r
    assert b"error" in r.stderr
    assert took < 10, took


def test_goto_reply_names_mission_and_wait_idle_waits_for_it(robot):
    r = _cmd("goto", "0.05", "0.0", port=robot.port)
    assert r.returncode == 0, r
    mission = json.loads(r.stdout)["mission"]
    assert isinstance(mission, int) and mission >= 1
    w = _cmd("wait-idle", "--mission", str(mission), "--timeout", "30", port=robot.port)
    assert w.returncode == 0, w
    assert json.loads(w.stdout)["mission"] == mission
    # A mission that is over and superseded: 1 at once, saying so.
    again = _cmd("goto", "0.0", "0.0", port=robot.port)
    assert again.returncode == 0, again
    old = _cmd("wait-idle", "--mission", str(mission), "--timeout", "30", port=robot.port)
    assert old.returncode == 1 and json.loads(old.stdout)["state"] == "superseded", old


def test_status_right_after_goto_shows_the_new_mission(robot):
    """A13 through a Python client: no CLI start-up to hide a stale "reached"."""
    from virgort.cli.cmd import _call_retrying, _wait_idle

    def call(verb, body=None):
        # Asked again while nobody answers: a fresh session's routes are still forming.
        return client.data_or_raise(_call_retrying(s, robot.robot, verb, body, None, 10.0))

    with robot.session() as s:
        first = call("goto", {"x_m": 0.02, "y_m": 0.0})
        assert _wait_idle(s, robot.robot, 30.0, 5.0, False, first["mission"]) == 0
        rep = call("goto", {"x_m": 0.06, "y_m": 0.0})
        st = call("status")
        assert st["mission"]["id"] == rep["mission"] == first["mission"] + 1
        assert st["mission"]["state"] == "active", st["mission"]
        # Plain wait-idle straight after the goto waits for the new mission.
        assert _wait_idle(s, robot.robot, 30.0, 5.0, False) == 0
        st = call("status")
        assert st["mission"]["id"] == rep["mission"] and st["mission"]["state"] == "reached"


def test_missing_certificate_is_named(tmp_path):
    text = (ROOT / "config/zenoh/client-tls-operator.json5").read_text()
    bad = tmp_path / "client-tls-bad.json5"
    bad.write_text(text.replace("config/zenoh/certs/", str(tmp_path / "nowhere") + "/"))
    r = _cmd("--zenoh-config", str(bad), "--connect", f"tls/127.0.0.1:{free_tcp_port()}",
             "status")
    err = _one_line_error(r, "TLS file(s) not found", "nowhere/ca.pem")
    assert ".rs:" not in err, err
