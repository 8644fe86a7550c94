"""Hyperparameter search with Optuna, the RL Zoo way: a TPE sampler over a recipe's hyperparameters, trials in
parallel, a median pruner fed by the protocol's validation, and a record of every trial.

    python -m agents.training.tuning --algo learned --env HSBrake-v0 --timesteps 50000 --trials 8 --jobs 2 \\
        --param learning_rate=log:1e-4:1e-3 --param n_steps=cat:32,64,128 \\
        --param policy_kwargs.log_std_init=float:-3:-1 --out runs/tune-learned

Each trial is one ordinary ``train.py`` run per seed (``--seeds``, one after the other) of the recipe in
agents/rl/hyperparams.yml (``--config``, ``--set`` as for train.py) with the trial's values, into
``OUT/trial_N/seed_S``: every trial is a run folder that ``evaluate.py`` and ``agents.protocol.aggregate`` read. The
objective, minimised, is the validation score the protocol chooses the checkpoint by (the mean distance over the
adhesion limit on its validation episodes at the best checkpoint, ``eval/validation.json``), averaged over the
trial's seeds; the held-out test set plays no part in the search. The recipe must have ``protocol``.

While a trial trains, each new validation is reported to the pruner (step ``k * timesteps + t`` for the k-th
seed at ``t`` steps, the mean over the seeds so far of the best score to date), and a trial the median pruner
stops is recorded as PRUNED. ``--jobs`` trials run at once, each child with ``cores // jobs`` numba threads and
one torch thread. The study lives in ``OUT/study.log`` (Optuna's journal storage): rerunning the command with
the same ``--out`` continues it. At the end ``OUT/trials.csv`` lists every trial (state, value, parameters, wall
time, folder), ``OUT/best.yml`` holds the best trial's configuration as train.py ``--set`` options (the
study's own ``--set`` options, then the trial's values), and the table is printed.

A parameter is ``NAME=KIND:SPEC``: ``float:LOW:HIGH``, ``log:LOW:HIGH`` (log-uniform), ``int:LOW:HIGH``,
``cat:A,B,...`` (each choice a YAML value). A dotted NAME sets a key inside a mapping of the recipe
(``policy_kwargs.log_std_init``, ``normalize.gamma``).
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import os
import shlex
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from brake_env.atomic_io import atomic_output, atomic_write_text

from .experiment import DEFAULT_CONFIG, child_command, child_env, load_config, threads_per_job

KINDS = ("float", "log", "int", "cat")

__all__ = ["Param", "parse_param", "apply_params", "set_options", "validation_progress", "main"]


@dataclass(frozen=True)
class Param:
    """One searched hyperparameter: ``name`` (dotted for a nested key), ``kind`` and its range or choices."""

    name: str
    kind: str
    low: float | None = None
    high: float | None = None
    choices: tuple[Any, ...] = ()

    def shown(self) -> list[Any]:
        """The choices as Optuna stores them: None, bool, int, float or str; a YAML mapping or list as its
        YAML text."""
        return [c if c is None or isinstance(c, (bool, int, float, str)) else
                yaml.safe_dump(c, default_flow_style=True).strip() for c in self.choices]

    def value(self, stored: Any) -> Any:
        """The hyperparameter's value for what Optuna stored (a trial's ``params`` entry)."""
        return self.choices[self.shown().index(stored)] if self.kind == "cat" else stored

    def suggest(self, trial) -> Any:
        if self.kind == "cat":
            return self.value(trial.suggest_categorical(self.name, self.shown()))
        if self.kind == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high))
        return trial.suggest_float(self.name, self.low, self.high, log=self.kind == "log")


def _split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside brackets and braces, so that a choice can be a YAML list or mapping."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch in "[{") - (ch in "]}")
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return [*parts, text[start:]]


def parse_param(text: str) -> Param:
    """``NAME=KIND:SPEC`` (see the module docstring) as a Param; a ValueError names what is wrong."""
    name, sep, spec = text.partition("=")
    name = name.strip()
    if not sep or not name or any(not part for part in name.split(".")):
        raise ValueError(f"--param {text!r}: expected NAME=KIND:SPEC, e.g. learning_rate=log:1e-5:1e-3")
    kind, sep, rest = spec.partition(":")
    if kind not in KINDS or not sep:
        raise ValueError(f"--param {text!r}: kind {kind!r} must be one of {KINDS}, followed by ':' and its range")
    if kind == "cat":
        choices = tuple(yaml.safe_load(c) for c in _split_top_level(rest))
        if len(choices) < 2:
            raise ValueError(f"--param {text!r}: a categorical parameter needs at least 2 choices, got {len(choices)}")
        return Param(name, kind, choices=choices)
    bounds = rest.split(":")
    if len(bounds) != 2:
        raise ValueError(f"--param {text!r}: {kind} expects LOW:HIGH, got {rest!r}")
    try:
        low, high = (int(b) for b in bounds) if kind == "int" else (float(b) for b in bounds)
    except ValueError:
        raise ValueError(f"--param {text!r}: bounds {rest!r} are not {'integers' if kind == 'int' else 'numbers'}") from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f"--param {text!r}: LOW = {low} must be finite and below HIGH = {high}")
    if kind == "log" and low <= 0:
        raise ValueError(f"--param {text!r}: a log-uniform range needs LOW > 0, got {low}")
    return Param(name, kind, low, high)


def apply_params(recipe: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """The recipe with the trial's values, a dotted name setting a key inside a mapping (which must exist:
    a misspelt parent is refused rather than added)."""
    cfg = copy.deepcopy(recipe)
    for name, value in values.items():
        *parents, leaf = name.split(".")
        node = cfg
        for i, key in enumerate(parents):
            child = node.get(key)
            if not isinstance(child, dict):
                where = ".".join(parents[: i + 1])
                raise ValueError(f"--param {name}: the recipe's {where} is {child!r}, not a mapping to set {leaf!r} in")
            node = child
        node[leaf] = value
    return cfg


def set_options(recipe: dict[str, Any], cfg: dict[str, Any]) -> list[str]:
    """train.py ``--set KEY=VALUE`` options that turn ``recipe`` into ``cfg`` (whole top-level values, YAML)."""
    out = []
    for key in cfg:
        if key not in recipe or recipe[key] != cfg[key]:
            out += ["--set", f"{key}={yaml.safe_dump(cfg[key], default_flow_style=True).strip().removesuffix('...').strip()}"]
    return out


def validation_progress(run: Path) -> list[tuple[int, float]]:
    """(steps, mean over the limit %) of every validation a run has written so far; a failed stop is +inf."""
    from ..protocol.aggregate import mean_pct

    path = run / "eval" / "validation.json"
    try:
        val = json.loads(path.read_text())
    except (OSError, ValueError):          # not written yet, or being written
        return []
    return [(int(t), mean_pct(row)) for t, row in zip(val["timesteps"], val["over_limit_pct"])]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.training.tuning", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=("ppo", "sac", "learned"), required=True)
    p.add_argument("--env", default="HSBrake-v0")
    p.add_argument("--timesteps", type=int, required=True, help="env steps per trial and seed")
    p.add_argument("--trials", type=int, required=True, help="trials to run (in addition to a continued study's)")
    p.add_argument("--jobs", type=int, default=None, help="trials at once (default: one per core)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=KIND:SPEC", required=True,
                   help="a searched hyperparameter, repeatable")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds per trial (default: 0)")
    p.add_argument("--sampler-seed", type=int, default=0, help="seed of the TPE sampler")
    p.add_argument("--pruner", choices=("median", "none"), default="median")
    p.add_argument("--startup-trials", type=int, default=5, help="trials before TPE and the pruner act (default 5)")
    p.add_argument("--out", type=Path, required=True, help="study folder")
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as for train.py, repeatable")
    return p


def _study_options(args: argparse.Namespace) -> list[str]:
    """The study's own ``--set`` options, as train.py arguments."""
    return [x for s in args.set for x in ("--set", s)]


def _objective(args: argparse.Namespace, recipe: dict[str, Any], params: list[Param], threads: str, lock):
    import optuna

    env = child_env(threads)

    def objective(trial) -> float:
        cfg = apply_params(recipe, {p.name: p.suggest(trial) for p in params})
        folder = args.out / f"trial_{trial.number}"
        trial.set_user_attr("folder", str(folder))
        base = child_command(["--algo", args.algo, "--env", args.env, "--timesteps", str(args.timesteps),
                              "--config", str(args.config), "--no-progress", *_study_options(args),
                              *set_options(recipe, cfg)])
        bests: list[float] = []
        t0 = time.perf_counter()
        folder.mkdir(parents=True, exist_ok=True)
        for k, seed in enumerate(args.seeds):
            run = folder / f"seed_{seed}"
            reported = 0
            best = math.inf
            with open(folder / f"seed_{seed}.log", "w") as log:
                proc = subprocess.Popen([*base, "--seed", str(seed), "--out", str(run)], env=env,
                                        stdout=log, stderr=subprocess.STDOUT)
                while True:
                    done = proc.poll() is not None
                    progress = validation_progress(run)
                    for steps, score in progress[reported:]:
                        best = min(best, score)
                        with lock:                          # Optuna's trial API from several threads
                            trial.report(sum(bests + [best]) / (k + 1), k * args.timesteps + steps)
                            prune = trial.should_prune()
                        if prune:
                            proc.kill()
                            proc.wait()
                            trial.set_user_attr("wall_s", time.perf_counter() - t0)
                            raise optuna.TrialPruned(f"at seed {seed}, {steps} steps: {best:+.2f} %")
                    reported = max(reported, len(progress))      # a read mid-write gives [], not a restart
                    if done:
                        break
                    time.sleep(1.0)
            if proc.returncode != 0:
                tail = (folder / f"seed_{seed}.log").read_text().strip().splitlines()[-1:]
                raise RuntimeError(f"trial {trial.number}, seed {seed}: train.py failed ({proc.returncode}): "
                                   f"{tail[0] if tail else ''}; log in {folder / f'seed_{seed}.log'}")
            if reported == 0:
                raise RuntimeError(f"trial {trial.number}, seed {seed}: train.py wrote no validation "
                                   f"(is eval_freq above --timesteps {args.timesteps}?)")
            bests.append(best)
        trial.set_user_attr("wall_s", time.perf_counter() - t0)
        trial.set_user_attr("seed_scores", [b if math.isfinite(b) else None for b in bests])
        return sum(bests) / len(bests)

    return objective


def _records(study) -> list[dict[str, Any]]:
    rows = []
    for t in study.trials:
        rows.append({"trial": t.number, "state": t.state.name,
                     "value": None if t.value is None or not math.isfinite(t.value) else round(t.value, 4),
                     **{f"param:{k}": v for k, v in t.params.items()},
                     "wall_s": round(t.user_attrs.get("wall_s", float("nan")), 1), "folder": t.user_attrs.get("folder")})
    return rows


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        params = [parse_param(p) for p in args.param]
        for name, value in (("--timesteps", args.timesteps), ("--trials", args.trials),
                            ("--jobs", 1 if args.jobs is None else args.jobs)):
            if value < 1:
                raise ValueError(f"{name} = {value}: must be at least 1")
        recipe = load_config(args.config, args.env, args.algo, args.set)
        if not recipe.get("protocol"):
            raise ValueError(f"[{args.env}][{args.algo}] has no protocol: the search scores trials on its "
                             f"validation; add --set 'protocol={{eval_freq: N}}'")
        apply_params(recipe, {p.name: (p.choices[0] if p.kind == "cat" else p.low) for p in params})
    except ValueError as err:
        raise SystemExit(f"agents.training.tuning: {err}") from None
    try:
        import optuna
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend
    except ImportError:
        raise SystemExit("agents.training.tuning needs optuna: pip install -e '.[rl]'") from None

    jobs = args.jobs or os.cpu_count() or 1
    threads = threads_per_job(jobs)
    args.out.mkdir(parents=True, exist_ok=True)
    storage = JournalStorage(JournalFileBackend(str(args.out / "study.log")))
    sampler = optuna.samplers.TPESampler(seed=args.sampler_seed, n_startup_trials=args.startup_trials)
    pruner = (optuna.pruners.MedianPruner(n_startup_trials=args.startup_trials) if args.pruner == "median"
              else optuna.pruners.NopPruner())
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name="hsbrake", storage=storage, sampler=sampler, pruner=pruner,
                                direction="minimize", load_if_exists=True)
    t0 = time.perf_counter()
    study.optimize(_objective(args, recipe, params, threads, threading.Lock()), n_trials=args.trials,
                   n_jobs=jobs, catch=(RuntimeError,))
    rows = _records(study)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_output(args.out / "trials.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"{'trial':>5}  {'state':9} {'value %':>9}  params")
    for r in rows:
        shown = " ".join(f"{k[6:]}={v}" for k, v in r.items() if k.startswith("param:"))
        value = "" if r["value"] is None else f"{r['value']:+9.2f}"
        print(f"{r['trial']:>5}  {r['state']:9} {value:>9}  {shown}")
    complete = [t for t in study.trials if t.state.name == "COMPLETE" and math.isfinite(t.value)]
    if complete:
        best = min(complete, key=lambda t: t.value)
        cfg = apply_params(recipe, {p.name: p.value(best.params[p.name]) for p in params})
        options = [*_study_options(args), *set_options(recipe, cfg)]
        atomic_write_text(args.out / "best.yml", yaml.safe_dump(
            {"trial": best.number, "value_pct": best.value, "params": best.params, "set": options[1::2],
             "folder": best.user_attrs.get("folder")}, sort_keys=False))
        print(f"best: trial {best.number}, {best.value:+.2f} % over the limit on validation; train it with "
              f"train.py --algo {args.algo} --env {args.env} "
              f"{' '.join(shlex.quote(o) for o in options)} (the study's --set options and the trial's values)")
    else:
        print("best: no trial completed")
    print(f"{args.trials} trials in {time.perf_counter() - t0:.0f} s ({jobs} at a time); "
          f"{args.out / 'trials.csv'}, {args.out / 'study.log'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
