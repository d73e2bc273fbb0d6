"""`python -m bench [--quick] [--json FILE] [--only SECTION …]`: every benchmark, each
beside the limit (or peer) it should approach, measured in the same run; writes
docs/performance.md (unless --no-doc; with --quick only to a --doc FILE asked for) and
the raw figures as JSON.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "performance.md"


def _sections() -> dict[str, Callable[[bool], dict[str, Any]]]:
    from bench import (
        client_wait,
        codecs,
        estop_flood,
        loops,
        magnetics,
        recording,
        serial_bench,
        simspeed,
        stop_latency,
    )

    return {
        "loop_timing": loops.loop_timing,  # also the CPU figure (section 4)
        "stop_latency": stop_latency.run,
        "estop_flood": estop_flood.run,
        "simulation": simspeed.run,
        "magnetics": magnetics.run,
        "codecs": codecs.run,
        "fleet": loops.fleet,
        "serial": serial_bench.run,
        "recording": recording.run,
        "client_wait": client_wait.run,
    }


def machine() -> str:
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _f(x: Any, nd: int = 2) -> str:
    if isinstance(x, (int, float)) and math.isfinite(x):
        return f"{x:.{nd}f}"
    return "—"


def _ratio(a: Any, b: Any) -> str:
    try:
        return f"{a / b:.2f}" if b else "—"
    except TypeError:
        return "—"


def table(res: dict[str, Any]) -> list[tuple[str, str, str, str, str]]:
    """(figure, virgort, limit or peer, ratio, goal) rows from the JSON results."""
    rows: list[tuple[str, str, str, str, str]] = []
    lt = res.get("loop_timing")
    if lt:
        for k, v in lt["tasks"].items():
            a, b = v["virgort"], v["bare"]
            peer = "bare Zenoh→loop sample" if k == "sensing" else "bare asyncio loop"
            for q in ("p50", "p99", "max"):
                rows.append((f"{k} {a['rate_hz']:g} Hz: period error {q}, ms",
                             _f(a[f"late_{q}_ms"]), f"{_f(b[f'late_{q}_ms'])} ({peer})",
                             _ratio(a[f"late_{q}_ms"], b[f"late_{q}_ms"]),
                             "≤ 1.2×" if q == "p99" else ""))
            rows.append((f"{k}: overruns / cycles", f"{a['overruns']} / {a['cycles']}",
                         f"{b['overruns']} / {b['cycles']}", "", ""))
        g, bg = lt["tasks"]["drivetrain"]["virgort_grid"], lt["tasks"]["drivetrain"]["bare_grid"]
        rows.append(("drivetrain: |deviation from grid| p99 (window), ms", _f(g["dev_p99_ms"]),
                     _f(bg["dev_p99_ms"]), _ratio(g["dev_p99_ms"], bg["dev_p99_ms"]), ""))
        rows.append(("runtime CPU, % of one core", _f(100 * lt["cpu_share"]["runtime"], 1),
                     f"{_f(100 * lt['cpu_share']['sim'], 1)} (sim process)", "", "≤ 5 %"))
        floor = lt.get("bare_cpu_share")
        if floor:
            rows.append(("runtime CPU vs the same wake-ups doing nothing, % of one core",
                         _f(100 * lt["cpu_share"]["runtime"], 1),
                         f"{_f(100 * floor, 1)} (bare loops + mag subscriber)",
                         _ratio(lt["cpu_share"]["runtime"], floor), ""))
    sl = res.get("stop_latency")
    if sl:
        d, r = sl["detections"], sl["zenoh_round_trip"]
        for q in ("p50", "p99"):
            lim = 1.5 * r[f"{q}_ms"] + 1.0
            rows.append((f"detection → stop {q} (from completing sample), ms",
                         _f(d["from_completing_sample"][f"{q}_ms"]),
                         f"{_f(r[f'{q}_ms'])} (Zenoh RTT); goal {_f(lim)}",
                         _ratio(d["from_completing_sample"][f"{q}_ms"], r[f"{q}_ms"]),
                         "≤ 1.5×RTT+1 ms" if q == "p99" else ""))
            rows.append((f"detection → stop {q} (from first sample over threshold), ms",
                         _f(d["from_first_over_threshold"][f"{q}_ms"]), "", "", ""))
        rows.append(("detections measured / missed",
                     f"{d['from_completing_sample']['n']} / {d['missed']}", "", "", ""))
    ef = res.get("estop_flood")
    if ef:
        lim = f"{_f(ef['limit_ms'], 0)} (limit)"
        fl = ef["flood"]
        for q in ("p50", "p99", "max"):
            rows.append((f"estop under a {fl['rate_hz']:.0f}/s status flood: reply {q}, ms",
                         _f(ef["reply"][f"{q}_ms"]), lim,
                         _ratio(ef["reply"][f"{q}_ms"], ef["limit_ms"]),
                         "≤ 100 ms" if q == "max" else ""))
        for q in ("p50", "max"):
            rows.append((f"estop reply → first estop wheel command {q}, ms",
                         _f(ef["reply_to_first_estop_cmd"][f"{q}_ms"]),
                         "10.00 (one drivetrain period)", "", ""))
            rows.append((f"estop reply → wheels commanded zero {q}, ms",
                         _f(ef["reply_to_zero"][f"{q}_ms"]),
                         "10.00 (one drivetrain period)",
                         _ratio(ef["reply_to_zero"][f"{q}_ms"], 10.0), ""))
        rows.append(("estops answered ok / tries (flood replies busy / sent)",
                     f"{ef['ok']} / {ef['tries']}",
                     f"{fl['replies'].get('busy', 0)} / {fl['sent']}", "", ""))
    cw = res.get("client_wait")
    if cw:
        e, b = cw["event_to_wait"], cw["bare_hand_over"]
        for q in ("p50", "p99", "max"):
            rows.append((f"mission end event → `Robot.wait` returns {q} ({cw['missions']} "
                         "missions), ms", _f(e[f"{q}_ms"]),
                         f"{_f(b[f'{q}_ms'])} (bare callback → loop hand-over)",
                         _ratio(e[f"{q}_ms"], b[f"{q}_ms"]),
                         f"≤ {_f(cw['goal_p99_ms'], 0)} ms" if q == "p99" else ""))
    sim = res.get("simulation")
    if sim:
        for name, v in sim.items():
            a, b = v["runtime_plus_plant"], v["plant_alone"]
            rows.append((f"simulation {name} ({v['robots']} robot(s)): × real time, "
                         "runtime + plant (warm)",
                         _f(a["realtime_factor"], 0), f"{_f(b['realtime_factor'], 0)} "
                         "(plant alone)", _ratio(a["realtime_factor"], b["realtime_factor"]),
                         "≥ 200×"))
            if "cold_realtime_factor" in a:
                rows.append((f"simulation {name}: first run in a process (builds field "
                             "tables)", _f(a["cold_realtime_factor"], 0), "", "", ""))
    mg = res.get("magnetics")
    if mg:
        rows.append((f"design sweep, {mg['sweep_evaluations']} evaluations, s",
                     _f(mg["sweep_s"], 3),
                     f"{_f(mg.get('magpylib_full_sweep_estimate_s'), 3)} (magpylib, est.)",
                     _ratio(mg["sweep_s"], mg.get("magpylib_full_sweep_estimate_s")), ""))
        if "magpylib_s" in mg:
            rows.append((f"prism field on {mg['magpylib_points']} points, ms",
                         _f(mg["ours_same_points_s"] * 1e3), f"{_f(mg['magpylib_s'] * 1e3)} "
                         "(magpylib)", _ratio(mg["ours_same_points_s"], mg["magpylib_s"]), ""))
    cd = res.get("codecs")
    if cd:
        for name, v in cd["zenoh"].items():
            rows.append((f"Zenoh {name} ({v['bytes']} B) encode / decode, µs",
                         f"{_f(v['encode_us'])} / {_f(v['decode_us'])}",
                         f"{_f(v['json_dumps_us'])} / {_f(v['json_loads_us'])} (json)",
                         f"{_ratio(v['encode_us'], v['json_dumps_us'])} / "
                         f"{_ratio(v['decode_us'], v['json_loads_us'])}", ""))
        for name, v in cd["serial"].items():
            if not isinstance(v, dict):
                continue
            rows.append((f"serial {name} frame ({v['bytes']} B) encode / decode, µs",
                         f"{_f(v['encode_us'])} / {_f(v['decode_us'])}",
                         f"{_f(v['struct_pack_us'])} / {_f(v['struct_unpack_us'])} (struct)",
                         f"{_ratio(v['encode_us'], v['struct_pack_us']):s} / "
                         f"{_ratio(v['decode_us'], v['struct_unpack_us'])}", ""))
    fleet_res = res.get("fleet")
    if fleet_res:
        variants = (fleet_res.items() if "runs" not in fleet_res
                    else [("process_per_robot", fleet_res)])
        for label, fl in variants:
            how = "one process" if label == "one_process" else "a process per robot"
            for r in fl["runs"]:
                if "error" in r:
                    rows.append((f"fleet ({how}) N={r['n']}", "failed", r["error"][:60],
                                 "", ""))
                    continue
                cpu = r.get("cpu_share_total")
                rows.append((f"fleet ({how}) N={r['n']}: worst drivetrain grid p99, ms"
                             + (f" (all processes: {100 * cpu:.0f} % of a core)" if cpu
                                else ""),
                             _f(r["drivetrain_p99_ms_worst"]),
                             f"{_f(fl['one_robot_p99_ms'])} (N=1)",
                             _ratio(r["drivetrain_p99_ms_worst"], fl["one_robot_p99_ms"]),
                             "≤ 2×"))
            rows.append((f"fleet ({how}): largest N within 2×", str(fl["largest_n"]), "", "",
                         "≥ 20"))
    se = res.get("serial")
    if se:
        for name, v in se.items():
            rows.append((f"serial {name} ({v['baud']} Bd): mag / odom frames per s",
                         f"{_f(v['delivered_hz']['mag'], 0)} / {_f(v['delivered_hz']['pose'], 0)}",
                         f"{v['offered_hz']['mag']:g} / {v['offered_hz']['odom']:g} (offered)",
                         _ratio(v["delivered_hz"]["mag"], v["offered_hz"]["mag"]), ""))
            rows.append((f"serial {name}: wheels → moving pose round trip p50 / p99, ms",
                         f"{_f(v['round_trip']['p50_ms'])} / {_f(v['round_trip']['p99_ms'])}",
                         f"{_f(1e3 / v['offered_hz']['odom'])} (one odom period)", "", ""))
    return rows


def _notes() -> str:
    path = Path(__file__).with_name("notes.md")
    return path.read_text() if path.is_file() else ""


def render(res: dict[str, Any], notes: str) -> str:
    meta = res["meta"]
    res = {k: v for k, v in res.items() if not (isinstance(v, dict) and "error" in v)}
    lines = [
        "# Performance",
        "",
        "Generated by `python -m bench" + (" --quick" if meta["quick"] else "") + "` "
        f"on {meta['date']} ({meta['machine']}); the whole run took {meta['wall_s']:.0f} s. "
        "Every figure stands beside its limit or peer, measured in the same run on the "
        "same (shared, noisy) machine. Raw figures: `python -m bench --json FILE`.",
        "",
        "| figure | virgort | limit or peer | ratio | goal | machine | date |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    mach = f"{os.cpu_count()} cores"
    for fig, a, b, r, g in table(res):
        lines.append(f"| {fig} | {a} | {b} | {r} | {g} | {mach} | {meta['date']} |")
    lines += ["", notes.strip(), ""]
    return "\n".join(lines)


def doc_path(args: argparse.Namespace) -> Path | None:
    """Where the report goes: --doc if given; else docs/performance.md for a full run or a
    re-render, and nowhere for a --quick smoke run (its figures must not replace the
    committed ones by accident)."""
    if args.no_doc:
        return None
    if args.doc:
        return Path(args.doc)
    return None if args.quick and not args.render else DOC


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true",
                   help="short windows (a smoke run; writes a report only with --doc)")
    p.add_argument("--json", metavar="FILE", help="write every figure as JSON here")
    p.add_argument("--only", action="append", metavar="SECTION", help="run only these")
    p.add_argument("--no-doc", action="store_true", help="write no report")
    p.add_argument("--doc", default=None, metavar="FILE",
                   help="the report (default docs/performance.md, except with --quick)")
    p.add_argument("--render", metavar="JSON", help="only re-render the doc from saved figures")
    args = p.parse_args(argv)
    doc = doc_path(args)
    if args.render:
        res = json.loads(Path(args.render).read_text())
        if doc is not None:
            doc.write_text(render(res, _notes()))
        return 0
    sections = _sections()
    chosen = args.only or list(sections)
    unknown = [s for s in chosen if s not in sections]
    if unknown:
        p.error(f"unknown section(s) {unknown}; choose from {list(sections)}")
    w0 = time.monotonic()
    res: dict[str, Any] = {}
    failed = []
    for name in chosen:
        sys.stderr.write(f"bench: {name} …\n")
        sys.stderr.flush()
        t0 = time.monotonic()
        try:
            res[name] = sections[name](args.quick)
        except Exception as exc:  # one broken section must not lose the others' figures
            res[name] = {"error": f"{type(exc).__name__}: {exc}"}
            failed.append(name)
        sys.stderr.write(f"bench: {name} done in {time.monotonic() - t0:.1f} s\n")
    res["meta"] = {"quick": args.quick, "date": dt.date.today().isoformat(),
                   "machine": machine(), "wall_s": time.monotonic() - w0,
                   "failed": failed}
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1, default=str))
    if doc is not None:
        doc.write_text(render(res, _notes()))
        sys.stderr.write(f"bench: report written to {doc}\n")
    for name in failed:
        sys.stderr.write(f"bench: {name} FAILED: {res[name]['error']}\n")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
