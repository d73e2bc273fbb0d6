"""Figures of scenario runs, like the paper's Figures 18, 20 and 22: the path, the
obstacles, where the obstacle was detected, the intermediate waypoints and the target."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.artist import Artist

    from virgort.harness import ScenarioResult


def check_plot_path(path: str | Path, option: str = "--plot") -> None:
    """Refuse, before a run, a figure path that savefig would refuse after it: an unknown
    format or a folder that cannot be written. No suffix is fine (matplotlib adds .png)."""
    from matplotlib.backend_bases import FigureCanvasBase

    from virgort.errors import ConfigError

    out = Path(path)
    fmt = out.suffix.lower().removeprefix(".")
    formats = FigureCanvasBase.get_supported_filetypes()
    if fmt and fmt not in formats:
        raise ConfigError(f"format {fmt!r} is not supported (use one of "
                          f"{', '.join(sorted(formats))})", source=f"{option} {path}")
    if out.is_dir():
        raise ConfigError("is a directory", source=f"{option} {path}")
    existed = out.exists()
    try:  # the only sure test of "can be written" (root may write where access() lies)
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "ab"):
            pass
    except OSError as exc:
        raise ConfigError(f"cannot write: {exc.strerror or exc}",
                          source=f"{option} {path}") from exc
    if not existed:
        out.unlink()


def plot_scenario(result: ScenarioResult, path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    fig, ax = plt.subplots(figsize=(8, 5), dpi=110)
    for ob in result.obstacles:
        x, y, yaw = ob["x_m"] * 100, ob["y_m"] * 100, math.radians(ob.get("yaw_deg", 0.0))
        if ob["kind"] == "box":
            h = ob["size_m"] * 50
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
            ax.add_patch(Circle((x, y), result.config.robot.shell_radius_m * 100,
                                color="tab:purple", alpha=0.5, label="parked robot"))
    colors = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:cyan"]
    for i, r in enumerate(result.robots):
        c = colors[i % len(colors)]
        xs = [p[1] * 100 for p in r.trace]
        ys = [p[2] * 100 for p in r.trace]
        ax.plot(xs, ys, ".", ms=2.5, color=c, label=f"{r.robot} path")
        ax.plot([r.start[0] * 100], [r.start[1] * 100], "o", color=c, mfc="none", ms=8)
        wx = [w[0] * 100 for w in r.waypoints]
        wy = [w[1] * 100 for w in r.waypoints]
        ax.plot(wx, wy, "*", color=c, ms=14, mec="k", label=f"{r.robot} target")
        for j, e in enumerate(r.avoidance_events):
            ax.add_patch(Circle((e["x_m"] * 100, e["y_m"] * 100),
                                result.config.robot.shell_radius_m * 100, fill=False,
                                color=c, lw=2, label="detected here" if j == 0 else None))
            if e.get("intermediate"):
                px, py = e["intermediate"]
                ax.plot([px * 100], [py * 100], "s", color=c, ms=9, mfc="none", mew=2,
                        label="intermediate waypoint" if j == 0 else None)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    verdict = "success" if result.success else "FAILED"
    ax.set_title(f"{result.name}: {verdict}")
    handles, labels = ax.get_legend_handles_labels()
    seen: dict[str, Artist] = {}
    for h, lab in zip(handles, labels, strict=False):
        seen.setdefault(lab, h)
    ax.legend(seen.values(), seen.keys(), loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
