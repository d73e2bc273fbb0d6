"""`virgort design` — the magnet catalogue, objective (4) over separations, the best
separation per magnet, and the simulated calibration study (section 4.1).

Edges only: parses cm/deg options, calls `virgort.magnetics`, prints JSON or a table.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from typing import Any

from virgort.cli.common import EXIT_OK, config_from_args, print_json, progress, ranged
from virgort.errors import ConfigError
from virgort.magnetics import calibrate, design
from virgort.magnetics.catalog import CATALOG, MagnetSpec, get_magnet, load_catalog

MAX_SAMPLES = 100_000  # per calibration point; the paper's rig took 80


def parse_grid(text: str, option: str) -> list[float]:
    """`2,4,6` or inclusive `start:stop:step` → floats; ConfigError naming the option."""
    t = text.strip()
    try:
        if ":" in t:
            parts = [float(p) for p in t.split(":")]
            if len(parts) != 3:
                raise ValueError("expected start:stop:step")
            start, stop, step = parts
            if not step > 0 or stop < start:
                raise ValueError("need step > 0 and stop ≥ start")
            count = math.floor((stop - start) / step + 1e-9) + 1
            if count > 100_000:
                raise ValueError("more than 100000 values")
            values = [start + i * step for i in range(count)]
        else:
            values = [float(p) for p in t.split(",") if p.strip()]
    except ValueError as exc:
        raise ConfigError(f"malformed value {text!r}: {exc}", source=option) from exc
    if not values or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"malformed value {text!r}", source=option)
    return [round(v, 9) for v in values]


def _positive(values: list[float], option: str) -> list[float]:
    if any(v <= 0 for v in values):
        raise ConfigError("values must be positive", source=option)
    return values


def _catalog(args: argparse.Namespace) -> dict[str, MagnetSpec]:
    return load_catalog(args.catalog) if args.catalog else dict(CATALOG)


def _magnets(args: argparse.Namespace, default: list[str]) -> list[MagnetSpec]:
    cat = _catalog(args)
    names = args.magnet or default
    out = []
    for n in names:
        try:
            out.append(get_magnet(n, cat))
        except ConfigError as exc:
            raise ConfigError(exc.message, source="--magnet") from exc
    return out


def _check_plot(args: argparse.Namespace) -> None:
    """A --plot path savefig would refuse is refused now, before the sweep."""
    if args.plot:
        from virgort.cli.plots import check_plot_path

        check_plot_path(args.plot)


def _br(args: argparse.Namespace) -> float:
    return config_from_args(args).magnets.br_T


def _cmd_catalog(args: argparse.Namespace) -> int:
    br = _br(args)
    rows = [m.to_json(br) for m in _catalog(args).values()]
    if args.json:
        print_json(rows)
    else:
        for r in rows:
            print(f"{r['name']:>12}  L {r['L_cm']:.4f} cm  H {r['H_cm']:.4f} cm  "
                  f"V {r['volume_cm3']:.4f} cm³  γ {r['aspect_ratio']:.3f}  "
                  f"B_surface {r['surface_field_T']:.4f} T")
    return EXIT_OK


def _grids(args: argparse.Namespace) -> tuple[list[float], list[float]]:
    d = _positive(parse_grid(args.distance_cm, "--distance-cm"), "--distance-cm")
    a = parse_grid(args.angle_deg, "--angle-deg")
    if any(abs(x) >= 90 for x in a):
        raise ConfigError("angles must lie in (−90, 90)", source="--angle-deg")
    return [x / 100.0 for x in d], [math.radians(x) for x in a]


def _cmd_evaluate(args: argparse.Namespace) -> int:
    _check_plot(args)
    mags = _magnets(args, [])
    sep = _positive(parse_grid(args.separation_cm, "--separation-cm"), "--separation-cm")
    dist, ang = _grids(args)
    evals = design.evaluate(mags, [s / 100.0 for s in sep], dist, ang, _br(args))
    if args.plot:
        from virgort.magnetics.plots import plot_objective

        plot_objective(evals, args.plot)
    if args.json:
        print_json([e.to_json() for e in evals])
    else:
        for e in evals:
            print(f"{e.magnet:>12}  W {e.separation_m * 100:6.2f} cm  objective "
                  f"{e.objective_ut_cm:10.2f} µT·cm  Σ|ΔB| {e.sum_abs_db_ut:10.2f} µT")
    return EXIT_OK


def _cmd_optimize(args: argparse.Namespace) -> int:
    _check_plot(args)
    mags = _magnets(args, ["a", "b", "c", "d"])
    sep = _positive(parse_grid(args.separation_cm, "--separation-cm"), "--separation-cm")
    dist, ang = _grids(args)
    limit = None
    if args.max_separation_cm is not None:
        limit = args.max_separation_cm / 100.0
    progress(f"design: sweeping {len(mags)} magnets x {len(sep)} separations x "
             f"{len(dist)} distances x {len(ang)} angles")
    optima, best = design.optimize(mags, [s / 100.0 for s in sep], dist, ang, _br(args), limit)
    if args.plot:
        from virgort.magnetics.plots import plot_objective

        plot_objective(design.evaluate(mags, [s / 100.0 for s in sep], dist, ang, _br(args)),
                       args.plot)
    out: dict[str, Any] = {
        "objective_unit": "uT*cm",
        "angles_deg": [round(math.degrees(a), 6) for a in ang],
        "max_separation_cm": args.max_separation_cm,
        "magnets": [o.to_json() for o in optima],
        "best": None if best is None else {
            "magnet": best.magnet,
            "separation_cm": round((best.constrained_separation_m or 0.0) * 100.0, 6),
            "objective": best.constrained_objective_ut_cm,
        },
    }
    if args.json:
        print_json(out)
    else:
        for o in optima:
            print(f"{o.magnet:>12}  best W {o.best_separation_m * 100:6.2f} cm  "
                  f"objective {o.best_objective_ut_cm:10.2f} µT·cm")
        if out["best"]:
            b = out["best"]
            print(f"best within limit: magnet {b['magnet']} at W {b['separation_cm']} cm")
        else:
            print("no separation on the grid fits the limit")
    return EXIT_OK


def _cmd_calibrate(args: argparse.Namespace) -> int:
    _check_plot(args)
    cfg = config_from_args(args).magnets
    name = args.magnet[0] if args.magnet else cfg.magnet
    magnet = _magnets(args, [name])[0]
    setup = calibrate.CalibrationSetup(
        magnet=name,
        separation_m=(args.separation_cm / 100.0) if args.separation_cm else cfg.separation_m,
        br_T=cfg.br_T,
        seed=args.seed,
    )
    if args.noise_ut is not None:
        setup = replace(setup, noise_ut=args.noise_ut)
    if args.samples is not None:
        setup = replace(setup, samples_per_point=args.samples)
    if args.misalignment_deg is not None:
        setup = replace(setup, misalignment_deg=args.misalignment_deg)
    if args.no_misalignment:
        setup = replace(setup, misalignment_deg=0.0)
    if args.no_offset:
        setup = replace(setup, sensor_offset_m=(0.0, 0.0, 0.0))
    result = calibrate.run_calibration(setup, magnet=magnet)
    if args.plot:
        from virgort.magnetics.plots import plot_calibration

        plot_calibration(result, args.plot)
    if args.json:
        print_json(result.to_json())
    else:
        for a in result.angles:
            j = a.to_json()
            print(f"designed {j['designed_deg']:6.1f}°  detected {j['mean_detected_deg']:7.2f}°"
                  f"  mean error {j['mean_error_pct']:.2f} %  max {j['max_error_deg']:.2f}°")
        print(f"|ΔB| = {result.k_ut_cm:.0f} µT·cm^{result.n:.2f} · D^-{result.n:.3f}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("design", parents=parents, help="magnet design and calibration study")
    dsub = p.add_subparsers(dest="design_command", metavar="ACTION")
    shared = argparse.ArgumentParser(add_help=False)
    shared.add_argument("--json", action="store_true", help="JSON on stdout")
    shared.add_argument("--catalog", metavar="FILE", help="TOML file of extra [[magnet]] entries")
    shared.add_argument("--plot", metavar="FILE", help="write a PNG figure")
    grids = argparse.ArgumentParser(add_help=False)
    grids.add_argument("--magnet", action="append", metavar="NAME", help="repeatable")
    grids.add_argument("--distance-cm", default="3:10:0.5",
                       help="wall distances D, list or start:stop:step (default 3:10:0.5)")
    grids.add_argument("--angle-deg", default="-45:45:5",
                       help="approach angles averaged per distance (default -45:45:5)")
    both = [*parents, shared]
    positive = ranged(float, 0.0, lo_open=True)

    c = dsub.add_parser("catalog", parents=both, help="list the magnets")
    c.set_defaults(func=_cmd_catalog)

    e = dsub.add_parser("evaluate", parents=[*both, grids], help="objective (4) per W")
    e.add_argument("--separation-cm", required=True, help="W values, e.g. 2,4,6 or 1:10:0.5")
    e.set_defaults(func=_cmd_evaluate)

    o = dsub.add_parser("optimize", parents=[*both, grids], help="best W per magnet")
    o.add_argument("--separation-cm", default="1:11:0.1", help="W grid (default 1:11:0.1)")
    o.add_argument("--max-separation-cm", type=positive, help="space limit on W, cm")
    o.set_defaults(func=_cmd_optimize)

    k = dsub.add_parser("calibrate", parents=both, help="simulated section 4.1 study")
    k.add_argument("--magnet", action="append", metavar="NAME", help="default: config")
    k.add_argument("--separation-cm", type=positive, help="W, cm (default: config)")
    k.add_argument("--seed", type=ranged(int, 0), default=1)
    k.add_argument("--noise-ut", type=ranged(float, 0.0),
                   help="sensor noise, 1σ per axis, µT (1.5)")
    k.add_argument("--samples", type=ranged(int, 1, MAX_SAMPLES),
                   help="samples averaged per point (80)")
    k.add_argument("--misalignment-deg", type=ranged(float, 0.0, 20.0),
                   help="top magnet tilt, deg (1.5)")
    k.add_argument("--no-misalignment", action="store_true", help="perfectly aligned magnets")
    k.add_argument("--no-offset", action="store_true", help="sensor exactly at the midpoint")
    k.set_defaults(func=_cmd_calibrate)

    def _usage(args: argparse.Namespace) -> int:
        p.print_help(sys.stderr)
        return 2

    p.set_defaults(func=_usage)


