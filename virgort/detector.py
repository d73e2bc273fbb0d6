"""The obstacle detector (paper §2.3): calibrated field = sample − moving reference.

The sensing task feeds it one `MagSample` at a time and publishes the `Detection` it
returns; it owns no clock and does no I/O. Design and figures: docs/detector.md.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from virgort.config import DetectorConfig
from virgort.magnetics import inverse
from virgort.messages import Detection, MagSample
from virgort.units import UT

# Telling another robot ahead from steel behind (docs/detector.md, "Steel behind or a
# robot ahead"). A reading from the rear sector is mirrored into a robot ahead only on
# evidence that static steel cannot give: the robot drives forward faster than
# ROBOT_MIN_FORWARD_MPS and |ΔB| grew by ROBOT_GROWTH over the last ROBOT_GROWTH_SAMPLES
# (steel at a bearing beyond 90° recedes from a robot driving forward), and no steel was
# seen on that side (unmirrored, ≥ release level) in the last STEEL_MEMORY_SAMPLES: the
# mirror turns the robot toward the reading's side, so never toward known steel.
ROBOT_MIN_FORWARD_MPS = 0.005
ROBOT_GROWTH = 1.1
ROBOT_GROWTH_SAMPLES = 40
STEEL_MEMORY_SAMPLES = 240


# ---------------------------------------------------------------------------
# Pure laws


def split_earth(
    w: float, s: complex, m: complex, p: complex, prior: complex, weight: float
) -> complex:
    """World-frame horizontal Earth field E from weighted sums of the model
    m_k = o + u_k·E (u_k = e^{-iψ_k}, o body-fixed), regularised toward `prior`.

    The sums are w = Σw_k, s = Σw_k·u_k, m = Σw_k·m_k, p = Σw_k·conj(u_k)·m_k. The
    denominator minus `weight` is the yaw spread seen, in samples: without spread
    the data cannot tell o from E, and the prior decides (`weight` > 0 keeps it finite).
    """
    if w <= 0.0:
        return prior
    spread = w - (s.real * s.real + s.imag * s.imag) / w
    return (p - s.conjugate() * m / w + weight * prior) / (max(spread, 0.0) + weight)


def earth_uncertainty(
    w: float, s: complex, bound: float, weight: float, noise: float
) -> float:
    """A bound on the error of `split_earth`'s result, T: the prior's share of its own
    error bound plus three standard errors of the noise over the yaw spread seen."""
    spread = max(w - (s.real * s.real + s.imag * s.imag) / w, 0.0) if w > 0.0 else 0.0
    total = spread + weight
    return bound * weight / total + 3.0 * noise / math.sqrt(total)


# ---------------------------------------------------------------------------
# The stateful detector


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
    from a long-memory least-squares split, the body-fixed part from a lagged window.
    Samples enter the window only after `lag_samples` newer ones, and only if they
    were neither flagged nor above `admit_ut` when they arrived.
    """

    def __init__(self, cfg: DetectorConfig):
        self._configure(cfg)
        self.reset()

    def _configure(self, cfg: DetectorConfig) -> None:
        self.cfg = cfg
        self._window_n = cfg.window_samples
        self._lag_n = cfg.lag_samples
        self._smooth_n = cfg.smooth_samples
        self._alpha_n = cfg.alpha_samples
        self._threshold = cfg.threshold_ut * UT
        self._release = cfg.release_ut * UT
        self._admit = cfg.admit_ut * UT
        self._sector = math.radians(cfg.frontal_sector_deg)
        self._robot_rear = math.pi - math.radians(cfg.robot_sector_deg)
        self._vertical = cfg.vertical_axis
        self._max_field = cfg.max_field_ut * UT
        self._compensate = cfg.compensate_yaw
        prior = cfg.earth_prior_ut or (0.0, 0.0)
        self._prior = complex(prior[0], prior[1]) * UT
        self._prior_weight = cfg.earth_prior_weight_samples
        self._forget = 1.0 - 1.0 / cfg.earth_memory_samples
        self._k_si = inverse.k_si(cfg.fit_k_ut_cm3, cfg.fit_n)
        self._earth_bound = cfg.earth_bound_ut * UT
        self._noise = cfg.noise_ut * UT
        self._hold_max = cfg.hold_max_samples

    # -- state ----------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything, the Earth-field split included; warm up again."""
        self._clear_reference()
        # Earth-field split: exponentially forgotten sums (see `split_earth`).
        self._sw = 0.0
        self._su = 0j
        self._sm = 0j
        self._sp = 0j
        self._earth = self._prior if self._compensate else 0j
        self._earth_unc = self._earth_bound if self._compensate else 0.0
        self._samples = 0
        self._rejected = 0
        self._flags = 0
        self._forced = 0
        self._rebases = 0
        self._rewarms = 0
        self._rear_steel = 0
        # Sample count when steel (an unmirrored reading ≥ release) was last seen on the
        # left (index 0) and on the right (index 1).
        self._steel_at = [-(10**9), -(10**9)]

    def retune(self, cfg: DetectorConfig) -> None:
        """Take a new config and re-warm, keeping what turns taught about the Earth
        field (the split is a property of robot and site, not of thresholds)."""
        kept = (self._sw, self._su, self._sm, self._sp)
        self._configure(cfg)
        self.reset()
        if self._compensate:
            self._sw, self._su, self._sm, self._sp = kept
            self._update_split()

    def _clear_reference(self) -> None:
        # Window entries are (m, u, bz, k): horizontal field as complex, e^{-iψ},
        # vertical, and the sample count when it arrived (the reference's age).
        self._window: deque[tuple[complex, complex, float, int]] = deque()
        self._win_m = 0j
        self._win_u = 0j
        self._win_z = 0.0
        self._since_resum = 0
        # Lag entries are (m, u, bz, admissible, clean, k).
        self._lag: deque[tuple[complex, complex, float, bool, bool, int]] = deque()
        # Short histories of the calibrated value, summed afresh each time (a few
        # values; running sums would keep the rounding of one absurd reading).
        self._smooth: deque[complex] = deque()
        self._smooth_z: deque[float] = deque()
        self._al: deque[complex] = deque()
        self._flagged = False
        self._run = 0
        self._flag_len = 0
        # |mean calibrated vector| over the alpha window, for the growth evidence.
        self._mag_hist: deque[float] = deque()
        # How the raised flag was read: True = another robot (α mirrored).
        self._flag_robot = False
        # alpha, magnitude, distance of the last verdict
        self._last: tuple[float, float, float | None] = (0.0, 0.0, None)

    @property
    def warmed_up(self) -> bool:
        """True once the reference window is full; no flag is raised before."""
        return len(self._window) >= self._window_n

    @property
    def flagged(self) -> bool:
        return self._flagged

    @property
    def earth_estimate(self) -> tuple[float, float]:
        """Current estimate of the horizontal Earth field in the world frame (x, y), T."""
        return (self._earth.real, self._earth.imag)

    @property
    def stats(self) -> DetectorStats:
        spread = self._sw - abs(self._su) ** 2 / self._sw if self._sw > 0 else 0.0
        return DetectorStats(
            self._samples, self._rejected, self._flags, self._forced, self._rebases, spread,
            self._rewarms, self._rear_steel,
        )

    # -- the update -------------------------------------------------------------

    def update(self, s: MagSample, v: float | None = None) -> Detection:
        """Evaluate one sample and return the verdict for it. `v` is the robot's forward
        speed (m/s, from its pose) when known: a reading from the rear sector is taken
        for another robot ahead only while the robot drives forward (docs/detector.md).

        A sample with a non-finite yaw, or a field component that is not finite or
        beyond `max_field_ut`, is ignored (counted in `stats.rejected`); the verdict
        returned for it repeats the last one.
        """
        bx, by, bz, yaw = s.bx, s.by, s.bz, s.yaw
        lim = self._max_field
        # `not (a <= b)` is also true for NaN; an absurd reading would ruin the sums.
        if not (
            abs(bx) <= lim and abs(by) <= lim and abs(bz) <= lim and math.isfinite(yaw)
        ):
            self._rejected += 1
            alpha, mag, dist = self._last
            return Detection(s.t, s.seq, self._flagged, alpha, mag, dist)
        self._samples += 1
        m = complex(bx, by)
        u = complex(math.cos(yaw), -math.sin(yaw))
        earth = self._earth

        # Calibrated value against the reference predicted at this yaw.
        n = len(self._window)
        if n:
            inv = 1.0 / n
            c = m - ((self._win_m - earth * self._win_u) * inv + u * earth)
            cz = bz - self._win_z * inv
            # How far the reference extrapolates in yaw, times what E may still be
            # wrong by: the error a turn can make before the split is known.
            margin = self._earth_unc * abs(u - self._win_u * inv)
        else:
            c, cz, margin = 0j, 0.0, 0.0

        # Short moving average of the calibrated vector (noise before thresholding).
        sm = self._smooth
        sm.append(c)
        if len(sm) > self._smooth_n:
            sm.popleft()
        ch = sum(sm, 0j) / len(sm)
        smz = self._smooth_z
        smz.append(cz)
        if len(smz) > self._smooth_n:
            smz.popleft()
        chz = sum(smz) / len(smz)
        mag = math.hypot(ch.real, ch.imag, chz) if self._vertical else abs(ch)
        # The bearing (eq. 2, `inverse.approach_angle`, inlined: numpy costs more than
        # the law for one sample) is read off a longer average than the magnitude: near
        # the threshold noise turns the direction far more than it changes the length.
        al = self._al
        al.append(c)
        if len(al) > self._alpha_n:
            al.popleft()
        al_h = sum(al, 0j)
        raw = math.atan2(al_h.imag, al_h.real)
        alpha = self._interpret(raw, abs(al_h) / len(al), mag, v)

        warm = n >= self._window_n
        if warm:
            was = self._flagged
            self._decide(mag, alpha, margin)
            if self._flagged and not was:
                self._flag_robot = alpha != raw
            if (not self._flagged and abs(raw) > self._robot_rear
                    and mag >= self._threshold + margin):
                self._rear_steel += 1
        flagged = self._flagged

        # Where this sample goes: held out while flagged or still well above noise
        # (so the tail of an obstacle is never averaged into the reference, which
        # would make a phantom pointing the other way once the obstacle is gone).
        admissible = not warm or (not flagged and mag < self._admit)
        win = self._window
        if (len(win) >= self._window_n and not flagged
                and self._samples - win[len(win) // 2][3] > self._hold_max):
            # Half the reference is older than the bound, flags or not: a phantom that
            # keeps crossing the threshold (each flag used to restart the count) or
            # a lasting change of the background, with a rare sample slipping in.
            # Start afresh from here (the Earth split is kept).
            self._rewarm()
            self._last = (alpha, mag, None)
            return Detection(s.t, s.seq, False, alpha, mag, None)
        clean = not flagged and mag < self._threshold + margin
        lag = self._lag
        lag.append((m, u, bz, admissible, clean, self._samples))
        if not warm:
            while lag:
                self._admit_entry(*lag.popleft())
        elif len(lag) > self._lag_n:
            self._admit_entry(*lag.popleft())

        dist = None
        if flagged and mag > 0.0:
            dist = inverse.distance_from_magnitude(mag, self._k_si, self.cfg.fit_n)
        self._last = (alpha, mag, dist)
        return Detection(s.t, s.seq, flagged, alpha, mag, dist)

    def _rewarm(self) -> None:
        """Drop the reference (not the Earth split) and warm up again from here."""
        self._rewarms += 1
        self._clear_reference()

    def _interpret(self, raw: float, mean_mag: float, mag: float, v: float | None) -> float:
        """The bearing to report for the raw direction `raw` of the calibrated field:
        `raw` itself (steel bends the field toward itself), or mirrored by 180° when the
        evidence says it is another robot ahead (its magnets push field away from it)."""
        hist = self._mag_hist
        hist.append(mean_mag)
        if len(hist) > ROBOT_GROWTH_SAMPLES + 1:
            hist.popleft()
        k = self._samples
        side = 0 if raw >= 0.0 else 1
        rear = abs(raw) > self._robot_rear
        if self._flagged:
            # Decided when the flag rose: a robot stays a robot while the turn moves
            # it round to the side, steel stays steel.
            if self._flag_robot:
                return raw - math.copysign(math.pi, raw)
            if mag >= self._release:
                self._steel_at[side] = k
            return raw
        if not rear:
            if mag >= self._release:
                self._steel_at[side] = k
            return raw
        forward = v is not None and v > ROBOT_MIN_FORWARD_MPS
        grows = len(hist) > ROBOT_GROWTH_SAMPLES and hist[-1] >= ROBOT_GROWTH * hist[0]
        if forward and grows and k - self._steel_at[side] > STEEL_MEMORY_SAMPLES:
            return raw - math.copysign(math.pi, raw)
        return raw

    def _decide(self, mag: float, alpha: float, margin: float) -> None:
        """Hysteresis, minimum run and frontal gating on the smoothed magnitude;
        `margin` raises the threshold by what the yaw compensation may still get wrong."""
        if self._flagged:
            self._flag_len += 1
            # While the split is unknown a turn alone can look like an obstacle, so
            # the flag is not held by what the margin may explain (else it sticks).
            if mag < self._release + margin:
                self._flagged = False
                self._run = 0
            elif self._flag_len > self.cfg.max_flag_samples:
                # A "flag" this long is a lasting change of the background (the robot
                # was moved, a magnet shifted), not an obstacle: start again.
                self._rebases += 1
                self._clear_reference()
            return
        if mag >= self._threshold + margin and abs(alpha) <= self._sector:
            self._run += 1
            if self._run >= self.cfg.min_run:
                self._flagged = True
                self._flags += 1
                self._flag_len = 0

                # The lagged samples saw the obstacle's onset: never let them in.
                self._lag.clear()
        else:
            self._run = 0

    def _update_split(self) -> None:
        self._earth = split_earth(
            self._sw, self._su, self._sm, self._sp, self._prior, self._prior_weight
        )
        self._earth_unc = earth_uncertainty(
            self._sw, self._su, self._earth_bound, self._prior_weight, self._noise
        )

    def _admit_entry(
        self, m: complex, u: complex, bz: float, admissible: bool, clean: bool, k: int
    ) -> None:
        if clean and self._compensate:
            f = self._forget
            self._sw = f * self._sw + 1.0
            self._su = f * self._su + u
            self._sm = f * self._sm + m
            self._sp = f * self._sp + u.conjugate() * m
            self._update_split()
        if not admissible:
            return
        win = self._window
        win.append((m, u, bz, k))
        self._win_m += m
        self._win_u += u
        self._win_z += bz
        if len(win) > self._window_n:
            om, ou, oz, _ = win.popleft()
            self._win_m -= om
            self._win_u -= ou
            self._win_z -= oz
        self._since_resum += 1
        if self._since_resum >= 4 * self._window_n:
            # Running sums drift by rounding; re-add them now and then.
            self._since_resum = 0
            self._win_m = sum((e[0] for e in win), 0j)
            self._win_u = sum((e[1] for e in win), 0j)
            self._win_z = math.fsum(e[2] for e in win)
