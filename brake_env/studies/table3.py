"""The paper's Table 3: sliding behaviour of each wheel against the braking torque (70 m/s, dry).

Each row: one constant torque on all four wheels from t = 0; the braking time and, per wheel,
the time from brake application to the onset of sliding (docs/physics.md section 4). Printed beside
the paper's numbers with the acceptance checks (same wheels lock; tb within 4 %; lock times
within 0.5 s), and optionally for other Winkler stiffnesses and irregularity wavelengths.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..simulator import simulate_braking
from .runner import run_cases
from ..atomic_io import atomic_write_text

# torque (kN m): (tb (s), lock times of wheels 1..4 (s) or None)
PAPER_TABLE3: dict[float, tuple[float, tuple[float | None, ...]]] = {
    1.0: (203.50, (None, None, None, None)),
    6.0: (40.50, (None, None, None, None)),
    10.0: (24.70, (None, None, None, None)),
    10.5: (25.30, (None, None, None, 4.65)),
    11.0: (26.60, (None, 4.00, None, 3.53)),
    13.0: (26.90, (None, 2.34, 3.40, 2.31)),
    13.5: (30.10, (3.29, 2.20, 2.88, 2.14)),
    20.0: (30.30, (1.23, 1.09, 1.20, 1.08)),
    25.0: (30.30, (0.86, 0.79, 0.84, 0.78)),
}
TB_TOLERANCE = 0.04
LOCK_TOLERANCE_S = 0.5


def table3_case(torque_knm: float, initial_speed_mps: float = 70.0, rail: str = "dry", track: str = "mem",
                **options: Any) -> dict[str, Any]:
    r = simulate_braking(torque_knm * 1e3, initial_speed_mps, rail, track, **options)
    return {"torque_knm": torque_knm, "braking_time_s": r.braking_time_s, "braking_distance_m": r.braking_distance_m,
            "lock_time_s": r.lock_time_s, "locked_duration_s": r.locked_duration_s, "daf": r.daf,
            "wall_time_s": r.wall_time_s}


def compare_row(row: dict[str, Any]) -> dict[str, Any]:
    tb_ref, locks_ref = PAPER_TABLE3[row["torque_knm"]]
    ours = row["lock_time_s"]
    same = all((a is None) == (b is None) for a, b in zip(ours, locks_ref))
    lock_err = max([abs(a - b) for a, b in zip(ours, locks_ref) if a is not None and b is not None], default=0.0)
    tb_err = abs(row["braking_time_s"] - tb_ref) / tb_ref if row["braking_time_s"] else float("inf")
    return {"same_wheels_lock": same, "tb_rel_error": tb_err, "max_lock_error_s": lock_err,
            "ok": same and tb_err <= TB_TOLERANCE and lock_err <= LOCK_TOLERANCE_S}


def run_table3(torques_knm=None, jobs: int | None = None, progress: bool = True, runner: dict[str, Any] | None = None,
               **options: Any) -> list[dict[str, Any]]:
    torques = list(PAPER_TABLE3) if torques_knm is None else list(torques_knm)
    runner = dict(runner or {"jobs": jobs, "progress": progress})
    rows = run_cases(table3_case, [dict(torque_knm=t, **options) for t in torques], desc="table3", **runner)
    for row in rows:
        if row["torque_knm"] in PAPER_TABLE3:
            row["paper"] = {"braking_time_s": PAPER_TABLE3[row["torque_knm"]][0],
                            "lock_time_s": list(PAPER_TABLE3[row["torque_knm"]][1])}
            row["check"] = compare_row(row)
    return rows


def _fmt(x: float | None, width: int = 6) -> str:
    return f"{'-':>{width}}" if x is None else f"{x:{width}.2f}"


def format_table3(rows: list[dict[str, Any]], title: str = "") -> str:
    lines = []
    if title:
        lines.append(title)
    lines.append(f"{'Tb kNm':>6} | {'tb (s)':>7} {'paper':>7} {'err':>6} | "
                 f"{'ts4':>6} {'ts3':>6} {'ts2':>6} {'ts1':>6} | {'paper ts4..ts1':>27} | {'DAF':>5} | ok")
    for row in rows:
        lt = row["lock_time_s"]
        paper = row.get("paper")
        chk = row.get("check", {})
        ptb = f"{paper['braking_time_s']:7.2f}" if paper else f"{'':7}"
        err = f"{100 * chk['tb_rel_error']:5.1f}%" if chk else f"{'':6}"
        plocks = " ".join(_fmt(x) for x in paper["lock_time_s"][::-1]) if paper else ""
        lines.append(f"{row['torque_knm']:6.1f} | {row['braking_time_s']:7.2f} {ptb} {err} | "
                     + " ".join(_fmt(x) for x in lt[::-1]) + f" | {plocks:>27} | {max(row['daf']):5.2f} | "
                     + ("yes" if chk.get("ok") else ("no" if chk else "")))
    checks = [r["check"] for r in rows if "check" in r]
    if checks:
        lines.append(
            f"same wheels lock in {sum(c['same_wheels_lock'] for c in checks)}/{len(checks)} rows; "
            f"max tb error {100 * max(c['tb_rel_error'] for c in checks):.2f} % (limit {100 * TB_TOLERANCE:.0f} %); "
            f"max lock-time error {max(c['max_lock_error_s'] for c in checks):.2f} s (limit {LOCK_TOLERANCE_S} s)")
    return "\n".join(lines)


SENSITIVITY = {
    "winkler_stiffness": (1e7, 2e7, 5e7),
    "irregularity_wavelength_m": (2.0, 3.0, 4.0),
}


def main(out: Path | None, jobs: int | None, options: dict[str, Any], sensitivity: bool = False,
         torques=None, progress: bool = True, runner: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    rows = run_table3(torques, jobs=jobs, progress=progress, runner=runner, **options)
    print(format_table3(rows, "Table 3 (70 m/s, dry rail): ours beside the paper's"))
    result: dict[str, Any] = {"options": options, "rows": rows}
    if sensitivity:
        result["sensitivity"] = {}
        from ..params import Irregularity, TrackParams

        defaults = {"winkler_stiffness": TrackParams().winkler_stiffness,
                    "irregularity_wavelength_m": Irregularity.sinusoid().wavelength_m}
        for name, values in SENSITIVITY.items():
            for value in values:
                if options.get(name, defaults[name]) == value:
                    srows = rows                     # the value in force already: the table above
                else:
                    srows = run_table3(torques, jobs=jobs, progress=progress, runner=runner, **{**options, name: value})
                result["sensitivity"].setdefault(name, {})[str(value)] = srows
                print()
                print(format_table3(srows, f"with {name} = {value:g}"))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "table3.json", json.dumps(result, indent=1))
        print(f"\nwrote {out / 'table3.json'}")
    return rows
