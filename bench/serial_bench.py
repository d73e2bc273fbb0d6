"""Serial chain: mock firmware ↔ pty ↔ `virgort bridge` ↔ Zenoh (loopback) ↔ this bench.

Frames per second: samples the bridge republishes on Zenoh per second, beside what the
firmware offers at its configured rates and the line-rate ceiling (baud / 10 bits per
byte / frame bytes). Round trip: a WheelCommand put on Zenoh until the first pose with
the wheels turning comes back (bridge → WHEELS frame → firmware → ODOM frame → bridge).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import zenoh

from bench.procs import Fleet
from bench.stop_latency import percentiles
from virgort.config import ZenohConfig
from virgort.messages import WheelCommand
from virgort.serial import protocol as sp
from virgort.transport import codec
from virgort.transport.keys import RobotKeys
from virgort.transport.session import open_session

ROBOT = "hil1"


def _chain(fleet: Fleet, baud: int, mag_hz: float, odom_hz: float) -> tuple[Any, Any]:
    fw = fleet.start("firmware", [sys.executable, "-m", "hil.mock_firmware", "--baud",
                                  str(baud), "--set", f"sim.mag_hz={mag_hz}",
                                  "--set", f"serial.odom_hz={odom_hz}"], stdout=-1)
    assert fw.proc.stdout is not None
    path = fw.proc.stdout.readline().strip()
    br = fleet.start("bridge", [sys.executable, "-m", "virgort", "bridge", "--robot", ROBOT,
                                "--serial", path, "--baud", str(baud), "--listen", fleet.hub,
                                "--no-multicast-scouting", "--set", "zenoh.connect=[]"])
    return fw, br


def _case(baud: int, mag_hz: float, odom_hz: float, window_s: float, trips: int) -> dict:
    keys = RobotKeys(ROBOT)
    lock = threading.Lock()
    counts = {"mag": 0, "pose": 0}
    moving_at: list[float] = []
    want_moving = threading.Event()

    def on_mag(_s: Any) -> None:
        with lock:
            counts["mag"] += 1

    def on_pose(s: Any) -> None:
        p = codec.decode_pose(s.payload.to_bytes())
        with lock:
            counts["pose"] += 1
        if want_moving.is_set() and abs(p.v) > 1e-4:
            moving_at.append(time.monotonic())
            want_moving.clear()

    with Fleet() as fleet:
        _chain(fleet, baud, mag_hz, odom_hz)
        zc = ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(fleet.hub,),
                         multicast_scouting=False)
        session = None
        deadline = time.monotonic() + 30
        while session is None:  # the bridge's listener comes up after its imports
            try:
                session = open_session(zc)
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        try:
            subs = [session.declare_subscriber(keys.mag, on_mag),
                    session.declare_subscriber(keys.pose, on_pose)]
            pub = session.declare_publisher(keys.wheels, express=True,
                                            congestion_control=zenoh.CongestionControl.DROP)
            t0 = time.monotonic()
            while counts["pose"] < 5 and time.monotonic() - t0 < 30:
                time.sleep(0.05)
            time.sleep(0.5)
            with lock:
                c0 = dict(counts)
            w0 = time.monotonic()
            time.sleep(window_s)
            wall = time.monotonic() - w0
            with lock:
                rates = {k: (counts[k] - c0[k]) / wall for k in counts}
            rtts = []
            for i in range(trips):
                moving_at.clear()
                want_moving.set()
                ts = time.monotonic()
                pub.put(codec.encode_wheels(WheelCommand(ts, i + 1, 0.03, 0.03, "bench")))
                end = ts + 0.5
                while not moving_at and time.monotonic() < end:
                    time.sleep(0.0005)
                if moving_at:
                    rtts.append(moving_at[0] - ts)
                want_moving.clear()
                time.sleep(0.45)  # the bridge zeroes after its command timeout; settle
            for s in subs:
                s.undeclare()
            pub.undeclare()
        finally:
            session.close()
    mag_bytes = len(sp.encode_frame(sp.Mag(1.0, 3e-5, 1e-6, -4e-5), 100))
    odom_bytes = len(sp.encode_frame(sp.Odom(1.0, 0.1, 0.1, 0.1, 0.03, 0.01), 100))
    offered_bytes_s = mag_hz * mag_bytes + odom_hz * odom_bytes
    return {
        "baud": baud, "offered_hz": {"mag": mag_hz, "odom": odom_hz},
        "delivered_hz": rates,
        "line_bytes_per_s": baud / 10, "offered_bytes_per_s": offered_bytes_s,
        "line_ceiling_frames_hz": {"mag": baud / 10 / mag_bytes, "odom": baud / 10 / odom_bytes},
        "round_trip": {**percentiles(rtts), "lost": trips - len(rtts)},
    }


def run(quick: bool) -> dict[str, Any]:
    window = 2.0 if quick else 10.0
    trips = 10 if quick else 50
    out = {"default": _case(115200, 80.0, 50.0, window, trips)}
    if not quick:
        out["stress"] = _case(2_000_000, 1000.0, 1000.0, window, trips)
    return out
