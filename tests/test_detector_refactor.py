"""A long randomized per-sample trace through the detector, pinned by a digest.

The detector was rebuilt from parts (params, Earth split, lagged reference, moving
means, flag logic, rear rule) with the promise that no output changes. This trace
exercises every branch the rebuild touched — patrols with turns at 3 and 10 µT, frontal
approaches and retreats, growing rear readings while driving forward (a robot ahead)
and standing (steel), glitches, a lasting step (rebase), a sub-threshold side field
(re-warm), `retune` and `reset` — under four configurations. The digest was taken from
the detector before the rebuild (commit 42699d9); any change to any output field of any
sample (rounded to 10 significant digits, so a last-bit libm difference does not count)
changes it. An intended behaviour change must update DIGEST and say why in its commit.

The generator uses only `random.Random.random` (reproducible across Python versions)
and `math`, no numpy.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import random
from collections.abc import Callable, Iterator

import pytest

from virgort.config import DetectorConfig
from virgort.detector import Detector
from virgort.messages import MagSample

HZ = 80.0
UT = 1e-6
K_UT_CM3 = 5200.0

# (config overrides, digest of the trace, stats after the last run: flags, rejected,
# rebases, rewarms, rear_steel)
CASES: list[tuple[dict[str, object], str, tuple[int, int, int, int, int]]] = [
    ({}, "fd9eeaeed93cf8bd", (5, 49, 1, 0, 637)),
    ({"vertical_axis": True, "earth_prior_ut": (20.0, -30.0), "earth_bound_ut": 10.0},
     "d87500e505fb50c6", (9, 49, 1, 3, 930)),
    ({"compensate_yaw": False, "lag_samples": 0, "smooth_samples": 1},
     "a53deb18e9f2c693", (9, 49, 3, 2, 300)),
    ({"window_samples": 40, "alpha_samples": 8, "hold_max_samples": 300,
      "max_flag_samples": 600, "robot_sector_deg": 0.0}, "60a5bf403753c92e", (4, 49, 1, 6, 0)),
]

Event = tuple[float, float, float, float, float | None]  # bx, by, bz, yaw, v


class _World:
    """A body-fixed field o, an Earth field E and uniform noise of a given σ per axis."""

    def __init__(self, rng: random.Random, noise_ut: float):
        self.rng = rng
        self.o = [rng.uniform(-300.0, 300.0) * UT for _ in range(3)]
        h = rng.uniform(30.0, 50.0) * UT
        th = rng.uniform(-math.pi, math.pi)
        self.e = (h * math.cos(th), h * math.sin(th), -40.0 * UT)
        self.half = noise_ut * UT * math.sqrt(3.0)  # uniform on ±half has σ = noise

    def sample(self, yaw: float, extra: tuple[float, float, float] = (0.0, 0.0, 0.0)
               ) -> tuple[float, float, float]:
        c, s = math.cos(yaw), math.sin(yaw)
        ex, ey, ez = self.e
        n = [(2.0 * self.rng.random() - 1.0) * self.half for _ in range(3)]
        return (self.o[0] + c * ex + s * ey + extra[0] + n[0],
                self.o[1] - s * ex + c * ey + extra[1] + n[1],
                self.o[2] + ez + extra[2] + n[2])


def _wall(d_m: float, bearing: float) -> tuple[float, float, float]:
    mag = K_UT_CM3 / (d_m / 0.01) ** 3 * UT
    return (mag * math.cos(bearing), mag * math.sin(bearing), 0.0)


def _stream(seed: int, noise_ut: float) -> Iterator[Event]:
    """One robot's minutes: patrol legs between approaches, rear readings, a step, a
    side field; a glitch now and then."""
    rng = random.Random(seed)
    w = _World(rng, noise_ut)
    yaw = rng.uniform(-math.pi, math.pi)

    def emit(extra: tuple[float, float, float], v: float | None) -> Event:
        bx, by, bz = w.sample(yaw, extra)
        r = rng.random()
        if r < 0.002:
            bx = math.nan
        elif r < 0.003:
            by = 1.0  # far beyond max_field_ut
        elif r < 0.0035:
            return (bx, by, bz, math.inf, v)
        return (bx, by, bz, yaw, v)

    def patrol(seconds: float) -> Iterator[Event]:
        nonlocal yaw
        end = int(seconds * HZ)
        k = 0
        while k < end:
            for _ in range(int(rng.uniform(1.5, 6.0) * HZ)):
                yield emit((0.0, 0.0, 0.0), 0.03)
                k += 1
            turn = rng.choice([-1.0, 1.0]) * (math.pi if rng.random() < 0.15 else math.pi / 2)
            steps = int(abs(turn) / 1.3 * HZ)
            for _ in range(steps):
                yaw += turn / steps
                yield emit((0.0, 0.0, 0.0), 0.0)
                k += 1

    def approach(bearing: float, speed: float, v_sign: float | None) -> Iterator[Event]:
        closing = speed * max(abs(math.cos(bearing)), 0.3)
        d = 0.15
        while d > 0.03:
            yield emit(_wall(d, bearing), None if v_sign is None else v_sign * speed)
            d -= closing / HZ
        for _ in range(int(HZ)):
            yield emit(_wall(0.03, bearing), 0.0)
        while d < 0.2:  # back off the way it came
            yield emit(_wall(d, bearing), -speed)
            d += closing / HZ

    def hold(extra: tuple[float, float, float], seconds: float) -> Iterator[Event]:
        for _ in range(int(seconds * HZ)):
            yield emit(extra, 0.02)

    yield from hold((0.0, 0.0, 0.0), 2.0)
    for _ in range(3):
        yield from patrol(12.0)
        b = math.radians(rng.uniform(-45.0, 45.0))
        yield from approach(b, rng.uniform(0.02, 0.06), 1.0)
        yield from patrol(8.0)
        rear = math.radians(rng.choice([-1.0, 1.0]) * rng.uniform(125.0, 180.0))
        yield from approach(rear, rng.uniform(0.02, 0.05), rng.choice([1.0, -1.0, None]))
    side = rng.choice([-1.0, 1.0]) * math.pi / 2
    yield from hold((18.0 * UT * math.cos(side), 18.0 * UT * math.sin(side), 0.0), 15.0)
    yield from patrol(5.0)
    yield from hold((100.0 * UT, -40.0 * UT, 20.0 * UT), 35.0)
    yield from patrol(10.0)


def trace(over: dict[str, object], seeds: tuple[int, int] = (1, 2),
          make: Callable[[DetectorConfig], Detector] = Detector) -> Iterator[tuple[object, ...]]:
    """Every output of every sample: the Detection's fields, then the detector's view
    (warmed up, flagged, Earth estimate); a retune between seeds and a reset at the end,
    then the last seed again; the stats once at the end."""
    cfg = DetectorConfig(**over)  # type: ignore[arg-type]
    det = make(cfg)
    retuned = cfg.model_copy(update={"threshold_ut": 30.0, "release_ut": 18.0,
                                     "smooth_samples": 4})
    seq = 0
    runs: list[tuple[int, float, Callable[[], None] | None]] = [
        (seeds[0], 3.0, None), (seeds[1], 10.0, lambda: det.retune(retuned)),
        (seeds[1], 10.0, det.reset)]
    for seed, noise, before in runs:
        if before is not None:
            before()
        for bx, by, bz, yaw, v in _stream(seed, noise):
            d = det.update(MagSample(seq / HZ, seq, bx, by, bz, yaw), v)
            seq += 1
            yield (d.t, d.seq, d.flagged, d.alpha, d.magnitude, d.distance,
                   det.warmed_up, det.flagged, det.earth_estimate)
    yield dataclasses.astuple(det.stats)


def _canon(x: object) -> str:
    if isinstance(x, float):
        return f"{x:.9e}"
    if isinstance(x, tuple):
        return "(" + ",".join(_canon(e) for e in x) + ")"
    return repr(x)


def digest(rows: Iterator[tuple[object, ...]]) -> str:
    h = hashlib.sha256()
    for row in rows:
        h.update(_canon(row).encode())
        h.update(b"\n")
    return h.hexdigest()[:16]


@pytest.mark.parametrize(("over", "expect", "counts"), CASES, ids=[
    "default", "vertical-with-prior", "no-yaw-compensation-no-lag", "short-window-no-robot"])
def test_trace_is_unchanged_by_the_rebuild(
    over: dict[str, object], expect: str, counts: tuple[int, int, int, int, int]
) -> None:
    """Every output of ~50 000 samples under this configuration equals the pre-rebuild
    detector's (digest), and the last run's counters say the trace reached the rebase,
    re-warm, rear-steel and glitch branches it was built for."""
    rows = list(trace(over))
    s = rows[-1]
    assert (s[2], s[1], s[4], s[6], s[7]) == counts
    assert digest(iter(rows)) == expect
