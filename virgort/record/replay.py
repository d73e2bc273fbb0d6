"""Offline replay of the detector: the recorded magnetometer samples (with their yaw)
and speeds fed again through `Detector`, with the recorded config or a tuned one, and
the result set against what the recording says the detector decided.

Pure: a `Loaded` recording in, a `Replay` report out (no printing, no files). The CLI
(`virgort replay`) formats it. Units are SI here; degrees, µT and cm only in `as_dict`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from virgort.config import VirgoConfig, parse_override, with_overrides
from virgort.detector.detector import Detector
from virgort.errors import ConfigError, UsageError
from virgort.messages import Detection, MagSample
from virgort.record.encounters import Encounter, Row, encounters, pair
from virgort.record.reader import Loaded, Message

# The protocol's modes that a detection enters (the recording's transitions name them).
_ENTERED_ON_DETECTION = ("braking", "stopping")


def detector_overrides(overrides: Sequence[str]) -> list[str]:
    """The `--set` texts, checked to name `detector.*` keys only (the rest of the config
    did not act on the recorded samples). UsageError naming the first other key."""
    for text in overrides:
        path, _ = parse_override(text)
        if path[0] != "detector" or len(path) < 2:
            raise UsageError(f"--set {'.'.join(path)}: only detector.* keys can be "
                             "replayed (the samples were recorded under the rest)",
                             field="set")
    return list(overrides)


def robot_of(rec: Loaded, robot: str | None) -> str:
    """The robot to replay: `robot` if the file has it, else the file's only robot."""
    robots = rec.robots
    if robot is None:
        if len(robots) == 1:
            return robots[0]
        if not robots:
            raise UsageError(f"{rec.path}: no robot's channels in the recording",
                             field="FILE")
        raise UsageError(f"--robot: {rec.path} holds robots {', '.join(robots)}; name one",
                         field="robot")
    if robot not in robots:
        raise UsageError(f"--robot {robot}: not in {rec.path} (robots: "
                         f"{', '.join(robots) or 'none'})", field="robot")
    return robot


# ---------------------------------------------------------------------------- the replay


@dataclass
class Replay:
    """What a replay found; `exact` is None when the recording has no per-sample
    verdicts to compare with."""

    robot: str
    samples: int
    config_source: str
    overrides: list[str]
    speed_source: str  # "detection" (recorded), "pose" (approximate) or "none"
    recorded_source: str | None  # "detection", "transitions" or None
    rows: list[Row]
    compared: int = 0
    mismatches: int = 0
    first_mismatch: dict[str, Any] | None = None
    unevaluated: int = 0  # recorded samples the runtime did not evaluate (dropped)
    retunes: int = 0  # recorded detector changes applied during the replay
    notes: list[str] = field(default_factory=list)
    times: list[float] = field(default_factory=list, repr=False)
    replayed: list[Detection] = field(default_factory=list, repr=False)
    recorded: list[Detection] | None = field(default=None, repr=False)

    @property
    def exact(self) -> bool | None:
        return None if self.recorded is None else self.mismatches == 0

    @property
    def approximate(self) -> bool:
        return self.speed_source != "detection"

    def as_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot, "samples": self.samples,
            "config": self.config_source, "overrides": self.overrides,
            "speed_source": self.speed_source, "approximate": self.approximate,
            "recorded_source": self.recorded_source,
            "verdicts": {"compared": self.compared, "mismatches": self.mismatches,
                         "exact": self.exact, "first_mismatch": self.first_mismatch},
            "unevaluated_samples": self.unevaluated, "retunes": self.retunes,
            "encounters": [r.as_dict() for r in self.rows],
            "missed": sum(r.status == "missed" for r in self.rows),
            "new": sum(r.status == "new" for r in self.rows),
            "notes": self.notes,
        }


def base_config(rec: Loaded, robot: str, fallback: VirgoConfig) -> tuple[VirgoConfig, str]:
    """`fallback` with the detector section the robot ran with (META_CONFIG), or
    `fallback` alone when none was recorded. Only that section is taken, strictly: the
    rest did not act on the samples, and a file from another version may carry keys
    this one does not know."""
    data = rec.config(robot)
    det = None if data is None else data.get("detector")
    if not isinstance(det, dict):
        return fallback, "not recorded: --config or the defaults"
    try:
        return with_overrides(fallback, {"detector": det},
                              source=f"{rec.path} (recorded config)"), "recording"
    except ConfigError as exc:
        raise UsageError(f"{rec.path}: the recorded detector config does not load here: "
                         f"{exc}", field="FILE") from exc


def _sample(d: dict[str, Any]) -> MagSample:
    return MagSample(float(d["t"]), int(d["seq"]), float(d["bx"]), float(d["by"]),
                     float(d["bz"]), float(d["yaw"]), float(d.get("yaw_rate", 0.0)))


def _verdict(d: dict[str, Any]) -> Detection:
    dist = d.get("distance")
    return Detection(float(d["t"]), int(d["seq"]), bool(d["flagged"]), float(d["alpha"]),
                     float(d["magnitude"]), None if dist is None else float(dist))


def _finite(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None


def _mismatch(rec: Detection, rep: Detection) -> str | None:
    """The first field in which two verdicts differ (as the recording writes them)."""
    for name, a, b in (("flagged", rec.flagged, rep.flagged), ("alpha", rec.alpha, rep.alpha),
                       ("magnitude", rec.magnitude, rep.magnitude),
                       ("distance", rec.distance, _finite(rep.distance))):
        if a != b:
            return name
    return None


def _inputs(rec: Loaded, robot: str) -> tuple[
        list[tuple[Message, Message | None]], str, int]:
    """(mag message, its recorded verdict or None) in the order the detector saw them;
    the speed source; how many recorded samples were never evaluated."""
    mags = rec.stream(robot, "mag")
    dets = rec.stream(robot, "detection")
    if not dets:
        return [(m, None) for m in mags], "pose", 0
    by_key = {(m.data["seq"], m.data["t"]): m for m in mags}
    out: list[tuple[Message, Message | None]] = [
        (by_key[k], d) for d in dets if (k := (d.data["seq"], d.data["t"])) in by_key]
    return out, "detection", len(mags) - len(out)


def _recorded_config_changes(rec: Loaded, robot: str) -> list[tuple[int, dict[str, Any]]]:
    """(log time, {"detector.key": value}) of every recorded change of detector keys."""
    out = []
    for m in rec.stream(robot, "events"):
        body = m.data.get("body") or {}
        kind = m.data.get("kind") or body.get("type")
        changes = body.get("changes")
        if kind == "config" and isinstance(changes, dict):
            det = {k: v for k, v in changes.items() if str(k).startswith("detector.")}
            if det:
                out.append((m.log_ns, det))
    return out


def _nested(changes: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in changes.items():
        node = out
        *head, last = str(key).split(".")
        for k in head:
            node = node.setdefault(k, {})
        node[last] = value
    return out


def _recorded_encounters(rec: Loaded, robot: str, recorded: list[Detection] | None,
                         times: list[float], log: list[int], zero: int
                         ) -> tuple[list[Encounter], str | None]:
    if recorded is not None:
        return encounters(recorded, times), "detection"
    out = []
    moves = transitions(rec, robot)
    for log_ns, tr in moves:
        if tr.get("to") in _ENTERED_ON_DETECTION and tr.get("from") != tr.get("to"):
            i = next((k for k, ns in enumerate(log) if ns >= log_ns), max(len(log) - 1, 0))
            a = tr.get("alpha_deg")
            out.append(Encounter(i, i, (log_ns - zero) / 1e9,
                                 None if a is None else math.radians(float(a)),
                                 None, None, None))
    return out, ("transitions" if moves else None)


def transitions(rec: Loaded, robot: str) -> list[tuple[int, dict[str, Any]]]:
    """(log time, transition) of the protocol's changes of mode: the runtime's
    transitions channel, or else the `transition` events of the event stream (what a
    recorder on the wire sees)."""
    own = rec.stream(robot, "transitions")
    if own:
        return [(m.log_ns, m.data) for m in own]
    out = []
    for m in rec.stream(robot, "events"):
        body = m.data.get("body") or {}
        if (m.data.get("kind") or body.get("type")) == "transition":
            out.append((m.log_ns, body))
    return out


def replay(rec: Loaded, robot: str, overrides: Sequence[str] = (),
           fallback: VirgoConfig | None = None) -> Replay:
    """Run the detector again over `robot`'s recorded samples (see the module doc)."""
    overrides = detector_overrides(overrides)
    base, source = base_config(rec, robot, fallback or VirgoConfig())
    cfg = with_overrides(base, overrides) if overrides else base
    inputs, speed_source, unevaluated = _inputs(rec, robot)
    if not inputs:
        raise UsageError(f"{rec.path}: robot {robot} has no magnetometer samples to replay",
                         field="FILE")
    poses = rec.stream(robot, "pose")
    if speed_source == "pose" and not poses:
        speed_source = "none"
    changes = _recorded_config_changes(rec, robot)
    zero = rec.zero_ns()
    det = Detector(cfg.detector)
    replayed: list[Detection] = []
    recorded: list[Detection] | None = [] if speed_source == "detection" else None
    times: list[float] = []
    log: list[int] = []
    report = Replay(robot, len(inputs), source, overrides, speed_source, None, [],
                    unevaluated=unevaluated)
    pi = 0
    v: float | None = None
    for mag, verdict in inputs:
        while changes and changes[0][0] <= mag.log_ns:
            base = with_overrides(base, _nested(changes.pop(0)[1]),
                                  source=f"{rec.path} (recorded config change)")
            cfg = with_overrides(base, overrides) if overrides else base
            det.retune(cfg.detector)
            report.retunes += 1
        if verdict is not None:
            raw = verdict.data.get("v")
            v = None if raw is None else float(raw)
        else:
            while pi < len(poses) and poses[pi].log_ns <= mag.log_ns:
                v = float(poses[pi].data.get("v", 0.0))
                pi += 1
        s = _sample(mag.data)
        out = det.update(s, v)
        replayed.append(out)
        times.append((mag.log_ns - zero) / 1e9)
        log.append(mag.log_ns)
        if verdict is not None and recorded is not None:
            r = _verdict(verdict.data)
            recorded.append(r)
            report.compared += 1
            bad = _mismatch(r, out)
            if bad is not None:
                report.mismatches += 1
                if report.first_mismatch is None:
                    report.first_mismatch = {"t_s": round(times[-1], 4), "seq": s.seq,
                                             "field": bad}
    rec_enc, report.recorded_source = _recorded_encounters(rec, robot, recorded, times,
                                                           log, zero)
    report.rows = pair(rec_enc, encounters(replayed, times))
    report.times, report.replayed, report.recorded = times, replayed, recorded
    _notes(report, rec, robot)
    return report


def _notes(r: Replay, rec: Loaded, robot: str) -> None:
    if rec.truncated:
        r.notes.append("the file ends early (its writer did not close it): replayed up to "
                       "where it is damaged")
    if r.speed_source == "pose":
        r.notes.append("no detection channel: the speed given to the detector is the last "
                       "recorded pose's at or before each sample, so the result is "
                       "approximate")
    elif r.speed_source == "none":
        r.notes.append("no detection or pose channel: the detector ran without a speed "
                       "(the rear-sector rule cannot tell a robot ahead); approximate")
    if r.config_source != "recording":
        r.notes.append("the recording carries no config for this robot: replayed with "
                       "--config or the defaults")
    if r.recorded_source is None:
        r.notes.append("nothing in the recording says what the detector decided: "
                       "every replayed encounter is listed as new")
    elif r.recorded_source == "transitions":
        r.notes.append("recorded encounters are the avoidance transitions (no per-sample "
                       "verdicts in the recording)")
    if r.unevaluated:
        r.notes.append(f"{r.unevaluated} recorded samples have no verdict (the runtime "
                       "did not evaluate them) and were left out, as the runtime did")
    if r.retunes:
        r.notes.append(f"{r.retunes} detector change(s) recorded during the run were "
                       "applied at their times (--set wins over them)")
