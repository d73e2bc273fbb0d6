"""The soak (not CI): `python -m bench.soak [--minutes 30] [--json FILE]`.

virgort sim + virgort run + virgort record for one robot over Zenoh on loopback, and a
client that sends a new mission every few seconds (a goto 8 cm ahead or back, so that
most are reached) and asks for the status every second. Sampled every minute: each
process's RSS and open file descriptors, the runtime's task lateness p99 (its status,
over its last 8192 cycles), the drivetrain's windowed period p99 over that minute (from
the wheel-command stamps), commands lost (no reply) or refused, missions reached and
failed. At the end: samples lost by sequence number in the recording (the `mcap`
reader). Goals: RSS growth < 1 MiB per hour after warm-up, 0 lost commands, 0 missions
failed, the loop p99 in the last 5 minutes within 1.2x the first 5.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from bench.bare_loop import grid_jitter
from bench.loops import TASKS, WheelStream, _session
from bench.procs import NO_SCOUT, Child, Fleet
from virgort.errors import VirgortError
from virgort.record.reader import load
from virgort.transport import client, codec

WARM_UP_MIN = 5


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return -1


def fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


class Events:
    """Mission events from runtime/events (Zenoh's thread)."""

    def __init__(self, session: Any, robot: str) -> None:
        self.lock = threading.Lock()
        self.kinds: dict[str, int] = {}
        self._sub = session.declare_subscriber(f"virgo/{robot}/runtime/events", self._on)

    def _on(self, sample: Any) -> None:
        try:
            ev = codec.decode_event(sample.payload.to_bytes())
        except codec.DecodeError:
            return
        kind = str(ev.get("kind") or (ev.get("body") or {}).get("type") or "?")
        with self.lock:
            self.kinds[kind] = self.kinds.get(kind, 0) + 1

    def count(self, kind: str) -> int:
        with self.lock:
            return self.kinds.get(kind, 0)


def soak(minutes: float, mission_every_s: float = 6.0) -> dict[str, Any]:
    period = 0.01
    out = Path(tempfile.mkdtemp(prefix="virgort-soak-")) / "soak.mcap"
    rows: list[dict[str, Any]] = []
    calls = {"sent": 0, "no_reply": 0, "refused": 0, "status": 0}
    with Fleet() as fleet:
        sim = fleet.sim(["r1"])
        sim.wait_for("serving", 30)
        run = fleet.runtime("r1")
        run.wait_for("up", 30)
        rec = fleet.start("record", [
            sys.executable, "-m", "virgort", "record", "--robot", "r1", "-o", str(out),
            "--listen", "tcp/127.0.0.1:0", "--connect", fleet.hub, *NO_SCOUT])
        rec.wait_for("following", 30)
        kids: list[Child] = [sim, run, rec]
        session = _session(fleet.hub)
        stream = WheelStream(session)
        events = Events(session, "r1")
        stream.recording = True
        t0 = time.monotonic()
        next_mission = t0
        next_sample = t0 + 60.0
        sign = 1.0
        try:
            while time.monotonic() - t0 < minutes * 60.0:
                now = time.monotonic()
                if now >= next_mission:
                    next_mission += mission_every_s
                    try:
                        st = client.data_or_raise(client.call(session, "r1", "status",
                                                              timeout_s=2.0))
                        x = (st.get("pose") or {}).get("x_m", 0.0)
                        calls["sent"] += 1
                        client.data_or_raise(client.call(
                            session, "r1", "goto", {"x_m": x + sign * 0.08, "y_m": 0.0},
                            timeout_s=2.0))
                        sign = -sign
                    except VirgortError as exc:
                        key = "no_reply" if "no reply" in str(exc) else "refused"
                        calls[key] += 1
                try:
                    st = client.data_or_raise(client.call(session, "r1", "status",
                                                          timeout_s=2.0))
                    calls["status"] += 1
                except VirgortError as exc:
                    calls["no_reply" if "no reply" in str(exc) else "refused"] += 1
                    st = {}
                if now >= next_sample:
                    next_sample += 60.0
                    with stream._lock:
                        t = list(stream.t.get("r1", []))
                        stream.t["r1"] = []
                    rows.append({
                        "minute": round((now - t0) / 60.0, 2),
                        "rss_kib": {c.name: rss_kib(c.pid) for c in kids},
                        "fds": {c.name: fds(c.pid) for c in kids},
                        "late_p99_ms": {k: (st.get("tasks") or {}).get(k, {}).get(
                            "late_p99_ms") for k in TASKS},
                        "drivetrain_window_p99_ms": grid_jitter(t, period).get("dev_p99_ms"),
                        "reached": events.count("mission_reached"),
                        "failed": events.count("mission_failed"),
                        "calls": dict(calls),
                    })
                    print(f"soak: {json.dumps(rows[-1])}", file=sys.stderr, flush=True)
                time.sleep(1.0)
        finally:
            stream.close()
            session.close()
    gaps = load(out, salvage=True).seq_gaps()
    return summarize(rows, calls, gaps, out)


def summarize(rows: list[dict[str, Any]], calls: dict[str, int],
              gaps: dict[tuple[str, str], int], out: Path) -> dict[str, Any]:
    def growth_from(start_min: float) -> dict[str, float]:
        """RSS growth per process, MiB per hour, from `start_min` to the end."""
        warm = [r for r in rows if r["minute"] >= start_min]
        if len(warm) < 2:
            return {}
        hours = (warm[-1]["minute"] - warm[0]["minute"]) / 60.0
        return {name: (warm[-1]["rss_kib"][name] - warm[0]["rss_kib"][name]) / 1024 / hours
                for name in warm[0]["rss_kib"]}

    growth = growth_from(WARM_UP_MIN)
    # The runtime's bounded logs (512 events) fill in about a quarter of an hour at a
    # mission every 6 s: the second half shows what grows once they are full.
    half = growth_from(rows[-1]["minute"] / 2.0) if rows else {}
    first = [r["drivetrain_window_p99_ms"] for r in rows[:5]]
    last = [r["drivetrain_window_p99_ms"] for r in rows[-5:]]
    ratio = (statistics.median(last) / statistics.median(first)) if first and last else None
    return {
        "minutes": rows[-1]["minute"] if rows else 0, "rows": rows,
        "rss_growth_mib_per_hour": growth, "rss_growth_second_half_mib_per_hour": half,
        "calls": calls,
        "lost_by_seq": {f"{r}/{n}": v for (r, n), v in gaps.items()},
        "missions": {"reached": rows[-1]["reached"] if rows else 0,
                     "failed": rows[-1]["failed"] if rows else 0},
        "drivetrain_p99_last5_over_first5": ratio,
        "recording_bytes": out.stat().st_size if out.exists() else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__)
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    res = soak(args.minutes)
    text = json.dumps(res, indent=1)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(json.dumps({k: v for k, v in res.items() if k != "rows"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
