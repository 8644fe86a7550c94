"""The paper's studies besides Table 3: thresholds, torque sweeps (Figs 5-10), MEM vs FEM (Fig 3),
the braking history at 11 kN m (Fig 4), a sensitivity study, and the Markdown report of them all.

Every case function is module-level and returns JSON-serialisable data, so that the case runner can
send it to processes or Ray and cache it by its parameters.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..moving_loads import simulate_moving_loads
from ..simulator import simulate_braking
from .runner import run_cases
from .table3 import table3_case
from ..atomic_io import atomic_output, atomic_write_text

SPEEDS = (50.0, 70.0, 90.0)
RAILS = ("dry", "wet")
THRESHOLD_CASES = ((50.0, "dry"), (70.0, "dry"), (90.0, "dry"), (70.0, "wet"))


# ---------------------------------------------------------------- thresholds

def _sliding(torque_nm: float, initial_speed_mps: float, rail: str, options: dict[str, Any]) -> list[bool]:
    r = simulate_braking(torque_nm, initial_speed_mps, rail, **options)
    return [t is not None for t in r.lock_time_s]


def threshold_case(kind: str, initial_speed_mps: float, rail: str, tolerance_nm: float = 25.0,
                   high_nm: float = 60e3, **options: Any) -> dict[str, Any]:
    """Bisection for the optimal torque (the largest at which no wheel slides, docs/physics.md section 4) or the
    critical torque (the smallest at which all four do), in N m."""
    if kind not in ("optimal", "critical"):
        raise ValueError(f"kind = {kind!r}: must be 'optimal' or 'critical'")
    predicate = (lambda s: any(s)) if kind == "optimal" else (lambda s: all(s))
    lo, hi, runs = 0.0, high_nm, 0
    if not predicate(_sliding(hi, initial_speed_mps, rail, options)):
        return {"kind": kind, "initial_speed_mps": initial_speed_mps, "rail": rail, "torque_nm": None,
                "runs": 1, "note": f"not reached below {high_nm:g} N m"}
    while hi - lo > tolerance_nm:
        mid = 0.5 * (lo + hi)
        runs += 1
        if predicate(_sliding(mid, initial_speed_mps, rail, options)):
            hi = mid
        else:
            lo = mid
    torque = lo if kind == "optimal" else hi
    return {"kind": kind, "initial_speed_mps": initial_speed_mps, "rail": rail, "torque_nm": torque, "runs": runs + 1}


def run_thresholds(cases=THRESHOLD_CASES, runner: dict[str, Any] | None = None, **options: Any) -> list[dict[str, Any]]:
    jobs = [dict(kind=k, initial_speed_mps=v, rail=r, **options) for v, r in cases for k in ("optimal", "critical")]
    res = run_cases(threshold_case, jobs, desc="thresholds", **(runner or {}))
    rows = []
    for v, r in cases:
        opt = next(x for x in res if x["initial_speed_mps"] == v and x["rail"] == r and x["kind"] == "optimal")
        crit = next(x for x in res if x["initial_speed_mps"] == v and x["rail"] == r and x["kind"] == "critical")
        rows.append({"initial_speed_mps": v, "rail": r, "optimal_torque_nm": opt["torque_nm"],
                     "critical_torque_nm": crit["torque_nm"]})
    return rows


def format_thresholds(rows: list[dict[str, Any]], title: str = "") -> str:
    f = lambda x: "      -" if x is None else f"{x / 1e3:7.2f}"
    lines = [title] if title else []
    lines.append(f"{'speed m/s':>9}  {'rail':4}  {'optimal kNm':>11}  {'critical kNm':>12}")
    for r in rows:
        lines.append(f"{r['initial_speed_mps']:9.0f}  {r['rail']:4}  {f(r['optimal_torque_nm']):>11}  "
                     f"{f(r['critical_torque_nm']):>12}")
    return "\n".join(lines)


# ---------------------------------------------------------------- sweep (Figs 5-10)

def run_sweep(torques_knm=None, speeds=SPEEDS, rails=RAILS, runner: dict[str, Any] | None = None,
              **options: Any) -> list[dict[str, Any]]:
    torques = list(torques_knm) if torques_knm is not None else [float(t) for t in range(1, 26)]
    jobs = [dict(torque_knm=t, initial_speed_mps=v, rail=r, **options) for r in rails for v in speeds for t in torques]
    res = run_cases(table3_case, jobs, desc="sweep", **(runner or {}))
    rows = []
    for job, r in zip(jobs, res):
        rows.append({"torque_knm": job["torque_knm"], "initial_speed_mps": job["initial_speed_mps"], "rail": job["rail"],
                     "braking_distance_m": r["braking_distance_m"], "braking_time_s": r["braking_time_s"],
                     "sliding_trailing_s": r["locked_duration_s"][3], "sliding_leading_s": r["locked_duration_s"][0],
                     "daf_trailing": r["daf"][3], "daf_leading": r["daf"][0], "lock_time_s": r["lock_time_s"]})
    return rows


SWEEP_PANELS = (("braking_distance_m", "braking distance (m)"), ("braking_time_s", "braking time (s)"),
                ("sliding_trailing_s", "sliding, trailing wheel 4 (s)"), ("sliding_leading_s", "sliding, leading wheel 1 (s)"),
                ("daf_trailing", "DAF, trailing wheel 4"), ("daf_leading", "DAF, leading wheel 1"))


def format_sweep(rows: list[dict[str, Any]]) -> str:
    lines = [f"{'rail':4} {'v0':>4} {'Tb kNm':>6} {'dist m':>8} {'tb s':>7} {'slide4 s':>8} {'slide1 s':>8} "
             f"{'DAF4':>5} {'DAF1':>5}"]
    for r in rows:
        lines.append(f"{r['rail']:4} {r['initial_speed_mps']:4.0f} {r['torque_knm']:6.1f} "
                     f"{(r['braking_distance_m'] or math.nan):8.1f} {(r['braking_time_s'] or math.nan):7.2f} "
                     f"{r['sliding_trailing_s']:8.2f} {r['sliding_leading_s']:8.2f} {r['daf_trailing']:5.2f} "
                     f"{r['daf_leading']:5.2f}")
    return "\n".join(lines)


def plot_sweep(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    plt = _pyplot()
    paths = []
    for rail in dict.fromkeys(r["rail"] for r in rows):
        fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
        for ax, (key, label) in zip(axes.ravel(), SWEEP_PANELS):
            for v in dict.fromkeys(r["initial_speed_mps"] for r in rows):
                pts = [(r["torque_knm"], r[key]) for r in rows if r["rail"] == rail and r["initial_speed_mps"] == v]
                ax.plot([p[0] for p in pts], [np.nan if p[1] is None else p[1] for p in pts], "o-", ms=3,
                        label=f"{v:g} m/s")
            ax.set_xlabel("braking torque (kN m)")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, 0].legend()
        fig.suptitle(f"torque sweep, {rail} rail (the paper's Figs 5-10)")
        fig.tight_layout()
        path = out / f"sweep_{rail}.png"
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        paths.append(path)
    return paths


# ---------------------------------------------------------------- verify (Fig 3)

def verify_case(track: str, duration_s: float = 9.0, initial_speed_mps: float = 70.0,
                deceleration_mps2: float = 3.0, **options: Any) -> dict[str, Any]:
    loads, offsets = [73_575.0] * 4, [10.0, 7.5, -7.5, -10.0]
    r = simulate_moving_loads(loads, offsets, initial_speed_mps, deceleration_mps2, duration_s, track=track, **options)
    return {"track": track, "r_m": r.r_m.tolist(), "deflection_m": r.deflection_m.tolist(), "wall_time_s": r.wall_time_s,
            "us_per_step": r.us_per_step, "n_dof": r.n_dof, "travel_m": r.travel_m, "final_speed_mps": r.final_speed_mps}


def run_verify(runner: dict[str, Any] | None = None, **options: Any) -> dict[str, Any]:
    mem, fem = run_cases(verify_case, [dict(track="mem", **options), dict(track="fem", **options)], desc="verify",
                         **(runner or {}))
    d_mem, d_fem = np.array(mem["deflection_m"]), np.array(fem["deflection_m"])
    err = float(np.max(np.abs(d_mem - d_fem)) / np.max(np.abs(d_fem)))
    return {"mem": mem, "fem": fem, "max_difference_of_peak": err, "cost_ratio": fem["wall_time_s"] / mem["wall_time_s"]}


def format_verify(res: dict[str, Any]) -> str:
    m, f = res["mem"], res["fem"]
    return (f"MEM vs FEM, 4 wheel loads decelerating from 70 m/s at 3 m/s^2, after 9 s ({m['travel_m']:.1f} m, "
            f"{m['final_speed_mps']:.0f} m/s):\n"
            f"  MEM {m['n_dof']:5d} DOF  wall {m['wall_time_s']:7.2f} s  ({m['us_per_step']:.1f} us/step)\n"
            f"  FEM {f['n_dof']:5d} DOF  wall {f['wall_time_s']:7.2f} s  ({f['us_per_step']:.1f} us/step)\n"
            f"  largest difference {100 * res['max_difference_of_peak']:.3f} % of the peak deflection; "
            f"FEM / MEM cost {res['cost_ratio']:.0f}x")


def plot_verify(res: dict[str, Any], out: Path) -> list[Path]:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for key, style in (("fem", "k-"), ("mem", "r--")):
        ax.plot(res[key]["r_m"], 1e3 * np.array(res[key]["deflection_m"]), style, label=key.upper())
    ax.set_xlabel("r = x - s (m)")
    ax.set_ylabel("rail deflection (mm)")
    ax.set_title("MEM vs FEM after 9 s of deceleration (the paper's Fig. 3)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "verify.png"
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return [path]


# ---------------------------------------------------------------- history (Fig 4)

def history_case(torque_knm: float = 11.0, initial_speed_mps: float = 70.0, rail: str = "dry",
                 **options: Any) -> dict[str, Any]:
    # 200 Hz: the wheels pass the 3 m sinusoid at up to 23 Hz and a coarser sampling aliases it
    r = simulate_braking(torque_knm * 1e3, initial_speed_mps, rail, output_interval_s=0.005, **options)
    return {"torque_knm": torque_knm, "t_s": r.t_s.tolist(), "speed_mps": r.speed_mps.tolist(),
            "wheel_speed_rad_s": r.wheel_speed_rad_s.tolist(), "deceleration_mps2": r.deceleration_mps2.tolist(),
            "braking_time_s": r.braking_time_s, "braking_distance_m": r.braking_distance_m,
            "lock_time_s": r.lock_time_s, "wheel_radius_m": r.scenario["train"]["Rw"]}


def run_history(torque_knm: float = 11.0, runner: dict[str, Any] | None = None, **options: Any) -> dict[str, Any]:
    return run_cases(history_case, [dict(torque_knm=torque_knm, **options)], desc="history", **(runner or {}))[0]


def format_history(h: dict[str, Any]) -> str:
    f = lambda x: "-" if x is None else f"{x:.2f} s"
    return (f"braking at {h['torque_knm']:g} kN m: stop after {h['braking_time_s']:.2f} s and "
            f"{h['braking_distance_m']:.0f} m (paper: 26.6 s, 932 m); lock times wheel 1..4: "
            + ", ".join(f(x) for x in h["lock_time_s"]))


def plot_history(h: dict[str, Any], out: Path) -> list[Path]:
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    t = np.array(h["t_s"])
    w = np.array(h["wheel_speed_rad_s"])
    a1.plot(t, np.array(h["speed_mps"]) / h["wheel_radius_m"], "k--", lw=1.5, label="train speed / Rw")
    for i in range(4):
        a1.plot(t, w[:, i], lw=1, label=f"wheel {i + 1}")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("angular speed (rad/s)")
    a1.legend(fontsize=8)
    a2.plot(t, h["deceleration_mps2"], "k")
    a2.set_xlabel("t (s)")
    a2.set_ylabel("deceleration (m/s^2)")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    fig.suptitle(f"braking at {h['torque_knm']:g} kN m, 70 m/s, dry rail (the paper's Fig. 4)")
    fig.tight_layout()
    path = out / "history.png"
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return [path]


# ---------------------------------------------------------------- sensitivity of the thresholds

SENSITIVITY_VARIANTS: tuple[tuple[str, Any], ...] = (
    ("winkler_stiffness", 1e7), ("winkler_stiffness", 2e7), ("winkler_stiffness", 5e7),
    ("irregularity_wavelength_m", 2.5), ("irregularity_wavelength_m", 4.0),
    ("irregularity_amplitude_m", 0.5e-3), ("irregularity_amplitude_m", 1.0e-3),
    ("h1", 0.65), ("h1", 1.05), ("h2", 0.20), ("h2", 0.30), ("h3", 0.25), ("h3", 0.35),
    ("time_step_s", 1e-4),
)


def run_sensitivity(variants=SENSITIVITY_VARIANTS, runner: dict[str, Any] | None = None,
                    **options: Any) -> list[dict[str, Any]]:
    """Optimal and critical torque at 70 m/s on dry rail, one parameter changed at a time.

    The irregularity variants apply to the sinusoid only: with another irregularity they are left out.
    """
    if options.get("irregularity", "sinusoid") != "sinusoid":
        variants = tuple(v for v in variants if not v[0].startswith("irregularity_"))
    labels = [("baseline", None), *variants]
    settings = [dict(options)] + [{**options, name: value} for name, value in variants]
    jobs = [dict(kind=k, initial_speed_mps=70.0, rail="dry", **st) for st in settings for k in ("optimal", "critical")]
    res = run_cases(threshold_case, jobs, desc="sensitivity", **(runner or {}))
    return [{"parameter": name, "value": value, "optimal_torque_nm": res[2 * k]["torque_nm"],
             "critical_torque_nm": res[2 * k + 1]["torque_nm"]} for k, (name, value) in enumerate(labels)]


def format_sensitivity(rows: list[dict[str, Any]]) -> str:
    f = lambda x: "      -" if x is None else f"{x / 1e3:7.2f}"
    lines = [f"{'parameter':26} {'value':>9}  {'optimal kNm':>11}  {'critical kNm':>12}"]
    for r in rows:
        val = "" if r["value"] is None else f"{r['value']:g}"
        lines.append(f"{r['parameter']:26} {val:>9}  {f(r['optimal_torque_nm']):>11}  {f(r['critical_torque_nm']):>12}")
    return "\n".join(lines)


# ---------------------------------------------------------------- helpers and the report

def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_json(out: Path, name: str, data: Any) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    atomic_write_text(path, json.dumps(data, indent=1, default=float))
    return path


def write_report(out: Path, sections: list[tuple[str, str, list[Path]]]) -> Path:
    lines = ["# HSBrake: the paper's studies", "",
             "Generated by `python -m brake_env.studies all`. Model, parameters and choices: docs/physics.md.", ""]
    for title, table, figures in sections:
        lines += [f"## {title}", "", "```", table, "```", ""]
        lines += [f"![{p.stem}]({p.name})" for p in figures]
        lines.append("")
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path
