"""Figures of scenario runs, like the paper's Figures 18, 20 and 22: the path, the
obstacles, where the obstacle was detected, the intermediate waypoints and the target."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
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
    """The path figure of a scenario run (`figures.draw.path_figure`, as `virgort plot`
    draws it from a recording)."""
    from virgort.figures import draw, view

    return draw.path_figure(view.from_result(result), path)


def plot_recorded(recording: str | Path, out: str | Path, stem: str) -> list[Path]:
    """The field and wheels figures of a recording's robots (`virgort plot`'s), as
    `<stem>_field.png` and `<stem>_wheels.png` (`_<robot>` added for several robots)."""
    from virgort.figures import draw, view
    from virgort.record.reader import load

    rec = load(recording)
    run = view.from_recording(rec, rec.robots)
    many = len(run.robots) > 1
    paths = []
    for r in run.robots:
        tail = f"_{r.robot}" if many else ""
        if r.signal is not None:
            paths.append(draw.field_figure(run, Path(out) / f"{stem}{tail}_field.png", r))
        paths.append(draw.wheels_figure(run, Path(out) / f"{stem}{tail}_wheels.png", r))
    return paths
