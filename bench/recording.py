"""Recording cost: one robot at nominal rates (virgort sim + virgort run over Zenoh,
driving), measured three ways in the same run, alternating:

- `plain`: the runtime alone;
- `run --record`: the runtime writing its own view to MCAP;
- `record process`: the plain runtime, and a `virgort record` process beside it.

Per way: the runtime's CPU share (and the recorder's), the drivetrain's windowed period
p99 from the wheel-command stamps, each task's work per cycle (p50, from the runtime's
status), and the file's bytes per robot-minute (its size over the span of its messages'
log times, read back with the `mcap` reader).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.bare_loop import grid_jitter
from bench.loops import WheelStream, _session, _wait_moving
from bench.procs import NO_SCOUT, Fleet, cpu_seconds
from bench.procs import call_retrying as _call
from virgort.config import VirgoConfig
from virgort.record.reader import load

WAYS = ("plain", "run_record", "record_process")


def _span_minutes(path: Path) -> float:
    got = load(path, salvage=True)
    times = [m.log_ns for msgs in got.json.values() for m in msgs]
    return (max(times) - min(times)) / 60e9 if len(times) > 1 else 0.0


def one(way: str, window_s: float, tmp: Path, k: int) -> dict[str, Any]:
    period = 1.0 / VirgoConfig().rates.drivetrain_hz
    out = tmp / f"{way}-{k}.mcap"
    with Fleet() as fleet:
        sim = fleet.sim(["r1"])
        sim.wait_for("serving", 30)
        extra = ("--record", str(out)) if way == "run_record" else ()
        run = fleet.runtime("r1", *extra)
        run.wait_for("up", 30)
        rec = None
        if way == "record_process":
            rec = fleet.start("record", [
                sys.executable, "-m", "virgort", "record", "--robot", "r1", "-o", str(out),
                "--listen", "tcp/127.0.0.1:0", "--connect", fleet.hub, *NO_SCOUT])
            rec.wait_for("following", 30)
        session = _session(fleet.hub)
        stream = WheelStream(session)
        try:
            _call(session, "r1", "goto", {"x_m": 50.0, "y_m": 0.0})
            _wait_moving(session, ["r1"], 20)
            kids = [c for c in (run, rec) if c is not None]
            cpu0 = {c.name: cpu_seconds(c.pid) for c in kids}
            w0 = time.monotonic()
            stream.recording = True
            time.sleep(window_s)
            stream.recording = False
            wall = time.monotonic() - w0
            cpu = {c.name: (cpu_seconds(c.pid) - cpu0[c.name]) / wall for c in kids}
            tasks = _call(session, "r1", "status").get("tasks", {})
        finally:
            stream.close()
            session.close()
    # (the fleet is closed: SIGINT, so each writer finished its file)
    row: dict[str, Any] = {
        "way": way, "window_s": wall,
        "runtime_cpu": cpu["run-r1"], "recorder_cpu": cpu.get("record"),
        "drivetrain_p99_ms": grid_jitter(stream.t.get("r1", []), period).get("dev_p99_ms"),
        # the runtime's own work per cycle, median over its last 8192 cycles per task
        # (the whole run: a median, so start-up hardly moves it; its p99s it does)
        "exec_p50_ms": {k: t.get("exec_p50_ms") for k, t in tasks.items()},
    }
    if out.exists():
        minutes = _span_minutes(out)
        row["bytes"] = out.stat().st_size
        row["bytes_per_robot_minute"] = out.stat().st_size / minutes if minutes else None
    return row


def run(quick: bool) -> dict[str, Any]:
    window = 5.0 if quick else 20.0
    reps = 1 if quick else 3
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="virgort-bench-rec-") as d:
        for k in range(reps):
            for way in WAYS:
                rows.append(one(way, window, Path(d), k))

    def med(way: str, key: str) -> float | None:
        xs = [r[key] for r in rows if r["way"] == way and r.get(key) is not None]
        return statistics.median(xs) if xs else None

    plain = med("plain", "runtime_cpu")
    def med_task(way: str, task: str) -> float | None:
        xs = [r["exec_p50_ms"][task] for r in rows
              if r["way"] == way and r["exec_p50_ms"].get(task) is not None]
        return statistics.median(xs) if xs else None

    tasks = sorted({k for r in rows for k in r["exec_p50_ms"]})
    summary = {
        way: {"runtime_cpu": med(way, "runtime_cpu"), "recorder_cpu": med(way, "recorder_cpu"),
              "drivetrain_p99_ms": med(way, "drivetrain_p99_ms"),
              "bytes_per_robot_minute": med(way, "bytes_per_robot_minute"),
              "exec_p50_ms": {k: med_task(way, k) for k in tasks}}
        for way in WAYS}
    rr = summary["run_record"]["runtime_cpu"]
    rp = summary["record_process"]["recorder_cpu"]
    return {
        "window_s": window, "runs": rows, "median": summary,
        # the goal: ≤ 2 % of a core per robot for recording
        "run_record_cost_cpu": None if rr is None or plain is None else rr - plain,
        "record_process_cpu": rp,
        "limit_cpu": 0.02,
    }
