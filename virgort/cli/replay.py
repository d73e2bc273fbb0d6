"""`virgort replay` and `virgort plot`: reading a recording back. `replay` re-runs the
detector over the recorded samples (`virgort.record.replay`); `plot` draws the paper's
figures from the recording (`virgort.figures`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from virgort.cli.common import EXIT_OK, config_from_args, print_json
from virgort.errors import ConfigError, UsageError


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    r = sub.add_parser(
        "replay", parents=parents, help="re-run the detector over a recording",
        description="Feed the recorded magnetometer samples (with their yaw) and speeds to "
        "the detector again, with the recorded config and any --set detector.KEY=VALUE, "
        "and report each obstacle encounter against what was recorded. --config is used "
        "only when the recording carries no config. Exit 0 after a report, 2 on bad input.",
    )
    r.add_argument("file", metavar="FILE", help="MCAP recording")
    r.add_argument("--robot", metavar="ID", help="the robot to replay (default: the only one)")
    r.add_argument("--json", action="store_true", help="the report as JSON on stdout")
    r.add_argument("--plot", metavar="DIR", help="also draw the replayed field and flag")
    r.set_defaults(func=_replay)

    p = sub.add_parser(
        "plot", parents=parents, help="the paper's figures from a recording",
        description="Draw from any recording: the path with obstacles, detection points, "
        "intermediate waypoints and target (path.png); the calibrated field's magnitude "
        "and angle with the flag (field.png); wheel speeds and the avoidance state "
        "(wheels.png). What the recording lacks is named on stderr, not an error.",
    )
    p.add_argument("file", metavar="FILE", help="MCAP recording")
    p.add_argument("-o", "--out", metavar="DIR", required=True, help="folder for the figures")
    p.add_argument("--robot", metavar="ID", help="only this robot (default: every robot)")
    p.add_argument("--scenario", metavar="FILE", help="obstacles and waypoints from this "
                   "scenario file, for a recording without a world record (run --record)")
    p.set_defaults(func=_plot)


def _out_dir(path: str, option: str) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".virgort-write-test"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot write in the folder: {exc.strerror or exc}",
                          source=f"{option} {path}") from exc
    return out


# ---------------------------------------------------------------------------- replay


def _replay(args: argparse.Namespace) -> int:
    from virgort.record.reader import load
    from virgort.record.replay import detector_overrides, replay, robot_of

    detector_overrides(args.overrides)  # before reading a large file
    out = _out_dir(args.plot, "--plot") if args.plot else None
    rec = load(args.file, salvage=True)
    robot = robot_of(rec, args.robot)
    fallback = config_from_args(argparse.Namespace(config=args.config, overrides=[]))
    report = replay(rec, robot, args.overrides, fallback)
    if out is not None:
        from virgort.figures import draw, view

        path = draw.field_figure(view.from_replay(rec, report), out / f"replay_{robot}.png")
        sys.stderr.write(f"figure: {path}\n")
    if args.json:
        print_json(report.as_dict())
    else:
        _print_report(args.file, report.as_dict())
    return EXIT_OK


def _num(x: Any, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def _pair(rec: dict[str, Any] | None, rep: dict[str, Any] | None, key: str, fmt: str) -> str:
    a = None if rec is None else rec[key]
    b = None if rep is None else rep[key]
    return f"{_num(a, fmt)} → {_num(b, fmt)}"


def _print_report(file: str, r: dict[str, Any]) -> None:
    speed = {"detection": "as recorded", "pose": "from the pose (approximate)",
             "none": "unknown (approximate)"}[r["speed_source"]]
    print(f"replay of {file}, robot {r['robot']}: {r['samples']} samples; config: "
          f"{r['config']}; speed {speed}")
    if r["overrides"]:
        print("with --set " + " ".join(r["overrides"]))
    print()
    head = (f"{'#':>2}  {'status':<8} {'rise s (rec → new)':<20} {'α deg':<18} "
            f"{'|ΔB| µT':<18} {'distance cm':<16}")
    print(head)
    print("-" * len(head))
    for i, row in enumerate(r["encounters"], 1):
        rec, rep = row["recorded"], row["replayed"]
        print(f"{i:>2}  {row['status']:<8} {_pair(rec, rep, 't_s', '.3f'):<20} "
              f"{_pair(rec, rep, 'alpha_deg', '+.2f'):<18} "
              f"{_pair(rec, rep, 'magnitude_ut', '.2f'):<18} "
              f"{_pair(rec, rep, 'distance_cm', '.2f'):<16}")
    if not r["encounters"]:
        print(" (no encounter, recorded or replayed)")
    print()
    v = r["verdicts"]
    if v["exact"] is None:
        print("per-sample verdicts: none recorded, nothing to compare")
    elif v["exact"]:
        print(f"per-sample verdicts: {v['compared']} compared, every one matched exactly")
    else:
        m = v["first_mismatch"]
        print(f"per-sample verdicts: {v['compared']} compared, {v['mismatches']} differ "
              f"(first at t = {m['t_s']:.3f} s, seq {m['seq']}, in {m['field']})")
    for note in r["notes"]:
        print(f"note: {note}")


# ---------------------------------------------------------------------------- plot


def _plot(args: argparse.Namespace) -> int:
    from virgort.figures import draw, view
    from virgort.record.reader import load
    from virgort.record.replay import robot_of

    out = _out_dir(args.out, "-o")
    rec = load(args.file, salvage=True)
    robots = [robot_of(rec, args.robot)] if args.robot else rec.robots
    if not robots:
        raise UsageError(f"{rec.path}: no robot's channels in the recording", field="FILE")
    if args.scenario:
        view.scenario_world(args.scenario)  # a bad file: one line, before any figure
    run = view.from_recording(rec, robots, args.scenario)
    for note in run.missing:
        sys.stderr.write(f"note: {note}\n")
    for path in draw.all_figures(run, out):
        print(path)
    return EXIT_OK
