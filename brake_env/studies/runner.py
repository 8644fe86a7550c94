"""Run many independent simulation cases: local processes by default, or a Ray cluster; cached.

A case is a plain dict of keyword arguments for a module-level function; results come back in
order. The numba cache is warmed in the parent first, so workers load compiled kernels instead
of compiling them each. With a cache folder, each result is stored as JSON under a hash of the
function, its arguments and the package version, so a rerun of a study is instant.
"""

from __future__ import annotations

import hashlib
import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable, Sequence

from ..atomic_io import atomic_write_json

__all__ = ["run_cases", "warm_numba_cache", "default_jobs", "case_key"]


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def warm_numba_cache() -> None:
    """Compile (or load) the braking kernels once in this process, so that the cache files exist."""
    from ..simulator import simulate_braking

    simulate_braking(1e3, 70.0, "dry", "mem", max_duration_s=0.002, run_in_s=0.0)


def _init_worker() -> None:
    """One thread per worker process: the pool already uses every core, and torch's and numba's
    default of all cores in each of N workers oversubscribes the machine (about 9x slower for RL
    agents on 2 cores)."""
    import sys

    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    from ..kernels import set_threads

    set_threads(1)


def _call(payload: tuple[Callable[..., Any], dict[str, Any]]) -> Any:
    fn, kwargs = payload
    return fn(**kwargs)


def case_key(fn: Callable[..., Any], case: dict[str, Any]) -> str:
    """Hash of the function's qualified name, its keyword arguments and the package version."""
    from .. import __version__

    text = json.dumps({"fn": f"{fn.__module__}.{fn.__qualname__}", "case": case, "version": __version__},
                      sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def run_cases(fn: Callable[..., Any], cases: Sequence[dict[str, Any]], jobs: int | None = None,
              progress: bool = True, desc: str = "cases", cache_dir: Path | None = None,
              ray_address: str | None = None, on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """fn(**case) for every case, in order.

    jobs: local worker processes (default: all cores; 1: in this process). ray_address: send the
    cases to a Ray cluster instead (``"local"`` starts one here). cache_dir: JSON results by case
    hash (results must then be JSON-serialisable), written atomically; cached cases are not run again.
    on_result(i, result): called as each case finishes (local runs: in the order they finish), so that a
    caller can keep them; on Ctrl-C the cases not started are cancelled and ``KeyboardInterrupt`` is raised.
    """
    from tqdm import tqdm

    cases = list(cases)
    out: list[Any] = [None] * len(cases)
    todo = list(range(len(cases)))
    paths: dict[int, Path] = {}
    if cache_dir is not None:
        cache_dir = Path(cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
        todo = []
        for i, c in enumerate(cases):
            paths[i] = cache_dir / f"{case_key(fn, c)}.json"
            try:
                out[i] = json.loads(paths[i].read_text())
            except FileNotFoundError:
                todo.append(i)
            except (OSError, ValueError):          # a corrupt entry: run the case again and rewrite it
                import warnings

                warnings.warn(f"{paths[i]}: corrupt cache entry; running the case again", stacklevel=2)
                todo.append(i)
    bar = tqdm(total=len(todo), desc=desc, disable=not progress or not todo, leave=False)

    def store(i: int, result: Any) -> None:
        out[i] = result
        if cache_dir is not None:
            atomic_write_json(paths[i], result, indent=None)
        if on_result is not None:
            on_result(i, result)
        bar.update()

    try:
        if not todo:
            return out
        if ray_address is not None:
            from .ray_backend import run_on_ray

            for i, r in zip(todo, run_on_ray(fn, [cases[i] for i in todo], ray_address)):
                store(i, r)
            return out
        jobs = default_jobs() if jobs is None else max(1, int(jobs))
        if jobs == 1 or len(todo) == 1:
            for i in todo:
                store(i, fn(**cases[i]))
            return out
        warm_numba_cache()
        ex = ProcessPoolExecutor(max_workers=min(jobs, len(todo)), initializer=_init_worker)
        try:
            futures = {ex.submit(_call, (fn, cases[i])): i for i in todo}
            for future in as_completed(futures):
                store(futures[future], future.result())
        except BaseException:
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        ex.shutdown(wait=True)
        return out
    finally:
        bar.close()
