"""Obstacle encounters in a run of detector verdicts (a rising flag up to its fall) and
the pairing of recorded with replayed ones: the pure part of `virgort replay`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from virgort.messages import Detection

# A recorded encounter known only from a transition matches a replayed one whose rise
# is this close (s).
_NEAR_S = 0.5
# ... and is the same when it rose this close (s) at this close a bearing (rad).
_CLOSE_S = 0.05
_CLOSE_RAD = math.radians(0.05)


@dataclass(frozen=True, slots=True)
class Encounter:
    """One obstacle encounter: a rising flag up to its fall. `first`/`last` index the
    replayed samples; α, |ΔB| and distance are those of the rising sample (None where
    the recording does not say, e.g. an encounter known only from a transition)."""

    first: int
    last: int
    t: float  # s since the recording's first message
    alpha: float | None  # rad
    magnitude: float | None  # T
    distance: float | None  # m
    peak: float | None  # T, the largest |ΔB| while flagged

    def as_dict(self) -> dict[str, Any]:
        return {
            "t_s": round(self.t, 4),
            "alpha_deg": None if self.alpha is None else round(math.degrees(self.alpha), 2),
            "magnitude_ut": _ut(self.magnitude), "distance_cm": _cm(self.distance),
            "peak_ut": _ut(self.peak), "samples": self.last - self.first + 1,
        }


def _ut(x: float | None) -> float | None:
    return None if x is None else round(x * 1e6, 2)


def _cm(x: float | None) -> float | None:
    return None if x is None else round(x * 100, 2)


def encounters(verdicts: Sequence[Detection], times: Sequence[float]) -> list[Encounter]:
    """The encounters of a run of per-sample verdicts (`times[i]` is sample i's time)."""
    out: list[Encounter] = []
    start: int | None = None
    peak = 0.0
    for i, d in enumerate(verdicts):
        if d.flagged and start is None:
            start, peak = i, d.magnitude
        elif d.flagged:
            peak = max(peak, d.magnitude)
        if start is not None and (not d.flagged or i == len(verdicts) - 1):
            last = i if d.flagged else i - 1
            s = verdicts[start]
            out.append(Encounter(start, last, times[start], s.alpha, s.magnitude,
                                 s.distance, peak))
            start = None
    return out


@dataclass(frozen=True, slots=True)
class Row:
    """A recorded encounter and the replayed one that overlaps it; `status` is `same`
    (rise on the same sample, same α, |ΔB| and distance), `differs`, `missed` (no
    replayed flag) or `new` (a replayed flag where the recording had none)."""

    status: str
    recorded: Encounter | None
    replayed: Encounter | None

    def as_dict(self) -> dict[str, Any]:
        rec, rep = self.recorded, self.replayed
        out: dict[str, Any] = {
            "status": self.status,
            "recorded": None if rec is None else rec.as_dict(),
            "replayed": None if rep is None else rep.as_dict(),
        }
        if rec is not None and rep is not None:
            out["delta"] = {
                "t_s": round(rep.t - rec.t, 4),
                "alpha_deg": _diff(rep.alpha, rec.alpha, math.degrees, 2),
                "magnitude_ut": _diff(rep.magnitude, rec.magnitude, lambda x: x * 1e6, 2),
                "distance_cm": _diff(rep.distance, rec.distance, lambda x: x * 100, 2),
            }
        return out


def _diff(a: float | None, b: float | None, unit: Any, nd: int) -> float | None:
    return None if a is None or b is None else round(float(unit(a - b)), nd)


def pair(recorded: Sequence[Encounter], replayed: Sequence[Encounter]) -> list[Row]:
    """Match encounters that overlap in samples (or, for one known only from a
    transition, whose rises are within `_NEAR_S`), in time order."""
    rows: list[Row] = []
    used: set[int] = set()
    for rec in recorded:
        match = None
        for j, rep in enumerate(replayed):
            if j in used:
                continue
            overlap = rep.first <= rec.last and rec.first <= rep.last
            near = rec.magnitude is None and abs(rep.t - rec.t) <= _NEAR_S
            if overlap or near:
                match = j
                break
        if match is None:
            rows.append(Row("missed", rec, None))
            continue
        used.add(match)
        rep = replayed[match]
        if rec.magnitude is None:  # known from a transition: its time and α only
            same = (abs(rep.t - rec.t) <= _CLOSE_S and rep.alpha is not None
                    and rec.alpha is not None and abs(rep.alpha - rec.alpha) <= _CLOSE_RAD)
        else:
            same = (rep.first == rec.first and rep.alpha == rec.alpha
                    and rep.magnitude == rec.magnitude and rep.distance == rec.distance)
        rows.append(Row("same" if same else "differs", rec, rep))
    rows += [Row("new", None, rep) for j, rep in enumerate(replayed) if j not in used]
    rows.sort(key=lambda r: (r.recorded or r.replayed or _NONE).t)
    return rows


_NONE = Encounter(0, 0, math.inf, None, None, None, None)


