"""The physics floor every benchmark is set beside: what the MEM's Newmark steps alone cost on this machine.

A benchmark's floor is ``Newmark steps x us per MEM step / cores``: the time the simulation itself needs,
whatever the env, the agents and the Python around it add. ``mem_step_us`` measures the step as
``benchmarks/bench_sim.py`` does (a full stop from 70 m/s at 10 kN m on one core, best of ``repeat``).
"""

from __future__ import annotations

import brake_env

NEWMARK_STEPS_PER_CONTROL = 50           # a 10 ms control interval at the default 0.2 ms time step


def mem_step_us(repeat: int = 2) -> float:
    """us per MEM Newmark step on one core (compile time excluded: the cache is loaded first)."""
    brake_env.simulate_braking(10e3, max_duration_s=0.01)
    best = min((brake_env.simulate_braking(10e3) for _ in range(repeat)), key=lambda r: r.wall_time_s)
    return 1e6 * best.wall_time_s / best.steps


def floor_line(control_steps: int, us_per_step: float, cores: int = 1, what: str = "") -> str:
    """One line: the floor of ``control_steps`` env steps (50 Newmark steps each) on ``cores`` cores."""
    newmark = control_steps * NEWMARK_STEPS_PER_CONTROL
    seconds = newmark * us_per_step * 1e-6 / cores
    amount = f"{seconds:.3f} s" if seconds >= 0.01 else f"{1e6 * seconds:.1f} us"
    return (f"floor{(' ' + what) if what else ''}: {newmark} Newmark steps x {us_per_step:.2f} us / {cores} "
            f"core{'s' if cores != 1 else ''} = {amount}")
