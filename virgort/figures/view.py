"""What a figure shows, as plain data: one `RunView` built either from an in-process
scenario run (`from_result`) or from a recording (`from_recording`, `from_replay`), so
`virgort demo`, `scenario --plot`, `plot` and `replay --plot` draw through one code path
(`figures.draw`). SI units here; the drawing converts to cm, µT and degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from virgort.harness import ScenarioResult
    from virgort.record.reader import Loaded, Message
    from virgort.record.replay import Replay

XY = tuple[float, float]


@dataclass
class Series:
    """Per-sample detector output over time (s since the recording's first message)."""

    t: list[float] = field(default_factory=list)
    magnitude: list[float] = field(default_factory=list)  # T
    alpha: list[float] = field(default_factory=list)  # rad
    flagged: list[bool] = field(default_factory=list)
    label: str = "detector"


@dataclass
class RobotView:
    robot: str
    path: list[tuple[float, float, float]] = field(default_factory=list)  # (t s, x m, y m)
    start: XY | None = None
    waypoints: list[XY] = field(default_factory=list)  # the last one is the target
    detections: list[XY] = field(default_factory=list)  # where the obstacle was flagged
    intermediates: list[XY] = field(default_factory=list)  # P_I of each avoidance
    signal: Series | None = None  # the calibrated field and flag per sample
    signal_recorded: Series | None = None  # replay: what the recording says, for comparison
    wheels: list[tuple[float, float, float]] = field(default_factory=list)  # (t, l, r) m/s
    modes: list[tuple[float, str]] = field(default_factory=list)  # (t, avoidance mode)


@dataclass
class RunView:
    name: str
    robots: list[RobotView]
    obstacles: list[dict[str, Any]] = field(default_factory=list)  # scenario obstacle specs
    shell_radius_m: float = 0.03
    threshold: float | None = None  # T, the detector's threshold, when known
    success: bool | None = None
    missing: list[str] = field(default_factory=list)  # what the source could not give


# ---------------------------------------------------------------------------- in-process


def from_result(result: ScenarioResult) -> RunView:
    """A scenario run: the path trace, waypoints, start, and each avoidance's
    detection point and P_I (the run keeps no per-sample field series)."""
    robots = []
    for r in result.robots:
        events = r.avoidance_events
        robots.append(RobotView(
            r.robot, path=[(p[0], p[1], p[2]) for p in r.trace], start=r.start,
            waypoints=list(r.waypoints),
            detections=[(e["x_m"], e["y_m"]) for e in events],
            intermediates=[(e["intermediate"][0], e["intermediate"][1]) for e in events
                           if e.get("intermediate")]))
    return RunView(result.name, robots, list(result.obstacles),
                   result.config.robot.shell_radius_m,
                   result.config.detector.threshold_ut * 1e-6, result.success)


# ---------------------------------------------------------------------------- recordings


def _at(stream: list[Message], log_ns: int) -> Message | None:
    """The last message of `stream` (log-time order) at or before `log_ns`."""
    lo, hi = 0, len(stream)
    while lo < hi:
        mid = (lo + hi) // 2
        if stream[mid].log_ns <= log_ns:
            lo = mid + 1
        else:
            hi = mid
    return stream[lo - 1] if lo else (stream[0] if stream else None)


def _series(msgs: list[Message], zero: int, label: str) -> Series:
    s = Series(label=label)
    for m in msgs:
        d = m.data
        s.t.append((m.log_ns - zero) / 1e9)
        s.magnitude.append(float(d["magnitude"]))
        s.alpha.append(float(d["alpha"]))
        s.flagged.append(bool(d["flagged"]))
    return s


def _rises(s: Series) -> list[int]:
    return [i for i, f in enumerate(s.flagged) if f and (i == 0 or not s.flagged[i - 1])]


def _world_robot(world: dict[str, Any] | None, robot: str) -> dict[str, Any]:
    """`robot`'s entry in the world record; a world of one robot is that robot's (a
    scenario file names its robot `r1` whatever id the runtime was given)."""
    entries = [r for r in (world or {}).get("robots") or [] if isinstance(r, dict)]
    for r in entries:
        if str(r.get("id", r.get("robot"))) == robot:
            return r
    return entries[0] if len(entries) == 1 else {}


def scenario_world(path: str) -> dict[str, Any]:
    """The world record of a scenario file (obstacles, starts, waypoints), for a
    recording that has none (`virgort plot --scenario`)."""
    from virgort.harness import scenario_config
    from virgort.record.scenario import scenario_world as world_of
    from virgort.sim.scenario import load_scenario

    scen = load_scenario(path)
    return world_of(scen, scenario_config(scen, source=path))


def _xy(p: Any) -> XY | None:
    if isinstance(p, dict):
        p = (p.get("x_m", p.get("x")), p.get("y_m", p.get("y")))
    try:
        return (float(p[0]), float(p[1]))
    except (TypeError, ValueError, IndexError, KeyError):
        return None


def _robot(rec: Loaded, robot: str, zero: int, world: dict[str, Any] | None,
           missing: list[str]) -> RobotView:
    from virgort.record.replay import replay, transitions

    rv = RobotView(robot)
    poses = rec.stream(robot, "pose")
    rv.path = [((m.log_ns - zero) / 1e9, float(m.data["x"]), float(m.data["y"])) for m in poses]
    if not poses:
        missing.append(f"{robot}: no pose channel: no path")
    wr = _world_robot(world, robot)
    rv.start = _xy(wr.get("start")) or (None if not rv.path else rv.path[0][1:])
    rv.waypoints = [xy for w in wr.get("waypoints") or [] if (xy := _xy(w)) is not None]
    if not rv.waypoints:  # the goals the runtime reported, in order
        for m in rec.stream(robot, "runtime_status"):
            goal = _xy(((m.data.get("body") or {}).get("mission") or {}).get("goal"))
            if goal is not None and (not rv.waypoints or rv.waypoints[-1] != goal):
                rv.waypoints.append(goal)
    if not rv.waypoints:
        missing.append(f"{robot}: no waypoints (no world record, no runtime status): "
                       "no target drawn")
    # The field: the runtime's verdicts, or a replay of the detector on the samples.
    dets = rec.stream(robot, "detection")
    if dets:
        rv.signal = _series(dets, zero, "recorded")
    elif rec.stream(robot, "mag"):
        r = replay(rec, robot)
        rv.signal = Series(r.times, [d.magnitude for d in r.replayed],
                          [d.alpha for d in r.replayed], [d.flagged for d in r.replayed],
                          "replayed (approximate)")
        missing.append(f"{robot}: no detection channel: field and flag are the detector "
                       "replayed on the recorded samples (approximate)")
    else:
        missing.append(f"{robot}: no magnetometer or detection channel: no field figure")
    # Detection points and P_I: the protocol's transitions, else the flag's rises.
    moves = transitions(rec, robot)
    for log_ns, tr in moves:
        to, was = tr.get("to"), tr.get("from")
        rv.modes.append(((log_ns - zero) / 1e9, str(to)))
        if to in ("braking", "stopping") and was != to and poses:
            p = _at(poses, log_ns)
            if p is not None:
                rv.detections.append((float(p.data["x"]), float(p.data["y"])))
        pi = _xy(tr.get("intermediate")) if tr.get("intermediate") else None
        if pi is not None and pi not in rv.intermediates:
            rv.intermediates.append(pi)
    if not moves:
        missing.append(f"{robot}: no avoidance transitions: no intermediate waypoint, "
                       "no avoidance state")
        if rv.signal is not None and poses:
            for i in _rises(rv.signal):
                p = _at(poses, zero + round(rv.signal.t[i] * 1e9))
                if p is not None:
                    rv.detections.append((float(p.data["x"]), float(p.data["y"])))
    if not rv.modes:
        for m in rec.stream(robot, "runtime_status"):
            mode = (m.data.get("body") or {}).get("avoid_mode")
            if mode and (not rv.modes or rv.modes[-1][1] != mode):
                rv.modes.append(((m.log_ns - zero) / 1e9, str(mode)))
    rv.wheels = [((m.log_ns - zero) / 1e9, float(m.data["left"]), float(m.data["right"]))
                 for m in rec.stream(robot, "wheels")]
    if not rv.wheels:
        missing.append(f"{robot}: no wheel commands recorded: no wheel speeds")
    return rv


def from_recording(rec: Loaded, robots: list[str], scenario: str | None = None
                   ) -> RunView:
    """The figures' data from whatever channels `rec` holds (the world from `scenario`,
    a scenario file, when the recording has no world record); what it lacks is listed
    in `missing`, never an error."""
    zero = rec.zero_ns()
    missing: list[str] = []
    if rec.truncated:
        missing.append("the file ends early (its writer did not close it): drawn up to "
                       "where it is damaged")
    world = rec.world()
    if world is None and scenario is not None:
        world = scenario_world(scenario)
    obstacles = [o for o in (world or {}).get("obstacles") or [] if isinstance(o, dict)]
    if world is None:
        missing.append("no world record (META_WORLD): obstacles not drawn (--scenario "
                       "FILE draws a scenario's)")
    cfg = rec.config(robots[0]) if robots else None
    radius = float((world or {}).get("shell_radius_m")
                   or ((cfg or {}).get("robot") or {}).get("shell_radius_m", 0.03))
    thr = ((cfg or {}).get("detector") or {}).get("threshold_ut")
    views = [_robot(rec, r, zero, world, missing) for r in robots]
    return RunView(rec.path.stem, views, obstacles, radius,
                   None if thr is None else float(thr) * 1e-6, None, missing)


def from_replay(rec: Loaded, report: Replay) -> RunView:
    """The replayed field and flag, with the recorded ones when the recording has them."""
    from virgort.config import with_overrides
    from virgort.record.replay import base_config

    base, _ = base_config(rec, report.robot, _default())
    cfg = with_overrides(base, report.overrides) if report.overrides else base
    rv = RobotView(report.robot)
    rv.signal = Series(report.times, [d.magnitude for d in report.replayed],
                      [d.alpha for d in report.replayed],
                      [d.flagged for d in report.replayed], "replayed")
    if report.recorded is not None:
        rv.signal_recorded = Series(report.times, [d.magnitude for d in report.recorded],
                                   [d.alpha for d in report.recorded],
                                   [d.flagged for d in report.recorded], "recorded")
    return RunView(f"{rec.path.stem}: replay", [rv], threshold=cfg.detector.threshold_ut * 1e-6)


def _default() -> Any:
    from virgort.config import VirgoConfig

    return VirgoConfig()
