"""E-stop under a status flood: `virgort sim` + `virgort run` on loopback, the robot
driving, another client sending `status` queries at ≥ 1000/s; then `estop`, timed from
our query to its `ok` reply and from that reply to the first zero wheel command on
`drive/wheels` (both stamped on our Zenoh callback threads), against the 100 ms limit.

`python -m bench.estop_flood --flood HUB ROBOT RATE SECONDS` is the flooding client
(its own process, so its Python does not compete with the measuring one for the GIL);
it prints its counts as JSON when done.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from typing import Any

import numpy as np
import zenoh

from bench.procs import BenchError, Fleet, call_retrying
from virgort.config import ZenohConfig
from virgort.transport import client, codec
from virgort.transport.keys import RobotKeys
from virgort.transport.session import open_session

LIMIT_S = 0.100  # A1: an estop under a flood is answered ok within 100 ms
FLOOD_HZ = 1000.0


def _session(hub: str) -> zenoh.Session:
    return open_session(ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(hub,),
                                    multicast_scouting=False))


def flood(hub: str, robot: str, rate_hz: float, seconds: float) -> dict[str, Any]:
    """Send `status` queries at `rate_hz` for `seconds` without waiting for replies."""
    key = RobotKeys(robot).cmd("status")
    counts: dict[str, int] = {}
    lock = threading.Lock()

    def on_reply(reply: zenoh.Reply) -> None:
        try:
            code = ("ok" if client.parse_reply(reply.ok.payload.to_bytes())["ok"] else
                    client.parse_reply(reply.ok.payload.to_bytes())["error"]["code"]
                    ) if reply.ok is not None else "zenoh_error"
        except Exception:  # the count is what matters here, not the reply
            code = "unparsed"
        with lock:
            counts[code] = counts.get(code, 0) + 1

    import signal

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())  # the bench is done: report
    session = _session(hub)
    try:
        period = 1.0 / rate_hz
        t0 = time.monotonic()
        sent = 0
        sys.stdout.write("flooding\n")
        sys.stdout.flush()
        while (now := time.monotonic()) - t0 < seconds and not stop.is_set():
            due = int((now - t0) * rate_hz) + 1  # catch up after a stall: rate, not gaps
            while sent < due:
                session.get(key, handler=on_reply, timeout=2.0)
                sent += 1
            time.sleep(period)
        elapsed = time.monotonic() - t0
        time.sleep(0.5)  # the last replies
        with lock:
            return {"sent": sent, "seconds": elapsed, "rate_hz": sent / elapsed,
                    "replies": dict(counts)}
    finally:
        session.close()


class Flooder:
    """The flooding client as a child process (see the module doc)."""

    def __init__(self, fleet: Fleet, robot: str, rate_hz: float, seconds: float) -> None:
        import subprocess

        self.child = fleet.start("flood", [
            sys.executable, "-m", "bench.estop_flood", "--flood", fleet.hub, robot,
            str(rate_hz), str(seconds)], stdout=subprocess.PIPE)

    def wait_started(self, timeout: float = 20.0) -> None:
        out = self.child.proc.stdout
        assert out is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = out.readline()
            if "flooding" in line:
                return
            if not line and self.child.proc.poll() is not None:
                raise BenchError(f"flooder exited: {self.child.stderr_text()[-2000:]}")
        raise BenchError("flooder never started")

    def result(self, timeout: float = 60.0) -> dict[str, Any]:
        """Stop the flood and return its counts."""
        self.child.proc.terminate()
        out, _ = self.child.proc.communicate(timeout=timeout)
        for line in reversed(out.splitlines()):
            if line.startswith("{"):
                return dict(json.loads(line))
        raise BenchError(f"flooder printed no result: {self.child.stderr_text()[-2000:]}")


class WheelWatch:
    """Every drive/wheels command of one robot, stamped on arrival (Zenoh's thread)."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.cmds: list[tuple[float, float, float, str]] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(RobotKeys(robot).wheels, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        t = time.monotonic()
        cmd = codec.decode_wheels(sample.payload.to_bytes())
        with self._lock:
            self.cmds.append((t, cmd.left, cmd.right, cmd.reason))

    def moving_since(self, t0: float) -> bool:
        with self._lock:
            return any(t >= t0 and abs(a) + abs(b) > 0.01 for t, a, b, _ in self.cmds)

    def first_zero_after(self, t0: float) -> float | None:
        with self._lock:
            return next((t for t, a, b, _ in self.cmds if t >= t0 and a == 0.0 and b == 0.0),
                        None)

    def first_reason_after(self, t0: float, reason: str) -> float | None:
        with self._lock:
            return next((t for t, _, _, r in self.cmds if t >= t0 and r == reason), None)

    def close(self) -> None:
        self._sub.undeclare()


def timed_call(session: zenoh.Session, robot: str, verb: str,
               timeout_s: float = 2.0) -> tuple[dict, float, float]:
    """One query: (reply, time sent, time its reply arrived)."""
    t0 = time.monotonic()
    got: list[tuple[float, bytes]] = []
    done = threading.Event()

    def on_reply(reply: zenoh.Reply) -> None:
        if reply.ok is not None and not got:
            got.append((time.monotonic(), reply.ok.payload.to_bytes()))
            done.set()

    session.get(RobotKeys(robot).cmd(verb), handler=on_reply, timeout=timeout_s)
    if not done.wait(timeout_s + 0.5):
        raise BenchError(f"no reply to {verb} in {timeout_s} s")
    t1, payload = got[0]
    return client.parse_reply(payload), t0, t1


def _wait(pred: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise BenchError(f"{what} after {timeout:.0f} s")
        time.sleep(0.005)


def measure(tries: int, robot: str = "r1", flood_hz: float = FLOOD_HZ,
            extra_run_args: tuple[str, ...] = ()) -> dict[str, Any]:
    """`tries` estops under a status flood; latencies in seconds, per try."""
    replies: list[float] = []
    to_zero: list[float | None] = []
    to_brake: list[float | None] = []
    codes: list[str] = []
    with Fleet() as fleet:
        fleet.sim([robot]).wait_for("serving", 30)
        run = fleet.runtime(robot, "--set", "safety.sensor_max_age_s=0.3",
                            "--set", "safety.pose_max_age_s=0.3",
                            "--set", "safety.wheels_max_age_s=0.3", *extra_run_args)
        run.wait_for("up", 30)
        session = _session(fleet.hub)
        watch = WheelWatch(session, robot)
        flooder: Flooder | None = None
        try:
            _wait(lambda: call_retrying(session, robot, "status").get("link_ok"), 15,
                  "no plant link")
            # Each try: drive, flood, estop, reset. The flood runs across all tries.
            flooder = Flooder(fleet, robot, flood_hz, seconds=30.0 + 5.0 * tries)
            flooder.wait_started()
            time.sleep(0.5)  # the flood is in full swing (the bucket long empty)
            for i in range(tries):
                t_go = time.monotonic()
                _goto_retrying(session, robot, 10.0, 0.3 * (i % 3 - 1))
                _wait(lambda t=t_go: watch.moving_since(t), 10, "robot never moved")
                time.sleep(0.3)
                reply, t0, t1 = timed_call(session, robot, "estop")
                ok = bool(reply.get("ok"))
                codes.append("ok" if ok else str((reply.get("error") or {}).get("code")))
                replies.append(t1 - t0)
                if ok:
                    _wait(lambda t=t0: watch.first_zero_after(t) is not None, 2,
                          "wheels never zero after estop")
                    tz = watch.first_zero_after(t0)
                    assert tz is not None
                    to_zero.append(tz - t1)  # negative: zero went out before the reply came
                    tb = watch.first_reason_after(t0, "estop")
                    to_brake.append(None if tb is None else tb - t1)
                else:
                    to_zero.append(None)
                    to_brake.append(None)
                _reset_retrying(session, robot)
            flood_res = flooder.result()
        finally:
            watch.close()
            session.close()
    return {"tries": tries, "reply_s": replies, "reply_to_zero_s": to_zero,
            "reply_to_first_estop_cmd_s": to_brake, "codes": codes,
            "flood": flood_res}


def _goto_retrying(session: zenoh.Session, robot: str, x: float, y: float) -> None:
    """goto past the flood's rate limit (ordinary verbs share the bucket with it)."""
    deadline = time.monotonic() + 20.0
    while True:
        rep = client.call(session, robot, "goto", {"x_m": x, "y_m": y}, timeout_s=2.0)
        if rep.get("ok"):
            return
        if time.monotonic() > deadline:
            raise BenchError(f"goto refused: {rep}")
        time.sleep(0.01)


def _reset_retrying(session: zenoh.Session, robot: str) -> None:
    deadline = time.monotonic() + 20.0
    while True:
        rep = client.call(session, robot, "reset", timeout_s=2.0)
        if rep.get("ok"):
            return
        if time.monotonic() > deadline:
            raise BenchError(f"reset refused: {rep}")
        time.sleep(0.01)


def _pct(xs: list[float]) -> dict[str, float]:
    if not xs:
        return {"n": 0, "p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    a = np.asarray(xs) * 1e3
    p50, p99 = np.percentile(a, [50, 99])
    return {"n": len(xs), "p50_ms": float(p50), "p99_ms": float(p99),
            "max_ms": float(a.max())}


def run(quick: bool) -> dict[str, Any]:
    m = measure(3 if quick else 30)
    zeros = [z for z in m["reply_to_zero_s"] if z is not None]
    firsts = [z for z in m["reply_to_first_estop_cmd_s"] if z is not None]
    return {"tries": m["tries"], "ok": m["codes"].count("ok"), "codes": m["codes"],
            "reply": _pct(m["reply_s"]), "reply_to_zero": _pct(zeros),
            "reply_to_first_estop_cmd": _pct(firsts), "reply_s": m["reply_s"],
            "limit_ms": LIMIT_S * 1e3, "flood": m["flood"]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.estop_flood")
    p.add_argument("--flood", nargs=4, metavar=("HUB", "ROBOT", "RATE_HZ", "SECONDS"),
                   help="be the flooding client")
    args = p.parse_args(argv)
    if args.flood:
        hub, robot, rate, seconds = args.flood
        sys.stdout.write(json.dumps(flood(hub, robot, float(rate), float(seconds))) + "\n")
        return 0
    sys.stdout.write(json.dumps(run(quick=True), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
