"""Bad input on every entry point's command line: exit 2, one line naming the flag, field
or file, no traceback, and nothing started (no pty path, no `serving`, no run).

One row per case. `virgort …` rows run `python -m virgort`, `fw …` rows run
`python -m hil.mock_firmware`, both with the repository root as the working directory.
Placeholders: {garbage} 2 kB of random bytes, {bom} a file starting `\\xff\\xfe[robot]`,
{latin1} TOML text in Latin-1, {file} an existing plain file, {paper} a shipped scenario.
New cases are one more row.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT
from virgort.cli.common import ranged

PAPER = str(ROOT / "config" / "scenarios" / "paper_right.toml")
# Long-running commands (sim, bridge, firmware) must refuse at start-up: well inside this.
TIMEOUT_S = 60.0
# cmd rows must never leave loopback, even if the fix under test is missing.
LOOPBACK = ("--no-multicast-scouting", "--listen", "tcp/127.0.0.1:0", "--set",
            "zenoh.connect=[]")


def _cmd(*row: object) -> object:
    """A `virgort cmd` row: it may open a (loopback) Zenoh session."""
    return pytest.param(*row, marks=[pytest.mark.zenoh])


CASES = [
    # (argv, text the error line must contain)
    # -- virgort sim / run / router: start-up refusals
    ("virgort sim --duration -1", "--duration"),
    ("virgort sim --duration nan", "--duration"),
    ("virgort sim --duration inf", "--duration"),
    ("virgort sim --duration abc", "--duration"),
    ("virgort router --listen garbage --no-multicast-scouting", "listen"),
    ("virgort sim --listen garbage --no-multicast-scouting", "listen"),
    (["virgort", "sim", "--duration", b"\xff"], "--duration"),
    ("virgort run --robot a/b", "robot_id"),
    # -- virgort bridge
    ("virgort bridge --robot a/b --serial /dev/null", "robot_id"),
    (["virgort", "bridge", "--serial", ""], "--serial"),
    ("virgort bridge --baud 0 --serial /dev/null", "--baud"),
    ("virgort bridge --baud -5 --serial /dev/null", "--baud"),
    ("virgort bridge --baud 1 --serial /dev/null", "--baud"),
    ("virgort bridge --baud 9600.5 --serial /dev/null", "--baud"),
    # -- virgort scenario / batch / demo
    ("virgort scenario {paper} --plot {tmp}/x.txt", "--plot"),
    ("virgort scenario {paper} --plot /proc/virgort-x/x.png", "--plot"),
    ("virgort scenario {paper} --plot {tmp}", "--plot"),
    ("virgort batch {paper} --jobs -1", "--jobs"),
    ("virgort batch {paper} --jobs 100000", "--jobs"),
    ("virgort batch {paper} --runs 0", "--runs"),
    ("virgort batch {paper} --runs x", "--runs"),
    ("virgort demo --out {file}", "--out"),
    ("virgort demo --out /proc/virgort-x", "--out"),
    # -- virgort design
    ("virgort design optimize --max-separation-cm nan", "--max-separation-cm"),
    ("virgort design calibrate --separation-cm 0", "--separation-cm"),
    ("virgort design calibrate --seed -1", "--seed"),
    ("virgort design calibrate --noise-ut -1", "--noise-ut"),
    ("virgort design calibrate --samples 0", "--samples"),
    ("virgort design calibrate --samples 1e12", "--samples"),
    ("virgort design calibrate --misalignment-deg 30", "--misalignment-deg"),
    ("virgort design calibrate --plot {tmp}/x.txt", "--plot"),
    ("virgort design evaluate --magnet a --separation-cm 2 --plot {tmp}/x.txt", "--plot"),
    # -- python -m hil.mock_firmware
    ("fw --baud 0", "--baud"),
    ("fw --baud -9600", "--baud"),
    ("fw --baud 1", "--baud"),
    (["fw", "--baud", b"\xff\xfe"], "--baud"),
    ("fw --delay-ms -5", "--delay-ms"),
    ("fw --delay-ms 1e9", "--delay-ms"),
    ("fw --disconnect-after -1", "--disconnect-after"),
    ("fw --disconnect-for nan", "--disconnect-for"),
    ("fw --reset-after -1", "--reset-after"),
    ("fw --reset-after nan", "--reset-after"),
    ("fw --corrupt-rate 2", "--corrupt-rate"),
    ("fw --rx-drop-rate -0.1", "--rx-drop-rate"),
    ("fw --seed -1", "--seed"),
    ("fw --port /dev/null", "--port"),
    ("fw --port /nonexistent", "--port"),
    ("fw --port {file}", "--port"),
    ("fw --link /nonexistent/dir/tty", "--link"),
    ("fw --link {file}", "--link"),
    # -- files and overrides (read_toml, sim.seed range, scenario [set])
    ("virgort config check {garbage}", "garbage.toml"),
    ("virgort config check {bom}", "bom.toml"),
    ("virgort config check {latin1}", "latin1.toml"),
    ("virgort config show --config {garbage}", "garbage.toml"),
    ("virgort scenario {garbage}", "garbage.toml"),
    ("virgort batch {garbage} --runs 1", "garbage.toml"),
    ("virgort run --scenario {garbage}", "garbage.toml"),
    ("virgort sim --scenario {garbage}", "garbage.toml"),
    ("virgort sim --config {bom}", "bom.toml"),
    ("virgort design catalog --catalog {garbage}", "garbage.toml"),
    ("fw --config {garbage}", "garbage.toml"),
    ("fw --scenario {garbage}", "garbage.toml"),
    ("virgort scenario {paper} --set sim.seed=-1", "sim.seed"),
    ("virgort batch {paper} --runs 2 --seed -1", "seed"),
    # -- virgort cmd (these may open a loopback session: marked zenoh)
    _cmd(["virgort", "cmd", "--robot", "r1", "call", "GOTO", "--payload", "{{}}",
                   *LOOPBACK], "GOTO"),
    _cmd(["virgort", "cmd", "--robot", "r1", "call", "goto", "--payload",
                   b"\xff\xfe{", *LOOPBACK], "payload"),
    _cmd(["virgort", "cmd", "--robot", "", "status", *LOOPBACK], "robot"),
    _cmd(["virgort", "cmd", "--robot", "r1", "wait-idle", "--timeout", "-1",
                   *LOOPBACK], "timeout"),
]


def _id(row: object) -> str:
    if isinstance(row, str):
        return row
    words = [a.decode("utf-8", "backslashreplace") if isinstance(a, bytes) else a
             for a in row if a not in LOOPBACK]
    return " ".join(w if w else "''" for w in words)


def _ids(case: object) -> str:
    values = case.values if hasattr(case, "values") else case
    return _id(values[0])


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("bad")
    garbage = d / "garbage.toml"
    garbage.write_bytes(random.Random(7).randbytes(2048))
    bom = d / "bom.toml"
    bom.write_bytes(b"\xff\xfe[robot]\n")
    latin1 = d / "latin1.toml"
    latin1.write_bytes('robot_id = "r\u00e9"\n'.encode("latin-1"))
    plain = d / "plain"
    plain.write_text("not a folder\n")
    out = d / "out"
    out.mkdir()
    return {"garbage": str(garbage), "bom": str(bom), "latin1": str(latin1),
            "file": str(plain), "paper": PAPER, "tmp": str(out)}


def _argv(row: str | list, files: dict[str, str]) -> list[str | bytes]:
    words = row.split() if isinstance(row, str) else list(row)
    words = [w.format(**files) if isinstance(w, str) else w for w in words]
    head = {"virgort": ["-m", "virgort"], "fw": ["-m", "hil.mock_firmware"]}[words[0]]
    return [sys.executable, *head, *words[1:]]


@pytest.mark.slow  # ~65 interpreter start-ups: minutes on a loaded machine
@pytest.mark.parametrize(("row", "names"), CASES, ids=[_ids(c) for c in CASES])
def test_bad_input_is_refused_in_one_line(row, names, files) -> None:
    """Exit 2 at start-up, one short stderr line naming the culprit, no traceback."""
    argv = _argv(row, files)
    # A session of its own: if the refusal is missing, whatever it started (a batch's
    # worker pool) goes with it.
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        raw_out, raw_err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running after {TIMEOUT_S:.0f} s: not refused at start-up")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    err = raw_err.decode("utf-8", "replace")
    out = raw_out.decode("utf-8", "replace")
    assert "Traceback" not in err, err[-2000:]
    assert ".rs:" not in err, err[-2000:]  # Zenoh's Rust source paths are not for users
    assert proc.returncode == 2, (proc.returncode, err[-1000:])
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one error line, got:\n{err[-2000:]}"
    # `config check` answers a verdict, `invalid: …` (the README's documented form).
    assert names in lines[0] and ("error" in lines[0] or lines[0].startswith("invalid: ")), (
        lines[0])
    assert len(lines[0]) <= 400, lines[0]
    assert out == "", f"something ran before the refusal: {out[:500]}"
    gone = [k for k in ("garbage", "bom", "latin1", "file") if not Path(files[k]).is_file()]
    assert gone == [], f"bad input destroyed {gone}"


@pytest.mark.parametrize(
    ("kind", "lo", "hi", "lo_open", "text", "result"),
    [
        (float, 0, None, True, "0.5", 0.5),
        (float, 0, None, True, "0", "must be a finite number > 0 (got 0)"),
        (float, 0, None, False, "0", 0.0),
        (float, 0, None, False, "-1e-9", "must be a finite number ≥ 0 (got -1e-9)"),
        (float, 0, None, False, "nan", "must be a finite number ≥ 0 (got nan)"),
        (float, None, None, False, "inf", "must be a finite number (got inf)"),
        (float, None, None, False, "-inf", "must be a finite number (got -inf)"),
        (float, 0.0, 1.0, False, "1", 1.0),
        (float, 0.0, 1.0, False, "1.5", "must be a finite number in [0, 1] (got 1.5)"),
        (float, 0.0, 1.0, False, "x", "must be a finite number in [0, 1] (got 'x')"),
        (int, 300, 4_000_000, False, "300", 300),
        (int, 300, 4_000_000, False, "1", "must be an integer in [300, 4000000] (got 1)"),
        (int, 300, 4_000_000, False, "9600.0", "must be an integer in [300, 4000000] "
                                               "(got '9600.0')"),
        (int, 0, None, False, "-1", "must be an integer ≥ 0 (got -1)"),
    ],
)
def test_ranged_accepts_and_refuses(kind, lo, hi, lo_open, text, result) -> None:
    """The shared argparse type: a value in range comes back parsed; anything else is an
    ArgumentTypeError saying the rule and the value."""
    parse = ranged(kind, lo, hi, lo_open=lo_open)
    if isinstance(result, str):
        with pytest.raises(argparse.ArgumentTypeError) as exc:
            parse(text)
        assert str(exc.value) == result
    else:
        value = parse(text)
        assert value == result and type(value) is kind


@pytest.mark.slow
def test_the_error_line_reads_flag_then_rule_then_value() -> None:
    """The shared range helper's wording: `PROG: error: --flag: must be … (got VALUE)`."""
    r = subprocess.run([sys.executable, "-m", "virgort", "sim", "--duration", "-1"],
                       cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S)
    assert r.stderr == "virgort sim: error: --duration: must be a finite number > 0 (got -1)\n"
