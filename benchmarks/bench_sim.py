"""Simulator speed: us per time step and real-time factor, rigid and MEM; FEM / MEM cost ratio.

    python benchmarks/bench_sim.py [--repeat 3] [--skip-fem] [--skip-compile]

A full stop from 70 m/s at 10 kN m (dry, 1.5 mm sinusoid; rigid: smooth rail) at the default
0.2 ms step, best of --repeat runs, one core. Compile time is measured apart, in a subprocess
with an empty numba cache. The FEM / MEM ratio is on the paper's verification case (four wheel
loads decelerating from 70 m/s at 3 m/s^2 for 9 s), with the agreement of the two profiles. The MEM
figure is the physics floor the other benchmarks are set beside (``benchmarks/floor.py``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import brake_env  # noqa: E402
from brake_env.moving_loads import simulate_moving_loads  # noqa: E402

COLD = """
import time
t0 = time.perf_counter()
import brake_env
from brake_env.moving_loads import simulate_moving_loads
t1 = time.perf_counter()
brake_env.simulate_braking(1e3, max_duration_s=0.002, run_in_s=0.0)
t2 = time.perf_counter()
simulate_moving_loads([1e4], [0.0], 10.0, 0.0, duration_s=0.002)
t3 = time.perf_counter()
print(f"{t1 - t0:.2f} {t2 - t1:.2f} {t3 - t2:.2f}")
"""


def cold_compile_s() -> tuple[float, float, float]:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
        out = subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True, text=True, check=True)
    a, b, c = (float(x) for x in out.stdout.split())
    return a, b, c


def braking(track: str, repeat: int) -> dict:
    opts = dict(track=track) if track == "mem" else dict(track=track, irregularity="smooth")
    brake_env.simulate_braking(10e3, max_duration_s=0.01, **opts)        # load the cache
    best = None
    for _ in range(repeat):
        r = brake_env.simulate_braking(10e3, **opts)
        if best is None or r.wall_time_s < best.wall_time_s:
            best = r
    return {"us_per_step": 1e6 * best.wall_time_s / best.steps, "rtf": best.braking_time_s / best.wall_time_s,
            "steps": best.steps, "wall_s": best.wall_time_s, "tb": best.braking_time_s}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-fem", action="store_true")
    ap.add_argument("--skip-compile", action="store_true")
    args = ap.parse_args()
    print(f"brake_env {brake_env.__version__}, numba threads {os.environ.get('NUMBA_NUM_THREADS')}, "
          f"python {sys.version.split()[0]}")
    if not args.skip_compile:
        imp, comp_brake, comp_ml = cold_compile_s()
        print(f"cold start (empty numba cache): import {imp:.2f} s, braking kernels compile {comp_brake:.1f} s, "
              f"moving-load kernel compile {comp_ml:.1f} s")
    for track in ("rigid", "mem"):
        b = braking(track, args.repeat)
        print(f"{track:5s} full stop 70 m/s, 10 kN m: {b['us_per_step']:6.2f} us/step  real-time factor "
              f"{b['rtf']:6.1f}x  ({b['steps']} steps in {b['wall_s']:.3f} s, tb = {b['tb']:.3f} s)")
    ref = brake_env.simulate_braking(10e3, speed_refactor_tolerance_mps=0.0)
    dflt = brake_env.simulate_braking(10e3)
    print(f"MEM matrices rebuilt every step vs every 0.5 m/s: tb {ref.braking_time_s:.6f} vs "
          f"{dflt.braking_time_s:.6f} s, wall {ref.wall_time_s:.2f} vs {dflt.wall_time_s:.2f} s")
    if not args.skip_fem:
        loads, offs = [73575.0] * 4, [10.0, 7.5, -7.5, -10.0]
        simulate_moving_loads(loads, offs, 70.0, 3.0, 0.01, track="fem")
        mem = simulate_moving_loads(loads, offs, 70.0, 3.0, 9.0, track="mem")
        fem = simulate_moving_loads(loads, offs, 70.0, 3.0, 9.0, track="fem")
        err = np.max(np.abs(mem.deflection_m - fem.deflection_m)) / np.max(np.abs(fem.deflection_m))
        print(f"verification case (9 s): MEM {mem.n_dof} DOF {mem.us_per_step:.2f} us/step ({mem.wall_time_s:.2f} s), "
              f"FEM {fem.n_dof} DOF {fem.us_per_step:.1f} us/step ({fem.wall_time_s:.2f} s): "
              f"FEM / MEM cost {fem.wall_time_s / mem.wall_time_s:.0f}x, profiles differ by {100 * err:.3f} % of the peak")


if __name__ == "__main__":
    main()
