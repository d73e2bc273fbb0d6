"""`virgort scenario`, `virgort batch` and `virgort demo`: the runtime against the
in-process plant on the virtual clock — no network, no hardware, deterministic."""

from __future__ import annotations

import argparse
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from virgort.cli.common import (
    EXIT_FAIL,
    EXIT_OK,
    EXIT_USAGE,
    check_output_dir,
    check_output_file,
    print_json,
    progress,
    ranged,
)
from virgort.config import VirgoConfig, load_config
from virgort.errors import ConfigError, UsageError
from virgort.harness import (
    ScenarioResult,
    load_and_run,
    run_scenario,
    scenario_config,
    shipped_scenario,
    split_overrides,
)
from virgort.sim.scenario import Scenario, load_scenario, randomize, reproducible_toml

MAX_JOBS = 256  # worker processes; more is a typo, not a machine


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "scenario", parents=parents, help="run a scenario file on the virtual clock",
        description="Run the runtime against the simulated plant on a virtual clock. "
        "Exit 0: target reached with no contact and no tumble; 1: not; 2: bad file. "
        "--set sim.duration_s=S sets the scenario's run length.",
    )
    p.add_argument("file", help="scenario TOML (see docs/scenarios.md)")
    p.add_argument("--json", action="store_true", help="print the JSON summary on stdout")
    p.add_argument("--plot", metavar="PNG", help="write a figure of the run")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--record", metavar="FILE.mcap",
                   help="also record the runtime's own view to this MCAP file (simulated "
                   "time as log time; docs/recording.md)")
    p.set_defaults(func=_scenario)

    b = sub.add_parser(
        "batch", parents=parents, help="repeat a scenario with random obstacle placements",
        description="Repeat a scenario with its obstacles placed at random ahead of the "
        "robot on its path (inside the frontal sector) and fresh noise; report rates. "
        "Walls stay where the file puts them. --set wins over the file, as in `scenario`.",
    )
    b.add_argument("file", help="scenario TOML")
    b.add_argument("--runs", type=ranged(int, 1), default=100,
                   help="number of runs (default 100)")
    b.add_argument("--seed", type=ranged(int, 0), default=1,
                   help="seed of the placements (>= 0)")
    b.add_argument("--jobs", type=ranged(int, 0, MAX_JOBS), default=0,
                   help="worker processes (0: one per core)")
    b.add_argument("--json", action="store_true", help="JSON report on stdout")
    b.add_argument("--failures", metavar="DIR",
                   help="write each failed variant here as a scenario file, runN.toml, that "
                   "`virgort scenario` runs again to the same result")
    b.add_argument("--record-failures", metavar="DIR",
                   help="write each failed run here as a recording of the runtime's own "
                   "view, runN.mcap (run again, recorded), beside its runN.toml")
    b.set_defaults(func=_batch)

    d = sub.add_parser(
        "demo", parents=parents, help="both paper scenarios, a summary table and plots",
    )
    d.add_argument("--out", default="virgort-demo", help="folder for plots and JSON")
    d.add_argument("--json", action="store_true", help="JSON summaries on stdout")
    d.set_defaults(func=_demo)


# ---------------------------------------------------------------------------- scenario


def _scenario(args: argparse.Namespace) -> int:
    if args.plot:
        from virgort.cli.plots import check_plot_path

        check_plot_path(args.plot)  # now, not after the run
    if args.record:
        check_output_file(args.record, "--record")
    try:
        result = load_and_run(
            args.file, config_file=args.config, overrides=args.overrides,
            progress=None if args.quiet else progress, record=args.record,
        )
    except ConfigError as exc:
        sys.stderr.write(f"virgort: error: {exc}\n")
        return EXIT_USAGE
    except UsageError as exc:  # the recording could not be written after all (/dev/full)
        if exc.field != "record":
            raise
        sys.stderr.write(f"virgort: error: --record: {exc}\n")
        return EXIT_USAGE
    if args.plot:
        from virgort.cli.plots import plot_scenario

        plot_scenario(result, args.plot)
    if args.json:
        print_json(result.summary())
    else:
        _print_table([result])
    return EXIT_OK if result.success else EXIT_FAIL


def _print_table(results: list[ScenarioResult]) -> None:
    head = (f"{'scenario':<18} {'ok':<4} {'reached':<8} {'contacts':>8} {'clear cm':>9} "
            f"{'tumbled':<8} {'turns':<10} {'braked':<7} {'sim s':>6} {'x RT':>7}")
    print(head)
    print("-" * len(head))
    for r in results:
        s = r.summary()
        turns = ",".join(e["turn"] for e in s["avoidance_events"]) or "-"
        braked = ",".join("y" if e["braked"] else "n" for e in s["avoidance_events"]) or "-"
        clear = "-" if s["min_clearance_cm"] is None else f"{s['min_clearance_cm']:.2f}"
        print(f"{s['scenario']:<18} {'yes' if s['success'] else 'NO':<4} "
              f"{str(s['reached_target']).lower():<8} {s['contacts']:>8} {clear:>9} "
              f"{str(s['tumbled']).lower():<8} {turns:<10} {braked:<7} "
              f"{s['sim_time_s']:>6.1f} {s['realtime_factor']:>7.0f}")


# ---------------------------------------------------------------------------- batch


Job = tuple[dict[str, Any], dict[str, Any], int, str | None]  # scenario, config, run, record


def _batch_one(job: Job) -> dict[str, Any]:
    scen_data, cfg_data, i, record = job
    scen = Scenario.model_validate(scen_data)
    cfg = VirgoConfig.model_validate(cfg_data)
    result = run_scenario(scen, cfg, name=f"run{i}", record=record)
    s = result.summary()
    return {
        "run": i, "success": result.success, "reached_target": s["reached_target"],
        "contacts": s["contacts"], "tumbled": s["tumbled"],
        "min_clearance_cm": s["min_clearance_cm"],
        "avoidance_events": len(s["avoidance_events"]),
        "turns": [e["turn"] for e in s["avoidance_events"]],
        "obstacles": [{k: ob[k] for k in ("kind", "x_m", "y_m", "size_m", "yaw_deg")}
                      for ob in scen_data["obstacles"]],
        "sim_time_s": s["sim_time_s"], "wall_time_s": s["wall_time_s"],
    }


def _run_all(jobs: list[Job], workers: int, say: bool = True) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for row in pool.map(_batch_one, jobs, chunksize=4):
                rows.append(row)
                if say and len(rows) % 20 == 0:
                    progress(f"  {len(rows)}/{len(jobs)} runs")
    else:
        for job in jobs:
            rows.append(_batch_one(job))
            if say and len(rows) % 20 == 0:
                progress(f"  {len(rows)}/{len(jobs)} runs")
    return rows


def _record_failures(out: Path, jobs: list[Job], failures: list[dict[str, Any]],
                     workers: int) -> None:
    """Each failed run once more, recorded to out/runN.mcap (a run is deterministic: the
    same variant fails the same way; said on stderr if it did not)."""
    again = [(*jobs[r["run"]][:3], str(out / f"run{r['run']}.mcap")) for r in failures]
    try:
        rows = _run_all(again, min(workers, len(again)), say=False)
    except Exception as exc:  # (a worker's error arrives as itself or as a pickling one)
        raise UsageError(f"--record-failures {out}: {exc}", field="record-failures") from exc
    keys = ("success", "contacts", "tumbled", "sim_time_s")
    for old, new in zip(failures, rows, strict=True):
        if any(old[k] != new[k] for k in keys):
            sys.stderr.write(f"virgort batch: warning: run {old['run']} recorded again did "
                             f"not repeat its failure ({ {k: new[k] for k in keys} })\n")


def _batch(args: argparse.Namespace) -> int:
    out = Path(args.failures) if args.failures else None
    if out is not None and out.exists() and not out.is_dir():
        sys.stderr.write(f"virgort: error: --failures: {out} is not a directory\n")
        return EXIT_USAGE
    rec_out = Path(args.record_failures) if args.record_failures else None
    if rec_out is not None:
        check_output_dir(args.record_failures, "--record-failures")
    try:
        base = load_scenario(args.file)
        base, rest = split_overrides(base, args.overrides)
        file_cfg = load_config(args.config)
        cfg = scenario_config(base, base=file_cfg, overrides=rest, source=args.file)
        rng = np.random.default_rng(args.seed)
        jobs: list[Job] = []
        variants: list[tuple[Scenario, VirgoConfig]] = []
        for i in range(args.runs):
            variant = randomize(base, rng, sector_deg=cfg.detector.frontal_sector_deg,
                                shell_radius_m=cfg.robot.shell_radius_m)
            # The same load order as `virgort scenario`: --set wins over the file.
            vcfg = scenario_config(variant, base=file_cfg, overrides=rest,
                                   source=f"{args.file} (run {i})")
            variants.append((variant, vcfg))
            jobs.append((variant.model_dump(mode="json"), vcfg.model_dump(mode="json"), i,
                         None))
    except ConfigError as exc:
        sys.stderr.write(f"virgort: error: {exc}\n")
        return EXIT_USAGE
    workers = args.jobs or min(len(jobs), os.cpu_count() or 1)
    rows = _run_all(jobs, workers)
    n = len(rows)
    report = {
        "scenario": base.name or Path(args.file).stem,
        "runs": n,
        "seed": args.seed,
        "success_rate": sum(r["success"] for r in rows) / n,
        "reached_rate": sum(r["reached_target"] for r in rows) / n,
        "contact_rate": sum(r["contacts"] > 0 for r in rows) / n,
        "tumble_rate": sum(r["tumbled"] for r in rows) / n,
        "detected_rate": sum(r["avoidance_events"] > 0 for r in rows) / n,
        "min_clearance_cm": min((r["min_clearance_cm"] for r in rows
                                 if r["min_clearance_cm"] is not None), default=None),
        "sim_time_s": round(sum(r["sim_time_s"] for r in rows), 2),
        "wall_time_s": round(sum(r["wall_time_s"] for r in rows), 2),
        "failures": [r for r in rows if not r["success"]],
    }
    folders = {d: f for d, f in ((rec_out, "--record-failures"), (out, "--failures"))
               if d is not None}  # (the scenario files beside the recordings too)
    for folder, flag in folders.items():
        if _write_failures(folder, flag, report, variants, args):
            return EXIT_USAGE
    if rec_out is not None and report["failures"]:
        _record_failures(rec_out, jobs, report["failures"], workers)
    if args.json:
        print_json(report)
    else:
        print(f"{report['scenario']}: {n} runs, success {report['success_rate']:.1%}, "
              f"contact {report['contact_rate']:.1%}, tumble {report['tumble_rate']:.1%}, "
              f"detected {report['detected_rate']:.1%}, min clearance "
              f"{report['min_clearance_cm']} cm")
    return EXIT_OK if report["success_rate"] == 1.0 else EXIT_FAIL


def _write_failures(out: Path, flag: str, report: dict[str, Any],
                    variants: list[tuple[Scenario, VirgoConfig]], args: argparse.Namespace
                    ) -> bool:
    """Each failed variant as out/runN.toml (`virgort scenario` runs it again); True
    (after one line naming `flag`) if the folder cannot be written."""
    if report["failures"]:
        try:
            out.mkdir(parents=True, exist_ok=True)
            for r in report["failures"]:
                variant, vcfg = variants[r["run"]]
                path = out / f"run{r['run']}.toml"
                what = ("tumbled" if r["tumbled"] else f"{r['contacts']} contact(s)"
                        if r["contacts"] else "target not reached")
                text = reproducible_toml(variant, vcfg, comments=[
                    f"virgort batch {args.file} --seed {args.seed}: run {r['run']} failed "
                    f"({what}, contacts {r['contacts']}, tumbled {str(r['tumbled']).lower()}).",
                    "The effective config is in [set]; run it again with",
                    f"  virgort scenario {path}",
                ])
                path.write_text(text, encoding="utf-8")
        except OSError as exc:
            sys.stderr.write(f"virgort: error: {flag}: cannot write to {out}: "
                             f"{exc.strerror or exc}\n")
            return True
    return False


# ---------------------------------------------------------------------------- demo


def _demo(args: argparse.Namespace) -> int:
    from virgort.cli.plots import plot_recorded, plot_scenario

    out = Path(args.out)
    try:  # before the runs: a folder we cannot make is a usage error, not a traceback
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the folder: {exc.strerror or exc}",
                          source=f"--out {out}") from exc
    if not os.access(out, os.W_OK):
        raise ConfigError("cannot write in the folder", source=f"--out {out}")
    results = []
    for name in ("paper_right", "paper_left"):
        progress(f"running {name} …")
        try:
            r = load_and_run(shipped_scenario(name), config_file=args.config,
                             overrides=args.overrides, progress=progress,
                             record=out / f"{name}.mcap")
        except ConfigError as exc:
            sys.stderr.write(f"virgort: error: {exc}\n")
            return EXIT_USAGE
        results.append(r)
        plot_scenario(r, out / f"{name}.png")
        plot_recorded(out / f"{name}.mcap", out, name)  # Figs. 15-16, wheels and state
        (out / f"{name}.json").write_text(_json(r.summary()))
    if args.json:
        print_json([r.summary() for r in results])
    else:
        print()
        _print_table(results)
        print()
        for r in results:
            for e in r.summary()["avoidance_events"]:
                side = "right" if e["alpha_deg"] < 0 else "left"
                print(f"{r.name}: obstacle at {e['alpha_deg']:+.1f}° ({side} front) at "
                      f"t = {e['t_s']:.2f} s, speed {e['speed_at_detection_mps'] * 100:.1f} "
                      f"cm/s → {'braked, ' if e['braked'] else ''}turned {e['turn']}")
        print(f"\nplots and JSON in {out}/")
    return EXIT_OK if all(r.success for r in results) else EXIT_FAIL


def _json(obj: Any) -> str:
    import json

    return json.dumps(obj, indent=2, default=lambda o: None if isinstance(o, float) and
                      math.isnan(o) else str(o)) + "\n"
