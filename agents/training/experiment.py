"""The experiment manager behind ``train.py`` (RL Zoo's pattern): a recipe and a seed in, a run folder out.

    python train.py --algo ppo --env HSBrake-v0 --timesteps 300000 --seed 0 --out runs/ppo-hsbrake
    python -m agents.training.experiment ...      # the same command line

Hyperparameters come from ``agents/rl/hyperparams.yml``, keyed by env id and algorithm (``--config`` for another
file or a run's own ``config.yml``, ``--set key=value`` to override one). The run folder keeps the resolved
config (``config.yml``), the command line that rebuilds it (``command.txt``: ``python train.py ...`` with
relative paths), the commit (``commit.txt``), TensorBoard logs (``tb/``), checkpoints with their observation
normalisation (``checkpoints/``), the protocol's validation curve and chosen checkpoint (``eval/``) and test
score (``test.json``); the final model is ``model.zip`` with ``vecnormalize.json`` beside it, and
``training.json``, written last, records that the run finished. Every file is written atomically, so a kill at
any moment leaves the last complete state. ``initial_action`` in the config starts the policy's mean action
there (below the lock threshold). Ctrl-C or SIGTERM saves a checkpoint and prints the command that continues;
``--resume`` continues from the newest complete, loadable state (the final model, else the latest checkpoint
with its normalisation), says which, and refuses rather than restart from zero.
``--seeds`` trains several seeds side by side (local processes or a Ray cluster), each an ordinary run.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.callbacks import BaseCallback

from ..rl.recipe import ALGOS, RECIPE_KEYS
from ..protocol.suites import EVAL_ENV_SEED_OFFSET, TRAINING_SEED_LIMIT

__all__ = ["DEFAULT_CONFIG", "StopOnSignal", "build_parser", "load_config", "portable_command", "git_commit", "plan_resume",
           "set_initial_action", "threads_per_job", "child_env", "run_command", "run_seeds", "train", "main"]

PACKAGE_ROOT = Path(__file__).resolve().parents[2]            # the checkout: the folder holding agents/
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "rl" / "hyperparams.yml"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="train.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=ALGOS, required=True)
    p.add_argument("--env", default="HSBrake-v0", help="environment id (default: HSBrake-v0)")
    p.add_argument("--timesteps", type=int, required=True, help="total environment steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", type=int, nargs="+", default=None,
                   help="train these seeds side by side, into OUT/seed_S (local processes, or --ray)")
    p.add_argument("--jobs", type=int, default=None, help="with --seeds: parallel runs (default: one per core)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="with --seeds: run them on a Ray cluster (pip install -e '.[ray]'; 'local' starts one here)")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="hyperparameter YAML")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a hyperparameter (YAML value), repeatable")
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--device", default="cpu")
    return p


def load_config(path: Path, env_id: str, algo: str, overrides: list[str]) -> dict[str, Any]:
    """The hyperparameters of env_id and algo in a table keyed by env id (agents/rl/hyperparams.yml),
    or those of a run's own config.yml (to retrain a run, e.g. a shipped policy, as it was made)."""
    if not path.exists():
        raise SystemExit(f"train.py: --config {path}: no such file")
    table = yaml.safe_load(path.read_text())
    if isinstance(table, dict) and "hyperparameters" in table:
        if table.get("algo") != algo or table.get("env") != env_id:
            raise SystemExit(f"train.py: --config {path} is a run of --algo {table.get('algo')} --env {table.get('env')}")
        table = {env_id: {algo: table["hyperparameters"]}}
    if env_id not in table:
        raise SystemExit(f"{path}: no hyperparameters for env {env_id!r}; known: {', '.join(table)}")
    if algo not in table[env_id]:
        raise SystemExit(f"{path}: no {algo} hyperparameters for env {env_id!r}")
    cfg = dict(table[env_id][algo])
    for item in overrides:
        if "=" not in item:
            raise SystemExit(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        cfg[key.strip()] = yaml.safe_load(value)
    return cfg


def _relative(path: Path) -> str:
    """``path`` relative to the working folder where it lies inside it (else as given)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def portable_command(args: argparse.Namespace) -> str:
    """The ``python train.py ...`` line that rebuilds this one run (one seed), with relative paths: what a
    run folder's ``command.txt`` holds."""
    words = ["python", "train.py", "--algo", args.algo, "--env", args.env, "--timesteps", str(args.timesteps),
             "--seed", str(args.seed), "--out", _relative(args.out)]
    if Path(args.config).resolve() != DEFAULT_CONFIG:
        words += ["--config", _relative(args.config)]
    for item in args.set:
        words += ["--set", item]
    if args.resume:
        words.append("--resume")
    return " ".join(shlex.quote(w) for w in words)


def git_commit() -> str:
    """The checkout's commit, with ``(uncommitted changes)`` when tracked files differ from it."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=PACKAGE_ROOT, capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=PACKAGE_ROOT,
                               capture_output=True, text=True).stdout
        return out.stdout.strip() + (" (uncommitted changes)" if dirty.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def plan_resume(out: Path, args: argparse.Namespace):
    """What --resume continues from: the newest complete, loadable state of the run (its final model when
    ``training.json`` says it finished, else the latest checkpoint whose normalisation loads too), as a
    :class:`agents.rl.checkpoints.SavedState`, a line saying which, and the run's saved config. Checks everything
    before anything is written, and refuses instead of restarting from zero or with reset statistics."""
    from ..rl.checkpoints import complete_states, describe_state
    from ..rl.loading import CorruptFileError, read_run_config

    cfg_path = out / "config.yml"
    if not cfg_path.exists():
        raise SystemExit(f"train.py: --resume: {out} is not a run folder (no config.yml)")
    try:
        saved = read_run_config(cfg_path)
    except CorruptFileError as err:
        raise SystemExit(f"train.py: --resume: {err}") from None
    for name, asked in (("algo", args.algo), ("env", args.env)):
        if saved.get(name) != asked:
            raise SystemExit(f"train.py: --resume: {out} was trained with --{name} {saved.get(name)}, not {asked}")
    needs_norm = bool(saved["hyperparameters"].get("normalize"))
    states, skipped = complete_states(out, needs_norm)
    if not states:
        why = f" ({'; '.join(skipped)})" if skipped else ""
        raise SystemExit(f"train.py: --resume: {out} has no complete state to continue from{why}; start a new run "
                         f"in another folder")
    return states[0], describe_state(states[0], skipped), saved


def set_initial_action(model, value: float) -> None:
    """Start the policy's mean action at ``value`` for every state, e.g. a moderate torque below the lock
    threshold instead of the middle of the range, which locks every wheel: the bias of its last layer, whose
    weights are scaled to 1 % (PPO initialises its action head with that gain already; SAC's actor with
    PyTorch's default, which left the start state-dependent by +-0.2-0.5 of the range and put some wheels past
    the adhesion peak from the first step)."""
    import torch

    with torch.no_grad():
        if hasattr(model.policy, "action_net"):                       # PPO
            model.policy.action_net.bias.fill_(value)
        else:                                                          # SAC: tanh-squashed mean
            mu = model.policy.actor.mu                                 # Linear, or (gSDE) Linear + Hardtanh
            linear = mu if isinstance(mu, torch.nn.Linear) else [m for m in mu if isinstance(m, torch.nn.Linear)][-1]
            linear.weight.mul_(0.01)
            linear.bias.fill_(float(torch.atanh(torch.tensor(value))))


def threads_per_job(jobs: int) -> str:
    """The numba threads each of ``jobs`` child runs gets: the cores shared out, at least one."""
    return str(max(1, (os.cpu_count() or 1) // jobs))


def child_env(threads: str) -> dict[str, str]:
    """The environment of a child training run: ``threads`` numba threads and one torch (OMP) thread."""
    return {**os.environ, "NUMBA_NUM_THREADS": threads, "OMP_NUM_THREADS": "1"}


def child_command(words: list[str]) -> list[str]:
    """A child run's command: this module's command line with ``words``."""
    return [sys.executable, "-m", "agents.training.experiment", *words]


def run_command(cmd: list[str], threads: str, cwd: Path | None = None) -> tuple[int, str]:
    """Run one seed's training command with ``threads`` numba threads (one torch thread); (exit code,
    last line of its output). Local processes and Ray tasks both run it."""
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=child_env(threads))
    out = (res.stdout + res.stderr).strip()
    return res.returncode, out.splitlines()[-1] if out else ""


def _without(argv: list[str], flags: tuple[tuple[str, Any], ...]) -> list[str]:
    """``argv`` without the given flags and their values (``"many"``: every value up to the next flag)."""
    base = list(argv)
    for flag, takes in flags:
        while flag in base:
            i = base.index(flag)
            j = i + 1
            if takes == "many":
                while j < len(base) and not base[j].startswith("--"):
                    j += 1
            else:
                j += takes
            del base[i:j]
    return base


def run_seeds(args: argparse.Namespace, argv: list[str]) -> int:
    """``--seeds``: one ordinary run per seed into OUT/seed_S, as child processes (``--jobs`` at a time, the
    cores shared out between them) or as Ray tasks (``--ray``)."""
    from concurrent.futures import ThreadPoolExecutor

    base = _without(argv, (("--seeds", "many"), ("--jobs", 1), ("--ray", 1), ("--out", 1), ("--seed", 1)))
    cores = os.cpu_count() or 1
    jobs = args.jobs or min(len(args.seeds), cores)
    if jobs < 1:
        raise SystemExit(f"train.py: --jobs {args.jobs}: must be at least 1")
    commands = [child_command([*base, "--seed", str(s), "--out", str(args.out / f"seed_{s}"), "--no-progress"])
                for s in args.seeds]
    threads = threads_per_job(jobs)
    t0 = time.perf_counter()
    if args.ray is not None:
        results = _run_on_ray(commands, args.ray, threads)
    else:
        with ThreadPoolExecutor(max_workers=jobs) as ex:
            results = list(ex.map(lambda cmd: run_command(cmd, threads), commands))
    failed = 0
    for seed, (code, last) in zip(args.seeds, results):
        print(f"seed {seed}: {'ok' if code == 0 else f'failed ({code})'}: {last}")
        failed += code != 0
    print(f"{len(args.seeds)} seeds in {time.perf_counter() - t0:.0f} s ({jobs} at a time); runs in {args.out}/seed_*;"
          f" aggregate with: python -m agents.protocol.aggregate NAME='{args.out}/seed_*'")
    return 1 if failed else 0


def _run_on_ray(commands: list[list[str]], address: str, threads: str) -> list[tuple[int, str]]:
    from brake_env.studies.ray_backend import connect

    ray, started = connect(address, prefix="train.py: ",
                           runtime_env={"working_dir": str(Path.cwd()), "excludes": ["runs", "results", ".git"]})

    run = ray.remote(num_cpus=int(threads))(run_command)     # in the task's working dir, Ray's copy of the cwd
    try:
        return ray.get([run.remote(c, threads) for c in commands])
    finally:
        if started:
            ray.shutdown()


class StopOnSignal(BaseCallback):
    """SIGINT (Ctrl-C) and SIGTERM during ``learn`` end training at the next step instead of raising inside
    torch: ``signal`` names the one received (None: none), and the run then saves a checkpoint."""

    def __init__(self) -> None:
        super().__init__()
        self.signal: str | None = None

    @contextlib.contextmanager
    def watching(self):
        """Handle the two signals inside the block (the previous handlers restored after it)."""
        def handler(signum, frame):
            self.signal = signal.Signals(signum).name

        previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in previous.items():
                signal.signal(s, h)

    def _on_step(self) -> bool:
        return self.signal is None


def _config_error(args: argparse.Namespace, err: Exception) -> SystemExit:
    return SystemExit(f"train.py: {args.config} [{args.env}][{args.algo}]: {err}")


def _protocol_callback(args: argparse.Namespace, out: Path, protocol: dict[str, Any]):
    from ..protocol.suites import get_suite
    from ..protocol.validation import ProtocolCallback

    unknown = set(protocol) - {"eval_freq", "env", "suite", "validation", "test", "restore_rng"}
    if unknown:
        raise _config_error(args, f"protocol keys {sorted(unknown)} are unknown; allowed: eval_freq, env, suite, "
                                  "validation, test, restore_rng")
    try:
        suite = get_suite(str(protocol.get("suite", "validation@1")))     # a recipe naming none: the suite before versions
        if not suite.name.endswith("validation"):
            raise ValueError(f"protocol.suite = {suite.key!r}: checkpoints are chosen on a validation suite "
                             "(validation, wsp-validation)")
        import gymnasium as gym

        import brake_env  # noqa: F401  (registers the ids)

        if gym.spec(suite.env_id).entry_point != gym.spec(args.env).entry_point and protocol.get("env") is None:
            raise ValueError(f"protocol.suite = {suite.key!r} is a suite of {suite.env_id}, another task than "
                             f"{args.env}'s")
        return ProtocolCallback(out, int(protocol.get("eval_freq", 100_000)), suite=suite,
                                limit=protocol.get("validation"), env_id=protocol.get("env"),
                                restore_rng=protocol.get("restore_rng", False))
    except ValueError as err:
        raise _config_error(args, err) from None


def train(args: argparse.Namespace) -> int:
    """One run (one seed) into ``args.out``: what ``train.py`` does without ``--seeds``."""
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback

    from brake_env.atomic_io import OutputError, atomic_write_json, atomic_write_text, check_writable
    from brake_env.studies.runner import warm_numba_cache

    from ..rl.checkpoints import CheckpointEvery, checkpoint_paths, save_state
    from ..rl.loading import load_model
    from ..rl.recipe import (ConstantSchedule, ProgressBar, SaveBest, algo_class, make_training_env,
                             policy_kwargs_from, schedule_from)

    out: Path = args.out
    if args.timesteps <= 0:
        raise SystemExit(f"train.py: --timesteps {args.timesteps}: must be a positive number of env steps")
    resume, resume_line, saved = plan_resume(out, args) if args.resume else (None, "", None)
    if resume is not None and resume.steps >= args.timesteps:
        protocol = saved["hyperparameters"].get("protocol")
        if resume.label == "the final model" and protocol and not (out / "test.json").exists():
            return _test(out, protocol)               # a run stopped between its final save and its test score
        print(f"{out} is already trained to {resume.steps} steps (--timesteps {args.timesteps}): nothing to do; "
              f"pass a larger --timesteps to continue it")
        return 0
    if not args.resume and out.exists() and any(out.iterdir()):
        raise SystemExit(f"train.py: --out {out} exists and is not empty: choose another --out or pass --resume")
    try:
        check_writable(out, "--out")
    except OutputError as err:
        raise SystemExit(f"train.py: {err}") from None
    try:
        if resume is not None:
            cfg = dict(saved["hyperparameters"])                  # a resumed run keeps its config
            if args.set:
                raise SystemExit("train.py: --set with --resume: a resumed run keeps its config.yml; start a new run "
                                 "instead")
            if (out / "training.json").exists() and resume.label != "the final model":
                (out / "training.json").unlink()     # the summary of a state the run no longer continues from
        else:
            cfg = load_config(args.config, args.env, args.algo, args.set)
            atomic_write_text(out / "config.yml", yaml.safe_dump({"algo": args.algo, "env": args.env, "seed": args.seed,
                                                                   "timesteps": args.timesteps,
                                                                   "hyperparameters": cfg}))
        previous = (out / "command.txt").read_text() if (out / "command.txt").exists() else ""
        atomic_write_text(out / "command.txt", previous + portable_command(args) + "\n")
        atomic_write_text(out / "commit.txt", git_commit() + "\n")
    except OutputError as err:
        raise SystemExit(f"train.py: {err}") from None

    warm_numba_cache()          # workers then load the compiled kernels instead of compiling them
    cfg = dict(cfg)
    protocol = cfg.pop("protocol", None)
    eval_freq = int(cfg.pop("eval_freq", 25000))
    n_eval = int(cfg.pop("n_eval_episodes", 2))
    ckpt_freq = int(cfg.pop("checkpoint_freq", 25000))
    try:
        env = make_training_env(args.env, cfg, args.seed, training=True,
                                normalize_path=resume.normalization if resume else None)
        eval_env = make_training_env(args.env, cfg, args.seed + EVAL_ENV_SEED_OFFSET, training=False, n_envs=1,
                                     env_kwargs=cfg.get("eval_env_kwargs", {}))
    except (ValueError, TypeError) as err:
        raise _config_error(args, err) from None
    protocol_callback = _protocol_callback(args, out, protocol) if protocol else None
    if protocol_callback is not None and resume is not None:
        protocol_callback.resume_at(resume.steps)
    initial_action = cfg.pop("initial_action", None)
    for key in RECIPE_KEYS:
        cfg.pop(key, None)
    cfg["policy_kwargs"] = policy_kwargs_from(cfg.get("policy_kwargs", {}))
    try:
        for key in ("learning_rate", "clip_range"):
            if key in cfg:
                cfg[key] = schedule_from(key, cfg[key])
        algo_cls = algo_class(args.algo)
    except ValueError as err:
        raise _config_error(args, err) from None
    if resume:
        # every pickled entry of the zip rebuilt from the config (the schedules too): nothing in it is unpickled
        schedules = {key: cfg[key] for key in ("learning_rate", "clip_range") if key in cfg}
        lr = schedules.get("learning_rate", 3e-4)
        schedules["lr_schedule"] = lr if callable(lr) else ConstantSchedule(float(lr))
        model = load_model(args.algo, resume.model, cfg, args.env, env=env, schedules=schedules, device=args.device)
        done = resume.steps
        model.num_timesteps = done
        print(resume_line)
    else:
        try:
            model = algo_cls(env=env, seed=args.seed, tensorboard_log=str(out / "tb"), verbose=0, device=args.device,
                             **cfg)
        except TypeError as err:               # a key that is neither the recipe's nor the algorithm's
            raise _config_error(args, err) from None
        if initial_action is not None:
            set_initial_action(model, float(initial_action))
        done = 0
    n_envs = env.num_envs
    checkpoints = CheckpointEvery(max(ckpt_freq // n_envs, 1), out / "checkpoints")
    stop = StopOnSignal()
    callbacks = CallbackList([
        checkpoints,
        EvalCallback(eval_env, n_eval_episodes=n_eval, eval_freq=max(eval_freq // n_envs, 1),
                     log_path=str(out / "eval"), best_model_save_path=None, deterministic=True,
                     verbose=0, callback_on_new_best=SaveBest(out / "eval")),
        ProgressBar(args.timesteps, disable=args.no_progress),
        *([protocol_callback] if protocol_callback is not None else []),
        stop,
    ])
    t0 = time.perf_counter()
    remaining = max(args.timesteps - done, 0)
    # a resumed run logs into a TensorBoard run of its own, named by the step it starts from
    tb_name = args.algo if not resume else f"{args.algo}_from_{done}"
    try:
        with stop.watching():
            model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=not resume,
                        tb_log_name=tb_name)
        wall = time.perf_counter() - t0
        if stop.signal is not None:
            steps = int(model.num_timesteps)
            path = save_state(model, *checkpoint_paths(out / "checkpoints", steps))
            print(f"train.py: stopped by {stop.signal} at {steps} steps; saved {path.relative_to(out)}; continue "
                  f"with: {portable_command(argparse.Namespace(**{**vars(args), 'resume': True, 'set': []}))}", flush=True)
            env.close()
            eval_env.close()
            return 130
        save_state(model, out / "model.zip", out / "vecnormalize.json")
        trained = int(model.num_timesteps) - done
        summary = {"timesteps": int(model.num_timesteps), "trained_from": done, "wall_time_s": wall,
                   "steps_per_s": trained / max(wall, 1e-9), "finished": True}
        atomic_write_json(out / "training.json", summary)       # last: the run is finished once this exists
    except OutputError as err:
        raise SystemExit(f"train.py: {err}") from None
    print(f"trained {args.algo} on {args.env}: {model.num_timesteps} steps in {wall:.0f} s "
          f"({summary['steps_per_s']:.0f} steps/s); model in {out / 'model.zip'}")
    env.close()
    eval_env.close()
    if protocol and protocol.get("test"):
        return _test(out, protocol)
    return 0


def _test(out: Path, protocol: dict[str, Any]) -> int:
    """Score a finished run's protocol-chosen checkpoint on the first ``protocol.test`` cases of the test suite into
    ``test.json`` (a recipe's reported figure comes from ``python -m agents.benchmark`` on its fresh seeds)."""
    from brake_env.atomic_io import OutputError

    from ..protocol.validation import overall_mean_pct, test_run

    try:
        res = test_run(out, limit=protocol.get("test"))
    except OutputError as err:
        raise SystemExit(f"train.py: {err}") from None
    n = sum(len(eps) for eps in res["over_limit_pct"])
    print(f"test: {n} held-out episodes, mean distance over the adhesion limit "
          f"{overall_mean_pct(res['over_limit_pct']):+.2f} % (checkpoint {res['checkpoint']}); {out / 'test.json'}")
    return 0


def check_seeds(seeds: list[int]) -> None:
    """Training seeds lie in [0, TRAINING_SEED_LIMIT), so that no training stream starts where a benchmark suite's
    episode does (agents.protocol.suites)."""
    for s in seeds:
        if not 0 <= s < TRAINING_SEED_LIMIT:
            raise SystemExit(f"train.py: --seed {s}: must lie in [0, {TRAINING_SEED_LIMIT}) (seeds above are the "
                             "benchmark suites' own)")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    check_seeds(args.seeds or [args.seed])
    if args.seeds:
        if args.resume:
            raise SystemExit("train.py: --seeds with --resume: resume each OUT/seed_S run on its own")
        return run_seeds(args, argv)
    return train(args)


if __name__ == "__main__":
    sys.exit(main())
