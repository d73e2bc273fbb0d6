"""Loop timing, CPU share and fleet size: `virgort run` against `virgort sim` over Zenoh.

The runtime's own per-task statistics come from `cmd status` (they cover the process's
whole life). A second, windowed figure for the drivetrain comes from the plant side:
every drivetrain cycle publishes a WheelCommand stamped with its wake-up time, so the
stream shows each cycle's lateness against the 100 Hz grid within the window alone.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from typing import Any

from bench.bare_loop import grid_jitter
from bench.procs import BenchError, Fleet, cpu_seconds
from bench.procs import call_retrying as _call
from virgort.config import VirgoConfig, ZenohConfig
from virgort.control.avoidance import Mode
from virgort.runtime.mission import MissionOutcome
from virgort.transport import codec
from virgort.transport.keys import robot_of
from virgort.transport.session import open_session

TASKS = ("sensing", "commander", "controller", "drivetrain")
STOP_REASONS = {"stop", "brake", "estop", "shutdown"}


class WheelStream:
    """Collects each robot's drivetrain wake-up times from `drive/wheels` (Zenoh thread)."""

    def __init__(self, session: Any) -> None:
        self._lock = threading.Lock()
        self.t: dict[str, list[float]] = {}
        self.recording = False
        self._sub = session.declare_subscriber("virgo/*/drive/wheels", self._on)

    def _on(self, sample: Any) -> None:
        if not self.recording:
            return
        try:
            cmd = codec.decode_wheels(sample.payload.to_bytes())
        except codec.DecodeError:
            return
        if cmd.reason in STOP_REASONS:  # a preempted stop is sent off the grid
            return
        rid = robot_of(str(sample.key_expr)) or "?"
        with self._lock:
            self.t.setdefault(rid, []).append(cmd.t)

    def close(self) -> None:
        self._sub.undeclare()


def _session(hub: str) -> Any:
    return open_session(ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(hub,),
                                    multicast_scouting=False))


def _wait_moving(session: Any, rids: list[str], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    pending = set(rids)
    while pending and time.monotonic() < deadline:
        for rid in list(pending):
            st = _call(session, rid, "status")
            mission = st.get("mission", {}).get("state")
            if mission == MissionOutcome.ACTIVE and st.get("mode") == Mode.TRACKING.value:
                pending.discard(rid)
        time.sleep(0.1)
    if pending:
        raise BenchError(f"robots not tracking after {timeout:.0f} s: {sorted(pending)}")


def run_fleet(n: int, window_s: float, *, bare: bool = False,
              one_process: bool = False) -> dict[str, Any]:
    """N runtimes + one sim with N robots; every robot sent far away; measure a window.
    With `one_process`, the N runtimes share one `virgort run` process."""
    rids = [f"r{i + 1}" for i in range(n)]
    period = 1.0 / VirgoConfig().rates.drivetrain_hz
    with Fleet() as fleet:
        sim = fleet.sim(rids)
        sim.wait_for("serving", 30)
        runs = [fleet.runtimes(rids)] if one_process else [fleet.runtime(r) for r in rids]
        if one_process:
            for r in rids:
                runs[0].wait_for(f"robot {r} up", 30 + 2 * n)
        else:
            for c in runs:
                c.wait_for("up", 30 + 2 * n)
        session = _session(fleet.hub)
        stream = None
        try:
            for i, rid in enumerate(rids):
                # Parallel lanes 15 cm apart (the sim's spacing): nobody meets anybody.
                _call(session, rid, "goto", {"x_m": 50.0, "y_m": 0.15 * i})
            _wait_moving(session, rids, 20 + n)
            stream = WheelStream(session)
            bare_child = None
            if bare:
                bare_child = fleet.start("bare", [
                    sys.executable, "-m", "bench.bare_loop", "--duration", str(window_s),
                    "--connect", fleet.hub, "--robot", rids[0]], stdout=subprocess.PIPE)
            cpu0 = {c.name: cpu_seconds(c.pid) for c in [sim, *runs]}
            w0 = time.monotonic()
            stream.recording = True
            time.sleep(window_s)
            stream.recording = False
            wall = time.monotonic() - w0
            cpu = {k: (cpu_seconds(c.pid) - cpu0[c.name]) / wall
                   for k, c in ((c.name, c) for c in [sim, *runs])}
            status = {rid: _call(session, rid, "status") for rid in rids}
            bare_out = None
            if bare_child is not None:
                out, _ = bare_child.proc.communicate(timeout=window_s + 30)
                bare_out = json.loads(out.strip().splitlines()[-1])
        finally:
            if stream is not None:
                stream.close()
            session.close()
    windowed = {rid: grid_jitter(stream.t.get(rid, []), period) for rid in rids}
    tasks = {rid: {k: status[rid]["tasks"][k] for k in TASKS} for rid in rids}
    moving = all((status[r].get("pose") or {}).get("v_mps", 0) > 0.005 for r in rids)
    return {
        "n": n, "window_s": wall, "windowed_drivetrain": windowed, "tasks": tasks,
        "cpu_share": cpu, "moving": moving, "bare": bare_out,
        "mag_channel": {r: status[r]["channels"].get("mag") for r in rids},
    }


def loop_timing(quick: bool) -> dict[str, Any]:
    """Sections 1 and 4: one runtime, moving, beside the bare loop in the same window."""
    window = 5.0 if quick else 30.0
    res = run_fleet(1, window, bare=True)
    rt = res["tasks"]["r1"]
    bare = res["bare"]
    rows = {}
    for k in TASKS:
        peer = bare["sensing_events"] if k == "sensing" else bare[k]
        rows[k] = {"virgort": rt[k], "bare": peer}
    rows["sensing"]["bare_timer"] = bare["sensing"]
    rows["drivetrain"]["virgort_grid"] = res["windowed_drivetrain"]["r1"]
    rows["drivetrain"]["bare_grid"] = bare["drivetrain_grid"]
    return {
        "window_s": res["window_s"], "moving": res["moving"], "tasks": rows,
        "bare_loop_type": bare["loop"],
        "cpu_share": {"runtime": res["cpu_share"]["run-r1"], "sim": res["cpu_share"]["sim"]},
        "bare_cpu_share": bare.get("cpu_share"),
        "mag_channel": res["mag_channel"]["r1"],
    }


def fleet(quick: bool, one: dict[str, Any] | None = None) -> dict[str, Any]:
    """Section 7: the largest N whose windowed p99 stays within 2× of one robot's, with a
    process per runtime and with all runtimes in one process."""
    return {"process_per_robot": _fleet(quick, one_process=False),
            "one_process": _fleet(quick, one_process=True)}


def _fleet(quick: bool, *, one_process: bool) -> dict[str, Any]:
    ns = [1, 2, 3] if quick else [1, 2, 5, 10, 20, 30]
    window = 3.0 if quick else 10.0
    runs = []
    base = None
    largest = 0
    for n in ns:
        try:
            r = run_fleet(n, window, one_process=one_process)
        except BenchError as exc:
            runs.append({"n": n, "error": str(exc)})
            break
        worst = max(w["dev_p99_ms"] for w in r["windowed_drivetrain"].values())
        worst_status = max(t[k]["late_p99_ms"] for t in r["tasks"].values() for k in TASKS)
        if base is None:
            base = worst
        ok = worst <= 2 * base
        runs.append({"n": n, "drivetrain_p99_ms_worst": worst,
                     "status_p99_ms_worst": worst_status, "within_2x": ok,
                     "cpu_share_total": sum(r["cpu_share"].values()),
                     "moving": r["moving"]})
        if not ok:
            break
        largest = n
    return {"runs": runs, "one_robot_p99_ms": base, "largest_n": largest,
            "criterion": "worst robot's drivetrain grid deviation p99 (window only) "
                         "≤ 2× the N=1 figure"}
