"""python -m brake_env.studies NAME [--out DIR] [--jobs N] [--ray ADDRESS] [--set name=value ...]

NAME:
  table3       the paper's Table 3 beside ours (--sensitivity adds k and wavelength variants)
  thresholds   optimal and critical torque at 50, 70, 90 m/s dry and 70 m/s wet, by bisection
  sweep        distance, time, sliding and DAF of wheels 1 and 4 against torque 1-25 kN m (Figs 5-10)
  verify       MEM against FEM for decelerating moving loads, with wall times (Fig 3)
  history      speed, wheel speeds and deceleration against time at 11 kN m (Fig 4)
  sensitivity  the thresholds at 70 m/s dry against k, wavelength, amplitude, h1..h3, time step
  calibrate    the grid search that fixed h1..h3 and c11
  all          everything above but calibrate, and OUT/report.md with the tables and figures

Each prints its table and writes JSON and PNG figures to --out (default: results). Cases run in
parallel on all cores (--jobs) or on a Ray cluster (--ray ADDRESS, "local" starts one here), with a
progress bar; results are cached by their parameters in OUT/cache, so a rerun is instant
(--no-cache to recompute). Any simulator option can be set with --set, e.g.
--set winkler_stiffness=2e7 --set time_step_s=1e-4 (see brake_env.option_names()).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ..options import option_names

STUDIES = ("table3", "thresholds", "sweep", "verify", "history", "sensitivity", "calibrate", "all")


def parse_value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text) if low.lstrip("-").isdigit() else float(text)
    except ValueError:
        return text


def parse_sets(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    known = set(option_names())
    for item in items or []:
        if "=" not in item:
            raise SystemExit(f"--set expects name=value, got {item!r}")
        name, value = item.split("=", 1)
        name = name.strip()
        if name not in known:
            raise SystemExit(f"--set: unknown option {name!r}; known: {', '.join(sorted(known))}")
        out[name] = parse_value(value)
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m brake_env.studies", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", choices=STUDIES)
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results)")
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default: all cores)")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="run the cases on a Ray cluster ('local': start one)")
    p.add_argument("--no-cache", action="store_true", help="recompute every case")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override any simulator option (repeatable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--torques", type=float, nargs="+", default=None, help="torques in kN m (table3, sweep)")
    p.add_argument("--speeds", type=float, nargs="+", default=None, help="initial speeds in m/s (sweep)")
    p.add_argument("--rails", nargs="+", choices=("dry", "wet"), default=None, help="rail conditions (sweep)")
    p.add_argument("--initial-speed", type=float, default=70.0, help="table3 and history (default 70 m/s)")
    p.add_argument("--track", choices=("mem", "rigid"), default="mem", help="braking studies' track")
    p.add_argument("--sensitivity", action="store_true", help="table3: also for k = 1, 2, 5e7 and wavelength 2, 3, 4 m")
    p.add_argument("--duration", type=float, default=9.0, help="verify: seconds of deceleration (default 9)")
    p.add_argument("--history-torque", type=float, default=11.0, help="history: torque in kN m (default 11)")
    p.add_argument("--threshold-tolerance", type=float, default=25.0,
                   help="thresholds, sensitivity: bisection tolerance in N m (default 25)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    options = parse_sets(args.set)
    out: Path = args.out
    from ..atomic_io import OutputError, check_writable

    try:
        check_writable(out, "--out")                # before the first case, not after an hour of them
    except OutputError as err:
        raise SystemExit(f"python -m brake_env.studies: {err}") from None
    runner = {"jobs": args.jobs, "progress": not args.no_progress, "ray_address": args.ray,
              "cache_dir": None if args.no_cache else out / "cache"}
    t0 = time.perf_counter()
    from . import paper

    braking = {"track": args.track, **options}
    sections: list[tuple[str, str, list[Path]]] = []
    want = set(STUDIES[:-2]) if args.study == "all" else {args.study}
    written: list[Path] = []

    if "table3" in want:
        from . import table3

        rows = table3.main(out, args.jobs, {"initial_speed_mps": args.initial_speed, **braking},
                           sensitivity=args.sensitivity, torques=args.torques, progress=not args.no_progress,
                           runner=runner)
        sections.append(("Table 3: sliding of each wheel against torque (70 m/s, dry)", table3.format_table3(rows), []))
        print()
    def publish(title: str, name: str, data: Any, text: str, plot=None) -> None:
        """Print a study's table, write its JSON and figures, and add it to the report."""
        print(text + "\n")
        written.append(paper.save_json(out, name, data))
        figs = plot(data, out) if plot is not None else []
        written.extend(figs)
        sections.append((title, text, figs))

    if "thresholds" in want:
        rows = paper.run_thresholds(runner=runner, tolerance_nm=args.threshold_tolerance, **braking)
        publish("Thresholds", "thresholds", rows,
                paper.format_thresholds(rows, "optimal (largest torque, no wheel slides) and critical "
                                              "(smallest, all four slide) torques"))
    if "sweep" in want:
        rows = paper.run_sweep(args.torques, args.speeds or paper.SPEEDS, args.rails or paper.RAILS, runner=runner,
                               **braking)
        publish("Torque sweep (Figs 5-10)", "sweep", rows, paper.format_sweep(rows), paper.plot_sweep)
    if "verify" in want:
        from ..moving_loads import MOVING_LOAD_OPTIONS

        res = paper.run_verify(runner=runner, duration_s=args.duration,
                               **{k: v for k, v in options.items() if k in MOVING_LOAD_OPTIONS})
        publish("MEM against FEM (Fig 3)", "verify", res, paper.format_verify(res), paper.plot_verify)
    if "history" in want:
        h = paper.run_history(args.history_torque, runner=runner, initial_speed_mps=args.initial_speed, **braking)
        publish("Braking history (Fig 4)", "history", h, paper.format_history(h), paper.plot_history)
    if "sensitivity" in want:
        rows = paper.run_sensitivity(runner=runner, tolerance_nm=args.threshold_tolerance, **braking)
        publish("Sensitivity of the thresholds (70 m/s, dry)", "sensitivity", rows, paper.format_sensitivity(rows))
    if args.study == "calibrate":
        from . import calibration

        calibration.main(out, args.jobs, options, progress=not args.no_progress, runner=runner)
    if args.study == "all":
        written.append(paper.write_report(out, sections))
    if written:
        print("wrote " + ", ".join(str(p) for p in written))
    print(f"({args.study}: {time.perf_counter() - t0:.1f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
