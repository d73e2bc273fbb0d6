"""The detector: the parts of this package composed into one update per sample."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from virgort.detector.earth import EarthSplit
from virgort.detector.flags import Change, FlagState, RearRule
from virgort.detector.params import DetectorParams
from virgort.detector.reference import LaggedReference, MovingMean
from virgort.magnetics import inverse
from virgort.messages import Detection, MagSample

if TYPE_CHECKING:
    from virgort.config import DetectorConfig


@dataclass(frozen=True, slots=True)
class DetectorStats:
    """Counters of one detector since construction or `reset()`."""

    samples: int  # samples evaluated
    rejected: int  # non-finite samples ignored
    flags: int  # flags raised
    forced_admits: int  # kept for compatibility: always 0 (a long hold now re-warms)
    rebases: int  # references dropped because a flag lasted too long
    yaw_spread: float  # yaw spread behind the Earth-field split, samples
    rewarms: int = 0  # references dropped because nothing was admitted for too long
    rear_steel: int = 0  # rear-sector readings above threshold taken as steel behind


class Detector:
    """Moving-reference obstacle detector for one robot, fed one sample at a time.

    The reference predicts the obstacle-free field at the current yaw as
    body-fixed part + e^{-iψ}·E: E (the Earth's horizontal field, world frame) comes
    from a long-memory least-squares split (`EarthSplit`), the body-fixed part from a
    lagged window (`LaggedReference`). Samples enter the window only after
    `lag_samples` newer ones, and only if they were neither flagged nor above
    `admit_ut` when they arrived (`FlagState`).
    """

    def __init__(self, cfg: DetectorConfig) -> None:
        self._split = EarthSplit(DetectorParams.from_config(cfg))
        self._configure(cfg)
        self.reset()

    def _configure(self, cfg: DetectorConfig) -> None:
        """One part per piece of state, each over the SI parameters of `cfg`."""
        self.cfg = cfg
        self.params = p = DetectorParams.from_config(cfg)
        self._split.configure(p)
        self._ref = LaggedReference(p.window_samples, p.lag_samples, self._split.learn)
        self._smooth = MovingMean(p.smooth_samples, 0j)
        self._smooth_z = MovingMean(p.smooth_samples, 0.0)
        self._alpha = MovingMean(p.alpha_samples, 0j)
        self._flag = FlagState(p)
        self._rear = RearRule(p)

    # -- state ----------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything, the Earth-field split included; warm up again."""
        self._split.reset()
        self._rear.reset()
        self._samples = 0
        self._rejected = 0
        self._flags = 0
        self._rebases = 0
        self._rewarms = 0
        self._rear_steel = 0
        self._restart()

    def retune(self, cfg: DetectorConfig) -> None:
        """Take a new config and re-warm, keeping what turns taught about the Earth
        field (the split is a property of robot and site, not of thresholds)."""
        kept = self._split.sums
        self._configure(cfg)
        self.reset()
        if self.params.compensate_yaw:
            self._split.restore(kept)

    def _restart(self) -> None:
        """Drop the reference, the moving means and the flag; keep the Earth split, the
        counters and where steel was seen."""
        self._ref.clear()
        self._smooth.clear()
        self._smooth_z.clear()
        self._alpha.clear()
        self._flag.clear()
        self._rear.clear()
        # alpha, magnitude, distance of the last verdict
        self._last: tuple[float, float, float | None] = (0.0, 0.0, None)

    @property
    def warmed_up(self) -> bool:
        """True once the reference window is full; no flag is raised before."""
        return self._ref.warm

    @property
    def flagged(self) -> bool:
        return self._flag.flagged

    @property
    def earth_estimate(self) -> tuple[float, float]:
        """Current estimate of the horizontal Earth field in the world frame (x, y), T."""
        e = self._split.earth
        return (e.real, e.imag)

    @property
    def stats(self) -> DetectorStats:
        return DetectorStats(
            self._samples, self._rejected, self._flags, 0, self._rebases,
            self._split.spread, self._rewarms, self._rear_steel,
        )

    # -- the update -------------------------------------------------------------

    def update(self, s: MagSample, v: float | None = None) -> Detection:
        """Evaluate one sample and return the verdict for it. `v` is the robot's forward
        speed (m/s, from its pose) when known: a reading from the rear sector is taken
        for another robot ahead only while the robot drives forward (docs/detector.md).
        A sample with a non-finite yaw, or a field component not finite or beyond
        `max_field_ut`, is ignored (`stats.rejected`): its verdict repeats the last one."""
        # Reject: `not (a <= b)` is also true for NaN; an absurd reading would ruin sums.
        lim = self.params.max_field
        if not (abs(s.bx) <= lim and abs(s.by) <= lim and abs(s.bz) <= lim
                and math.isfinite(s.yaw)):
            self._rejected += 1
            return self._verdict(s, self._flag.flagged, *self._last)
        self._samples += 1
        k = self._samples
        m = complex(s.bx, s.by)
        u = complex(math.cos(s.yaw), -math.sin(s.yaw))
        ref, flag = self._ref, self._flag
        warm = ref.warm
        # Predict the reference at this yaw; smooth; bearing, with the rear sector folded.
        c, cz, margin = ref.predict(m, u, s.bz, self._split.earth, self._split.unc)
        mag = self._magnitude(c, cz)
        raw, alpha = self._bearing(c, mag, v, k)
        # Decide (never before the window is full).
        if warm:
            self._decide(mag, alpha, raw, margin)
        flagged = flag.flagged
        # The reference's age is bounded, flags or not: start afresh from here.
        if flag.too_old(ref.age(k)):
            self._rewarms += 1
            self._restart()
            return self._verdict(s, False, alpha, mag, None)
        # Admit: queued, it enters the reference after the lag if it was admissible now.
        ref.offer(m, u, s.bz, not warm or flag.admits(mag), flag.clean(mag, margin), k, warm)
        dist = None
        if flagged and mag > 0.0:
            dist = inverse.distance_from_magnitude(mag, self.params.fit_k, self.params.fit_n)
        self._last = (alpha, mag, dist)
        return Detection(s.t, s.seq, flagged, alpha, mag, dist)

    def _magnitude(self, c: complex, cz: float) -> float:
        """|ΔB| of the short moving mean (noise before thresholding); horizontal only
        unless `vertical_axis` (at sensor height an obstacle's ΔBz is zero)."""
        self._smooth.push(c)
        ch = self._smooth.mean()
        if not self.params.vertical_axis:
            return abs(ch)
        self._smooth_z.push(cz)
        return math.hypot(ch.real, ch.imag, self._smooth_z.mean())

    def _bearing(self, c: complex, mag: float, v: float | None, k: int) -> tuple[float, float]:
        """(raw direction, reported bearing α) of the calibrated field (eq. 2, inlined:
        numpy costs more than the law for one sample). It is read off a longer mean than
        the magnitude: near the threshold noise turns the direction far more than it
        changes the length. The rear sector is folded by `RearRule`."""
        al = self._alpha
        al.push(c)
        total = al.total()
        raw = math.atan2(total.imag, total.real)
        return raw, self._rear.bearing(raw, abs(total) / len(al), mag, v, k, self._flag.flagged)

    def _decide(self, mag: float, alpha: float, raw: float, margin: float) -> None:
        change = self._flag.decide(mag, alpha, margin)
        if change is Change.RAISED:
            self._flags += 1
            self._ref.drop_lag()  # the lagged samples saw the obstacle's onset
            self._rear.latch(alpha, raw)
        elif change is Change.REBASE:
            self._rebases += 1
            self._restart()
        if (not self._flag.flagged and mag >= self.params.threshold + margin
                and self._rear.is_rear(raw)):
            self._rear_steel += 1

    def _verdict(
        self, s: MagSample, flagged: bool, alpha: float, mag: float, dist: float | None
    ) -> Detection:
        self._last = (alpha, mag, dist)
        return Detection(s.t, s.seq, flagged, alpha, mag, dist)
