"""Tables for the detector's parts (virgort/detector/): the moving mean, the lagged
reference and its invariant, the flag logic and the rear-sector rule, each on literal
inputs with no detector around them."""

from __future__ import annotations

import math
import random

import pytest

from virgort.config import DetectorConfig
from virgort.detector import (
    Change,
    DetectorParams,
    EarthSplit,
    FlagState,
    LaggedReference,
    MovingMean,
    RearRule,
)

UT = 1e-6
P = DetectorParams.from_config(DetectorConfig())


def test_params_are_si() -> None:
    """µT → T, degrees → rad, the prior as a complex number, k in T·m^n."""
    p = DetectorParams.from_config(DetectorConfig(earth_prior_ut=(20.0, -30.0)))
    assert (p.threshold, p.release, p.admit) == pytest.approx((25e-6, 15e-6, 12e-6))
    assert p.frontal_sector == pytest.approx(math.pi / 2)
    assert p.robot_sector == pytest.approx(math.pi / 3)
    assert p.earth_prior == pytest.approx(complex(20e-6, -30e-6))
    assert p.fit_k == pytest.approx(5200e-6 * 0.01**3)


@pytest.mark.parametrize(("n", "pushed", "mean", "total"), [
    (3, [1.0], 1.0, 1.0),
    (3, [1.0, 2.0, 6.0], 3.0, 9.0),
    (3, [1.0, 2.0, 6.0, 10.0], 6.0, 18.0),  # the oldest has left
    (1, [5.0, 7.0], 7.0, 7.0),
])
def test_moving_mean(n: int, pushed: list[float], mean: float, total: float) -> None:
    mm = MovingMean(n, 0.0)
    for x in pushed:
        mm.push(x)
    assert (mm.mean(), mm.total(), len(mm)) == (mean, total, min(n, len(pushed)))


def _reference(n: int = 4, lag: int = 2) -> tuple[LaggedReference, list[tuple[complex, complex]]]:
    learnt: list[tuple[complex, complex]] = []
    return LaggedReference(n, lag, lambda m, u: learnt.append((m, u))), learnt


def test_reference_fills_at_once_then_lags() -> None:
    """Before warm-up a sample enters at once; after, it waits `lag` newer samples; only
    clean ones teach the split, only admissible ones enter the window."""
    ref, learnt = _reference(n=4, lag=2)
    for k in range(1, 5):
        assert not ref.warm
        ref.offer(complex(k, 0), 1 + 0j, 0.0, True, k != 2, k, ref.warm)
    assert ref.warm and [m.real for m, _ in learnt] == [1, 3, 4]
    ref.offer(10j, 1 + 0j, 0.0, False, True, 5, True)  # held out, queued
    ref.offer(20j, 1 + 0j, 0.0, True, False, 6, True)
    assert len(learnt) == 3  # both still in the lag
    ref.offer(30j, 1 + 0j, 0.0, True, True, 7, True)  # sample 5 leaves: learnt, not admitted
    assert learnt[-1] == (10j, 1 + 0j)
    c, _, _ = ref.predict(0j, 1 + 0j, 0.0, 0j, 0.0)
    assert c == -(1 + 2 + 3 + 4) / 4  # the window still holds samples 1–4


def test_reference_predicts_at_the_current_yaw() -> None:
    """With Ê = E the reference is o + u·E at the new yaw, whatever yaws filled it; the
    margin is the Earth error times the yaw extrapolation |u − ū|."""
    o, e = complex(100e-6, -50e-6), complex(30e-6, 20e-6)
    ref, _ = _reference(n=4, lag=0)
    for k, psi in enumerate((0.0, 0.1, 0.2, 0.3), start=1):
        u = complex(math.cos(psi), -math.sin(psi))
        ref.offer(o + u * e, u, 7e-6, True, True, k, ref.warm)
    u = complex(math.cos(2.0), -math.sin(2.0))
    c, cz, margin = ref.predict(o + u * e, u, 7e-6, e, 1e-6)
    assert abs(c) < 1e-18 and abs(cz) < 1e-18
    ubar = sum(complex(math.cos(p), -math.sin(p)) for p in (0.0, 0.1, 0.2, 0.3)) / 4
    assert margin == pytest.approx(1e-6 * abs(u - ubar))


def test_reference_sums_equal_the_entries() -> None:
    """The invariant: after thousands of admits of wild values the running sums still
    predict what the window's entries give (re-summed every 4·n admits)."""
    rng = random.Random(1)
    ref, _ = _reference(n=8, lag=3)
    kept: list[tuple[complex, complex, float]] = []
    for k in range(1, 5001):
        m = complex(rng.uniform(-1e-3, 1e-3), rng.uniform(-1e-3, 1e-3))
        u = complex(math.cos(k), -math.sin(k))
        bz = rng.uniform(-1e-3, 1e-3)
        kept.append((m, u, bz))
        ref.offer(m, u, bz, True, False, k, ref.warm)
    window = kept[-3 - 8:-3]  # the last 3 are still in the lag
    e = complex(30e-6, -10e-6)
    c, cz, _ = ref.predict(0j, 1 + 0j, 0.0, e, 0.0)
    want_m = sum(w[0] for w in window) / 8
    want_u = sum(w[1] for w in window) / 8
    assert c == pytest.approx(-((want_m - e * want_u) + e), abs=1e-15)
    assert cz == pytest.approx(-sum(w[2] for w in window) / 8, abs=1e-15)
    assert ref.age(5001) == 5001 - (5000 - 3 - 8 + 1 + 4)


def test_reference_age_is_zero_until_full() -> None:
    ref, _ = _reference(n=4, lag=0)
    ref.offer(0j, 1 + 0j, 0.0, True, True, 1, False)
    assert ref.age(1000) == 0


T, R = P.threshold, P.release


@pytest.mark.parametrize(("steps", "changes", "flagged"), [
    # (|ΔB|, α, margin) per sample → what decide returned, flag after the last
    ([(T, 0.0, 0.0)] * 3, [Change.NONE, Change.NONE, Change.RAISED], True),  # min run 3
    ([(T, 0.0, 0.0), (T * 0.99, 0.0, 0.0), (T, 0.0, 0.0), (T, 0.0, 0.0)],
     [Change.NONE] * 4, False),  # a dip restarts the run
    ([(T, 2.0, 0.0)] * 5, [Change.NONE] * 5, False),  # outside ±90°: never raised
    ([(T, 0.0, 1e-6)] * 5, [Change.NONE] * 5, False),  # the margin raises the threshold
    ([(T, 0.0, 0.0)] * 3 + [(R, 3.0, 0.0), (R * 0.99, 0.0, 0.0)],
     [Change.NONE, Change.NONE, Change.RAISED, Change.NONE, Change.CLEARED], False),
    ([(T, 0.0, 0.0)] * 3 + [(R * 1.5, 0.0, R)],
     [Change.NONE, Change.NONE, Change.RAISED, Change.CLEARED], False),  # margin clears
])
def test_flag_hysteresis_run_and_gate(
    steps: list[tuple[float, float, float]], changes: list[Change], flagged: bool
) -> None:
    f = FlagState(P)
    assert [f.decide(*s) for s in steps] == changes
    assert f.flagged is flagged


def test_flag_held_too_long_asks_for_a_rebase() -> None:
    p = DetectorParams.from_config(DetectorConfig(max_flag_samples=5))
    f = FlagState(p)
    got = [f.decide(T, 0.0, 0.0) for _ in range(3 + 6)]
    assert got[2] is Change.RAISED and got[3:8] == [Change.NONE] * 5
    assert got[8] is Change.REBASE


@pytest.mark.parametrize(("flagged", "mag", "margin", "admits", "clean"), [
    (False, 11e-6, 0.0, True, True),
    (False, 12e-6, 0.0, False, True),  # at admit: held out, still clean
    (False, 24e-6, 2e-6, False, True),
    (False, 26e-6, 0.0, False, False),
    (True, 1e-6, 0.0, False, False),  # nothing enters while flagged
])
def test_what_may_enter_the_reference(
    flagged: bool, mag: float, margin: float, admits: bool, clean: bool
) -> None:
    f = FlagState(P)
    f.flagged = flagged
    assert (f.admits(mag), f.clean(mag, margin)) == (admits, clean)


def test_age_bound_only_without_a_flag() -> None:
    f = FlagState(P)
    assert not f.too_old(P.hold_max_samples) and f.too_old(P.hold_max_samples + 1)
    f.flagged = True
    assert not f.too_old(10**6)


def _rear_reading(rule: RearRule, raw: float, v: float | None, grow: float) -> float:
    """41 samples whose mean magnitude grows by `grow` overall; the last bearing."""
    out = raw
    for i in range(41):
        out = rule.bearing(raw, 20e-6 * grow ** (i / 40), 20e-6, v, 1000 + i, False)
    return out


@pytest.mark.parametrize(("raw", "v", "grow", "mirrored"), [
    (3.0, 0.03, 1.2, True),  # behind, driving forward, growing: a robot ahead
    (-3.0, 0.03, 1.2, True),
    (3.0, 0.03, 1.05, False),  # not growing enough: steel
    (3.0, 0.0, 1.2, False),  # standing: cannot tell, no mirror
    (3.0, None, 1.2, False),  # speed unknown
    (3.0, -0.03, 1.2, False),  # backing up
    (1.5, 0.03, 1.2, False),  # not in the rear sector
])
def test_rear_rule_mirrors_only_on_evidence(
    raw: float, v: float | None, grow: float, mirrored: bool
) -> None:
    out = _rear_reading(RearRule(P), raw, v, grow)
    assert out == (raw - math.copysign(math.pi, raw) if mirrored else raw)


def test_rear_rule_never_mirrors_toward_recent_steel() -> None:
    """Steel seen on the left (unmirrored, ≥ release) in the last 240 samples: a growing
    rear reading on the left is not mirrored; 241 samples later it is."""
    rule = RearRule(P)
    rule.bearing(0.5, 20e-6, R, 0.03, 1000 - 41, False)  # steel, left front
    assert _rear_reading(rule, 3.0, 0.03, 1.2) == 3.0
    rule = RearRule(P)
    rule.bearing(0.5, 20e-6, R, 0.03, 1000 - 241, False)
    assert _rear_reading(rule, 3.0, 0.03, 1.2) == pytest.approx(3.0 - math.pi)


def test_rear_rule_latches_at_the_flag() -> None:
    rule = RearRule(P)
    rule.latch(3.0 - math.pi, 3.0)
    assert rule.bearing(2.0, 1e-6, 1e-6, None, 1, True) == pytest.approx(2.0 - math.pi)
    rule.latch(0.3, 0.3)
    assert rule.bearing(2.0, 1e-6, 1e-6, None, 2, True) == 2.0


def test_earth_split_learns_e_from_turns() -> None:
    """m = o + u·E seen at many yaws: Ê moves from the prior (0) to E within its error
    bound, which shrinks from 60 µT to under 2; without compensation Ê stays 0."""
    o, e = complex(200e-6, -100e-6), complex(35e-6, -20e-6)
    split = EarthSplit(P)
    assert split.earth == 0j and split.unc == P.earth_bound
    for k in range(2000):
        u = complex(math.cos(k * 0.01), -math.sin(k * 0.01))
        split.learn(o + u * e, u)
    assert abs(split.earth - e) <= split.unc < 2e-6 and split.spread > 500
    off = EarthSplit(DetectorParams.from_config(DetectorConfig(compensate_yaw=False)))
    off.learn(o + e, 1 + 0j)
    assert (off.earth, off.unc, off.spread) == (0j, 0.0, 0.0)
