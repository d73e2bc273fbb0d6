"""The Earth-field split: how much of the horizontal field turns with the yaw.

`split_earth` and `earth_uncertainty` are the pure laws (table-tested); `EarthSplit`
keeps their four exponentially forgotten sums, O(1) per sample (docs/detector.md, "The
reference: a long-memory split plus a lagged window").
"""

from __future__ import annotations

import math

from virgort.detector.params import DetectorParams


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


Sums = tuple[float, complex, complex, complex]


class EarthSplit:
    """The least-squares split m_k = o + u_k·E over a long memory of clean samples.

    `earth` is Ê (world frame, T, x + iy) and `unc` the bound on its error; both stay
    at the prior (and the prior's bound) until `learn` has seen samples, and at 0 when
    yaw compensation is off (then `learn` does nothing).
    """

    __slots__ = ("_bound", "_forget", "_noise", "_on", "_prior", "_sm", "_sp", "_su",
                 "_sw", "_weight", "earth", "unc")

    def __init__(self, p: DetectorParams) -> None:
        self.configure(p)
        self.reset()

    def configure(self, p: DetectorParams) -> None:
        self._on = p.compensate_yaw
        self._prior = p.earth_prior
        self._weight = p.earth_prior_weight
        self._forget = 1.0 - 1.0 / p.earth_memory_samples
        self._bound = p.earth_bound
        self._noise = p.noise

    def reset(self) -> None:
        """Forget every sample: back to the prior."""
        self._sw = 0.0
        self._su = 0j
        self._sm = 0j
        self._sp = 0j
        self.earth = self._prior if self._on else 0j
        self.unc = self._bound if self._on else 0.0

    @property
    def sums(self) -> Sums:
        return (self._sw, self._su, self._sm, self._sp)

    def restore(self, sums: Sums) -> None:
        """Take the sums another split learnt (a retune keeps what turns taught)."""
        self._sw, self._su, self._sm, self._sp = sums
        self.earth = split_earth(
            self._sw, self._su, self._sm, self._sp, self._prior, self._weight
        )
        self.unc = earth_uncertainty(self._sw, self._su, self._bound, self._weight, self._noise)

    @property
    def spread(self) -> float:
        """Yaw spread behind the split, samples."""
        return self._sw - abs(self._su) ** 2 / self._sw if self._sw > 0 else 0.0

    def learn(self, m: complex, u: complex) -> None:
        """Add one clean sample: horizontal field `m` (T) seen at u = e^{-iψ}."""
        if not self._on:
            return
        f = self._forget
        self._sw = f * self._sw + 1.0
        self._su = f * self._su + u
        self._sm = f * self._sm + m
        self._sp = f * self._sp + u.conjugate() * m
        self.earth = split_earth(
            self._sw, self._su, self._sm, self._sp, self._prior, self._weight
        )
        self.unc = earth_uncertainty(self._sw, self._su, self._bound, self._weight, self._noise)
