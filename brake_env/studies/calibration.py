"""The one calibration of the values the paper leaves out: h1, h2, h3 and Kalker's c11 on Table 3.

A grid search over the torque rows whose locking is sensitive to them (10 to 13.5 kN m). The
objective is that of the acceptance test: first the number of wheels whose lock / no-lock state
differs from the paper's, then the largest lock-time error. c11 stays within 4.6-4.9 (the range
Kalker's table gives for plausible ellipse ratios, docs/physics.md section 12). The chosen values are the
package defaults (``TrainParams``, ``ContactParams``); ``docs/physics.md`` records the run.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

from .runner import run_cases
from .table3 import PAPER_TABLE3, table3_case
from ..atomic_io import atomic_write_text

ROWS_KNM = (10.0, 10.5, 11.0, 13.0, 13.5)
GRID = {
    "kalker_c11": (4.63, 4.8, 4.9),
    "h1": (0.7, 0.85, 1.0, 1.3),
    "h2": (0.22, 0.25, 0.28, 0.3),
    "h3": (0.25, 0.3),
}


def score(rows: list[dict[str, Any]]) -> tuple[int, float, float]:
    mismatches, worst, sq = 0, 0.0, 0.0
    for row in rows:
        for ours, ref in zip(row["lock_time_s"], PAPER_TABLE3[row["torque_knm"]][1]):
            if (ours is None) != (ref is None):
                mismatches += 1
            elif ours is not None:
                worst = max(worst, abs(ours - ref))
                sq += (ours - ref) ** 2
    return mismatches, worst, sq


def main(out: Path | None, jobs: int | None, options: dict[str, Any], grid: dict | None = None,
         progress: bool = True, runner: dict[str, Any] | None = None) -> dict[str, Any]:
    grid = GRID if grid is None else grid
    names = list(grid)
    points = [dict(zip(names, vals)) for vals in itertools.product(*grid.values())]
    cases = [dict(torque_knm=t, **options, **p) for p in points for t in ROWS_KNM]
    rows = run_cases(table3_case, cases, desc="calibration", **(runner or {"jobs": jobs, "progress": progress}))
    results = []
    for k, p in enumerate(points):
        chunk = rows[k * len(ROWS_KNM):(k + 1) * len(ROWS_KNM)]
        results.append({"params": p, "score": score(chunk)})
    results.sort(key=lambda r: r["score"])
    print(f"{'rank':>4}  {'mismatches':>10} {'max err (s)':>11} {'sum sq':>7}  parameters")
    for i, r in enumerate(results[:10]):
        m, w, s = r["score"]
        print(f"{i + 1:4d}  {m:10d} {w:11.3f} {s:7.3f}  {r['params']}")
    best = results[0]
    print(f"\nbest: {best['params']}")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "calibration.json", json.dumps(results, indent=1))
        print(f"wrote {out / 'calibration.json'}")
    return best
