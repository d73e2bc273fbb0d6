"""Detection → stop latency of `virgort run`, beside the raw Zenoh round trip.

The bench is the plant: a `PlantServer` publishes pose and 80 Hz magnetometer samples
with a synthetic obstacle step, and watches `drive/wheels`. A replica of the runtime's
detector, fed the very same samples, names the sample that completes each detection
(the `min_run`-th over threshold) and the first over-threshold one; latency runs from
our publication of that sample to our receipt of the runtime's `stop`/`brake` command.
Between detections the field falls back and a `goto` re-arms the avoidance protocol.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from typing import Any

import numpy as np
import zenoh

from bench.echo import PING, PONG
from bench.loops import _session
from bench.procs import BenchError, Fleet
from bench.procs import call_retrying as _call
from virgort.config import VirgoConfig, ZenohConfig
from virgort.detector import Detector
from virgort.errors import VirgortError
from virgort.messages import MagSample, PlantStatus, Pose
from virgort.transport import client as cmd_client
from virgort.transport import codec
from virgort.transport.plant_server import PlantServer
from virgort.transport.session import open_session

EARTH_BODY_T = (30e-6, 0.0, -40e-6)
STEP_T = 300e-6  # far over the 25 µT threshold: the first stepped sample is already over
STEP_ALPHA = math.radians(-30.0)  # right front
NOISE_T = 1e-6


def percentiles(x_s: list[float]) -> dict[str, float | int]:
    if not x_s:
        return {"n": 0, "p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    a = np.asarray(x_s) * 1e3
    p50, p99 = np.percentile(a, [50, 99])
    return {"n": len(a), "p50_ms": float(p50), "p99_ms": float(p99), "max_ms": float(a.max()),
            "min_ms": float(a.min())}


class Emulator:
    """The plant side of one robot: samples out, wheel commands in (times on our clock)."""

    def __init__(self, session: zenoh.Session, cfg: VirgoConfig, seed: int = 0) -> None:
        self.server = PlantServer(session, cfg.robot_id)
        self.detector = Detector(cfg.detector)  # the replica
        self.threshold = cfg.detector.threshold_ut * 1e-6
        self.rng = np.random.default_rng(seed)
        self.period = 1.0 / cfg.sim.mag_hz
        self.seq = 0
        self.lock = threading.Lock()
        self.wheels: list[tuple[float, str]] = []
        # An ideal ball: it moves at the speed last commanded (0.02 m/s until the first
        # command), so a stop reads as still and the protocol moves on past STOPPING.
        self.speed = 0.02
        self.server.on_wheels(self._on_wheels)  # on Zenoh's thread: we stamp at once

    def _on_wheels(self, cmd: Any) -> None:
        t = time.monotonic()
        with self.lock:
            self.wheels.append((t, cmd.reason))
            self.speed = 0.5 * (cmd.left + cmd.right)

    def wheels_since(self, t0: float, reasons: set[str]) -> float | None:
        with self.lock:
            for t, r in self.wheels:
                if t >= t0 and r in reasons:
                    return t
        return None

    def publish(self, stepped: bool) -> tuple[float, Any]:
        """One sample (and a pose); returns its publication time and the replica's verdict."""
        self.seq += 1
        n = self.rng.normal(0.0, NOISE_T, 3)
        dx = dy = 0.0
        if stepped:
            dx, dy = STEP_T * math.cos(STEP_ALPHA), STEP_T * math.sin(STEP_ALPHA)
        now = time.monotonic()
        s = MagSample(now, self.seq, EARTH_BODY_T[0] + dx + n[0], EARTH_BODY_T[1] + dy + n[1],
                      EARTH_BODY_T[2] + n[2], 0.0, 0.0)
        with self.lock:
            v = self.speed
        self.server.publish_pose(Pose(now, self.seq, 0.0, 0.0, 0.0, v, 0.0))
        t_pub = time.monotonic()
        self.server.publish_mag(s)
        if self.seq % 8 == 0:
            self.server.publish_status(PlantStatus(now, self.seq // 8))
        return t_pub, self.detector.update(s)


def _run_detections(em: Emulator, session: Any, rid: str, n: int, budget_s: float) -> dict:
    """Warm up, then `n` step/release cycles (bounded by `budget_s`)."""
    period = em.period
    next_t = time.monotonic()

    def tick(stepped: bool) -> tuple[float, Any]:
        nonlocal next_t
        next_t += period
        d = next_t - time.monotonic()
        if d > 0:
            time.sleep(d)
        return em.publish(stepped)

    # Warm-up: the runtime's detector needs window + lag samples, ours too.
    warm = em.detector  # replica; the runtime's sees the same stream
    cfgd = VirgoConfig().detector
    for _ in range(cfgd.window_samples + cfgd.lag_samples + 20):
        tick(False)
    from_complete: list[float] = []
    from_first: list[float] = []
    missed = 0
    t_end = time.monotonic() + budget_s
    while len(from_complete) < n and time.monotonic() < t_end:
        # Re-arm: a goto puts the avoidance protocol back to TRACKING. The samples must
        # keep coming while we ask (a runtime without them holds and refuses the goto as
        # `held`), so the goto is one short call, asked again every 0.25 s for 5 s.
        ok = False
        t_goto = time.monotonic()
        for i in range(400):
            if i % 20 == 0:
                t_goto = time.monotonic()
                with contextlib.suppress(VirgortError):  # no reply yet: ask again
                    cmd_client.call(session, rid, "goto", {"x_m": 50.0, "y_m": 0.0},
                                    timeout_s=0.5)
            tick(False)
            if em.wheels_since(t_goto, {"track", "rotate"}) is not None:
                ok = True
                break
        if not ok:
            st = _call(session, rid, "status")
            raise BenchError("runtime did not resume tracking after goto (after "
                             f"{len(from_complete)} detections; mode {st.get('mode')}, "
                             f"avoid {st.get('avoid_mode')}, hold {st.get('hold')}, "
                             f"safe_stop {st.get('safe_stop')}; flag {st.get('obstacle_flag')})")
        for _ in range(3):  # a few tracking samples, so the controller has a steady state
            tick(False)
        t_first = t_complete = None
        t_step0 = time.monotonic()
        for _ in range(12):
            t_pub, det = tick(True)
            if t_first is None and det.magnitude > em.threshold:
                t_first = t_pub
            if t_complete is None and det.flagged:
                t_complete = t_pub
            if t_complete is not None and em.wheels_since(t_step0, {"stop", "brake"}):
                break
        # Wait a little for the stop if it has not come yet.
        for _ in range(8):
            if em.wheels_since(t_step0, {"stop", "brake"}) is not None:
                break
            tick(False)
        t_stop = em.wheels_since(t_step0, {"stop", "brake"})
        if t_stop is None or t_complete is None or t_first is None:
            missed += 1
        else:
            from_complete.append(t_stop - t_complete)
            from_first.append(t_stop - t_first)
        # Release: back to the bare Earth field until both detectors have let go.
        for _ in range(40):
            _t, det = tick(False)
            if not det.flagged:
                break
        for _ in range(6):
            tick(False)
    _ = warm
    return {"from_completing_sample": percentiles(from_complete),
            "from_first_over_threshold": percentiles(from_first),
            "missed": missed,
            "negative": int(sum(1 for x in from_complete if x < 0))}


def _round_trips(session: Any, n: int, ping_size: int) -> dict:
    """put → echo's subscriber → put back → our subscriber, `n` times, 12.5 ms apart."""
    got = threading.Event()
    stamp: list[float] = []

    def on_pong(_s: Any) -> None:
        stamp.append(time.monotonic())
        got.set()

    pub = session.declare_publisher(PING, express=True,
                                    congestion_control=zenoh.CongestionControl.DROP)
    sub = session.declare_subscriber(PONG, on_pong)
    payload = b"x" * ping_size
    rtts: list[float] = []
    try:
        lost = 0
        for _ in range(n):
            got.clear()
            stamp.clear()
            t0 = time.monotonic()
            pub.put(payload)
            if got.wait(0.5):
                rtts.append(stamp[0] - t0)
            else:
                lost += 1
            time.sleep(0.0125)
    finally:
        sub.undeclare()
        pub.undeclare()
    return {**percentiles(rtts), "lost": lost}


def run(quick: bool) -> dict[str, Any]:
    n = 20 if quick else 200
    cfg = VirgoConfig()
    rid = cfg.robot_id
    mag_size = len(codec.encode_mag(MagSample(time.monotonic(), 123456, 3.1e-5, -1.2e-6,
                                              -4.0e-5, 0.123, 0.0)))
    from virgort.messages import WheelCommand

    wheels_size = len(codec.encode_wheels(WheelCommand(time.monotonic(), 123456, 0.0, 0.0,
                                                       "stop")))
    with Fleet() as fleet:
        session = open_session(ZenohConfig(listen=(fleet.hub,), multicast_scouting=False))
        em = None
        try:
            em = Emulator(session, cfg)
            echo = fleet.start("echo", [sys.executable, "-m", "bench.echo", "--connect",
                                        fleet.hub, "--size", str(wheels_size)])
            rt = fleet.runtime(rid)
            echo.wait_for("up", 30)
            rt.wait_for("up", 30)
            client = _session(fleet.hub)
            try:
                time.sleep(0.5)  # let the routes settle before the first round trip
                rtt_a = _round_trips(session, n // 2, mag_size)
                det = _run_detections(em, client, rid, n, 40.0 if quick else 240.0)
                rtt_b = _round_trips(session, n - n // 2, mag_size)
                st = _call(client, rid, "status")
            finally:
                client.close()
        finally:
            if em is not None:
                em.server.close()
            session.close()
    rtts = rtt_a, rtt_b
    all_rtt = {"p50_ms": float(np.mean([r["p50_ms"] for r in rtts])),
               "p99_ms": max(r["p99_ms"] for r in rtts), "before": rtt_a, "after": rtt_b}
    return {
        "detections": det, "zenoh_round_trip": all_rtt,
        "payload_bytes": {"ping (mag)": mag_size, "pong (wheels)": wheels_size},
        "runtime_mag_channel": st["channels"].get("mag"),
        "runtime_avoidance_events": st.get("avoidance_events"),
    }
