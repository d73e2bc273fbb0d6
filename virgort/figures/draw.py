"""The paper's figures from a `RunView` (matplotlib, Agg): the path with obstacles,
detection points, intermediate waypoints and target (Figs. 18–22); the calibrated
field's magnitude and angle with the flag (Figs. 15–16); wheel speeds and the avoidance
state over time. Each function writes one file and returns its path."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from virgort.figures.view import RobotView, RunView, Series

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

COLORS = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:cyan"]
MODES = ["idle", "tracking", "braking", "stopping", "stopped", "turning", "detour", "done"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    _plt().close(fig)
    return out


def _legend(ax: Axes, **kw: Any) -> None:
    """One legend entry per label (the first artist that has it)."""
    handles, labels = ax.get_legend_handles_labels()
    seen: dict[str, Any] = {}
    for h, lab in zip(handles, labels, strict=False):
        seen.setdefault(lab, h)
    if seen:
        ax.legend(list(seen.values()), list(seen.keys()), **kw)


# ---------------------------------------------------------------------------- path


def _obstacles(ax: Axes, run: RunView) -> None:
    from matplotlib.patches import Circle, Polygon

    for ob in run.obstacles:
        x, y = ob["x_m"] * 100, ob["y_m"] * 100
        yaw = math.radians(ob.get("yaw_deg", 0.0))
        if ob["kind"] == "box":
            h = ob.get("size_m", 0.08) * 50
            corners = [(-h, -h), (h, -h), (h, h), (-h, h)]
            pts = [(x + cx * math.cos(yaw) - cy * math.sin(yaw),
                    y + cx * math.sin(yaw) + cy * math.cos(yaw)) for cx, cy in corners]
            ax.add_patch(Polygon(pts, closed=True, color="0.45", label="steel box"))
        elif ob["kind"] == "wall":
            half = (ob.get("length_m") or 4.0) * 50
            ax.plot([x - half * math.cos(yaw), x + half * math.cos(yaw)],
                    [y - half * math.sin(yaw), y + half * math.sin(yaw)],
                    color="0.3", lw=4, label="wall")
        elif ob["kind"] == "robot":
            ax.add_patch(Circle((x, y), run.shell_radius_m * 100, color="tab:purple",
                                alpha=0.5, label="parked robot"))


def _track(ax: Axes, r: RobotView, c: str, radius_cm: float) -> None:
    from matplotlib.patches import Circle

    ax.plot([p[1] * 100 for p in r.path], [p[2] * 100 for p in r.path], ".", ms=2.5,
            color=c, label=f"{r.robot} path")
    if r.start is not None:
        ax.plot([r.start[0] * 100], [r.start[1] * 100], "o", color=c, mfc="none", ms=8)
    if r.waypoints:
        *via, target = r.waypoints
        if via:
            ax.plot([w[0] * 100 for w in via], [w[1] * 100 for w in via], "^", color=c,
                    ms=9, mec="k", label=f"{r.robot} waypoints")
        ax.plot([target[0] * 100], [target[1] * 100], "*", color=c, ms=14, mec="k",
                label=f"{r.robot} target")
    for j, (x, y) in enumerate(r.detections):
        ax.add_patch(Circle((x * 100, y * 100), radius_cm, fill=False, color=c, lw=2,
                            label="detected here" if j == 0 else None))
    for j, (x, y) in enumerate(r.intermediates):
        ax.plot([x * 100], [y * 100], "s", color=c, ms=9, mfc="none", mew=2,
                label="intermediate waypoint" if j == 0 else None)


def path_figure(run: RunView, path: str | Path) -> Path:
    """Figs. 18, 20, 22: where the robots went, what they met and where they turned."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5), dpi=110)
    _obstacles(ax, run)
    for i, r in enumerate(run.robots):
        _track(ax, r, COLORS[i % len(COLORS)], run.shell_radius_m * 100)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    verdict = "" if run.success is None else (": success" if run.success else ": FAILED")
    ax.set_title(f"{run.name}{verdict}")
    _legend(ax, loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


# ---------------------------------------------------------------------------- field


def _flag_spans(ax: Axes, s: Series, color: str, label: str) -> None:
    start = None
    for i, f in enumerate([*s.flagged, False]):
        if f and start is None:
            start = i
        elif not f and start is not None:
            end = s.t[min(i, len(s.t) - 1)]
            ax.axvspan(s.t[start], end, color=color, alpha=0.15, lw=0,
                       label=label if label else None)
            label, start = "", None


def field_figure(run: RunView, path: str | Path, robot: RobotView | None = None) -> Path:
    """Figs. 15–16: |ΔB| (µT) and α (deg) of the calibrated field over time, the flag
    shaded; with a replay, the recorded values and flag alongside."""
    r = robot or run.robots[0]
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), dpi=110, sharex=True)
    for s, color, flag_c in ((r.signal_recorded, "0.5", "tab:gray"),
                             (r.signal, "tab:blue", "tab:red")):
        if s is None:
            continue
        a1.plot(s.t, [m * 1e6 for m in s.magnitude], lw=1, color=color,
                label=f"|ΔB| {s.label}")
        # Below the threshold α is the bearing of noise: drawn faint, bold while flagged.
        deg = [math.degrees(a) for a in s.alpha]
        a2.plot(s.t, deg, lw=0.6, color=color, alpha=0.35)
        a2.plot(s.t, [d if f else math.nan for d, f in zip(deg, s.flagged, strict=True)],
                lw=2, color=color, label=f"α {s.label} (flagged)")
        for ax in (a1, a2):
            _flag_spans(ax, s, flag_c, f"flag {s.label}")
    if run.threshold is not None:
        a1.axhline(run.threshold * 1e6, color="k", ls="--", lw=1, label="threshold")
    a1.set_ylabel("|ΔB| (µT)")
    a2.set_ylabel("α (deg)")
    a2.set_xlabel("t (s)")
    a1.set_title(f"{run.name}: {r.robot} calibrated field")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        _legend(ax, loc="upper left", fontsize=7)
    return _save(fig, path)


# ---------------------------------------------------------------------------- wheels


def wheels_figure(run: RunView, path: str | Path, robot: RobotView | None = None) -> Path:
    """The wheel speeds commanded (cm/s) and the avoidance state, over time."""
    r = robot or run.robots[0]
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), dpi=110, sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    if r.wheels:
        t = [w[0] for w in r.wheels]
        a1.step(t, [w[1] * 100 for w in r.wheels], where="post", label="left")
        a1.step(t, [w[2] * 100 for w in r.wheels], where="post", label="right")
    a1.set_ylabel("wheel speed (cm/s)")
    a1.set_title(f"{run.name}: {r.robot} wheels and avoidance state")
    if r.modes:
        names = [m for m in MODES if m in {x[1] for x in r.modes}]
        names += sorted({x[1] for x in r.modes} - set(names))
        end = max([r.modes[-1][0]] + [w[0] for w in r.wheels] + [p[0] for p in r.path])
        t = [m[0] for m in r.modes] + [end]
        y = [names.index(m[1]) for m in r.modes]
        a2.step(t, [*y, y[-1]], where="post", color="tab:purple")
        a2.set_yticks(range(len(names)), names)
    a2.set_ylabel("avoidance state")
    a2.set_xlabel("t (s)")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    _legend(a1, loc="upper right", fontsize=8)
    return _save(fig, path)


def all_figures(run: RunView, out: Path) -> list[Path]:
    """path.png, and field/wheels figures per robot (`_<robot>` when there are several)
    where the data exists; what is left out is in `run.missing`."""
    paths = [path_figure(run, out / "path.png")]
    many = len(run.robots) > 1
    for r in run.robots:
        tail = f"_{r.robot}" if many else ""
        if r.signal is not None:
            paths.append(field_figure(run, out / f"field{tail}.png", r))
        if r.wheels or r.modes:
            paths.append(wheels_figure(run, out / f"wheels{tail}.png", r))
    return paths
