"""What the recording's taps cost on the control's paths, in process (not part of
`python -m bench`): `python -m bench.tap_cost`. Each tap (verdict, pose with its 3D
frames one time in four, wheel command, wheel target) is timed call by call and the
median of 3000 calls printed, µs; a median, so that another process preempting this one
does not count. With queued writes (`Recording.flush`) also the flush, per write.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from virgort.control.avoidance import WheelTarget
from virgort.messages import Detection, MagSample, Pose, WheelCommand
from virgort.record.tap import RuntimeTap
from virgort.record.writer import Recording


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        rec = Recording(Path(d) / "tap.mcap")
        tap = RuntimeTap(rec, "r1", time.time_ns)
        # (what the taps read of a runtime: its journal's detections and its clock)
        stub: Any = SimpleNamespace(journal=SimpleNamespace(detections=[]))
        tap._rt, tap._clock = stub, SimpleNamespace(now=time.monotonic)
        s = MagSample(1234.234567123, 5, 1.2345e-5, -3.4123e-5, 4.1987e-5, 0.1234567, 0.0123)
        det = Detection(1234.234567123, 5, False, 0.12345678, 1.23456e-6, None)
        p = Pose(1234.234567123, 7, 1.23456789, -0.123456789, 0.98765432, 0.123456, 0.0123)
        w = WheelCommand(1234.234567123, 9, 0.1234567, 0.1134567, "track")
        wt = WheelTarget(0.1234567, 0.1134567, math.inf, "track")
        flush = getattr(rec, "flush", None)  # (none: the writes are done in the tap)
        k = [0]

        def pose() -> None:
            k[0] += 1
            tap._next_frame = -math.inf if k[0] % 4 == 0 else p.t + 0.02
            tap.on_pose(p)

        def median_us(call: Callable[[], None], n: int = 3000) -> float:
            xs = []
            for i in range(n):
                t0 = time.perf_counter_ns()
                call()
                xs.append(time.perf_counter_ns() - t0)
                if flush is not None and i % 40 == 39:
                    flush()
            if flush is not None:
                flush()
            return statistics.median(xs) / 1e3

        out = {"verdict": median_us(lambda: tap.on_verdict(s, 0.1234, det)),
               "pose": median_us(pose), "wheels": median_us(lambda: tap.on_wheels(w)),
               "target": median_us(lambda: tap.on_wheel_target(wt))}
        if flush is not None:
            for _ in range(2000):
                tap.on_verdict(s, 0.1234, det)
                pose()
                tap.on_wheels(w)
                tap.on_wheel_target(wt)
            per = []
            while True:
                t0 = time.perf_counter_ns()
                done = flush(16)
                if not done:
                    break
                per.append((time.perf_counter_ns() - t0) / done)
            out["flush, per write"] = statistics.median(per) / 1e3
        rec.close()
    print("median µs per call:", {k: round(v, 2) for k, v in out.items()})


if __name__ == "__main__":
    main()
