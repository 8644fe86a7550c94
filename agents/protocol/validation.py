"""The field's protocol for claims about learned agents: choose the checkpoint on a validation set,
report on a held-out test set that neither training nor the choice saw (:mod:`agents.protocol.suites`).

The score is the distance over the adhesion
limit (%) of each episode, as in the evaluation table; an episode *fails* (None, scored +inf) when the
train did not stop or when a wheel slid (the env's definition: locked for 0.1 s above 3 m/s), because
the task is the shortest stop without sliding, and a sliding stop would otherwise rank by its distance
alone (it did: SAC's all-wheels-sliding stops at about +60 % once outranked its clean ones).
``test.json`` also lists which episodes slid.
``ProtocolCallback`` evaluates the model every ``eval_freq`` steps on the validation set, writes the
curve to ``eval/validation.json`` and keeps the best checkpoint (with ``restore_rng``, the global random
states of torch, numpy and ``random`` are put back after each validation: loading the checkpoint with SB3's
``load`` re-seeds them with the run's seed, which without it restarts the training's exploration noise and
minibatch order from the seed's stream after every validation; recipes before version 0.7 ran that way);
:func:`test_run` scores that checkpoint on the test set into ``test.json`` (what ``python -m agents.protocol.aggregate``
reads).
"""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from brake_env.atomic_io import atomic_write_json

from .aggregate import json_safe, mean_pct
from .suites import ENV_ID, Suite, get_suite

__all__ = ["evaluate_cases", "overall_mean_pct", "ProtocolCallback", "test_run"]

def evaluate_cases(agent, cases, env_id: str | None = None) -> dict[str, Any]:
    """Run ``agent`` on each case of ``cases`` (a :class:`~agents.protocol.suites.Suite`, or a list of its
    :class:`~agents.protocol.suites.Case`), every case in one batch (:func:`agents.protocol.evaluation.run_episodes`:
    the scores of one episode at a time, bit for bit); per group, in case order, the distances over the
    adhesion limit (%, None for a failed episode), the adhesion utilisations eta (0 for a failed one) and
    which episodes slid. An episode ends at its first slide (``stop_on_slide``): its figures are those of the
    full episode, which a slide has already failed."""
    from .evaluation import env_config_for, run_episodes
    from .scores import failed, slid

    if isinstance(cases, Suite):
        env_id, cases = env_id or cases.env_id, list(cases.cases)
    env_id = env_id or ENV_ID
    episodes = [(agent, env_config_for(env_id, case.env), case.seed) for case in cases]
    results = run_episodes(episodes, record_every=10**9, measure=False, stop_on_slide=True)
    out: dict[str, dict[str, list]] = {"over_limit_pct": {}, "eta": {}, "slid": {}}
    for case, r in zip(cases, results):
        out["over_limit_pct"].setdefault(case.group, []).append(None if failed(r) else r.over_limit_pct)
        out["eta"].setdefault(case.group, []).append(r.eta)         # computed once, by the meter
        out["slid"].setdefault(case.group, []).append(slid(r))
    return {"scenarios": list(out["eta"]), **{k: list(v.values()) for k, v in out.items()}}


def overall_mean_pct(per_scenario: list[list]) -> float:
    """Mean over every episode of every scenario, a failed one counting as +inf."""
    return mean_pct([v for eps in per_scenario for v in eps])


class ProtocolCallback(BaseCallback):
    """Every ``eval_freq`` env steps: save the model and its normalisation as a checkpoint in
    ``RUN/eval/``, score it on the validation set, append to ``eval/validation.json``; keep the best."""

    def __init__(self, out: Path, eval_freq: int, suite: Suite | None = None, limit: int | None = None,
                 env_id: str | None = None, restore_rng: bool = False) -> None:
        super().__init__()
        if not isinstance(restore_rng, bool):
            raise ValueError(f"protocol.restore_rng = {restore_rng!r}: must be true or false")
        self.restore_rng = restore_rng
        self.folder = Path(out) / "eval"
        self.eval_freq = int(eval_freq)
        suite = suite if suite is not None else get_suite("validation")
        self.suite = suite.key
        self.cases = list(suite.cases)[:limit]
        self.env_id = env_id or suite.env_id
        self._last = 0
        self.curve: dict[str, Any] = {"suite": self.suite, "timesteps": [], "scenarios": None, "over_limit_pct": [],
                                      "eta": [], "best": None}
        saved = self.folder / "validation.json"
        if saved.exists():                       # a resumed run (train.py refuses a fresh run in a used folder)
            try:
                self.curve = json.loads(saved.read_text())
                self.curve["timesteps"], self.curve["over_limit_pct"]
            except (OSError, ValueError, KeyError, TypeError):
                raise ValueError(f"{saved}: not a validation curve (corrupt or truncated)") from None
            if self.curve["timesteps"]:
                self._last = int(self.curve["timesteps"][-1])

    def resume_at(self, steps: int) -> None:
        """A run resumed from ``steps``: validations after it belong to a state that no longer counts (their
        checkpoints may be gone), so the curve and the best restart from there."""
        c = self.curve
        keep = [k for k, t in enumerate(c["timesteps"]) if t <= steps]
        c["timesteps"] = [c["timesteps"][k] for k in keep]
        c["over_limit_pct"] = [c["over_limit_pct"][k] for k in keep]
        if "eta" in c:
            c["eta"] = [c["eta"][k] for k in keep if k < len(c["eta"])]
        if c.get("best") is not None and c["best"]["timesteps"] > steps:
            rows = [(overall_mean_pct([[v] for v in c["over_limit_pct"][k]]), c["timesteps"][k])
                    for k in range(len(keep))]
            rows = [r for r in rows if (self.folder / f"model_{r[1]}_steps.zip").exists()]
            if rows:
                score, t = min(rows)
                c["best"] = {"timesteps": t, "mean_over_limit_pct": json_safe(score), "model": f"model_{t}_steps.zip",
                             "env": self.env_id}
            else:
                c["best"] = None
        self._last = c["timesteps"][-1] if c["timesteps"] else 0

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.eval_freq:
            self._last = self.num_timesteps
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if not self.curve["timesteps"] or self.curve["timesteps"][-1] != self.num_timesteps:
            self.evaluate()

    def evaluate(self) -> None:
        from ..rl.loading import load

        from ..rl.checkpoints import checkpoint_paths, save_state

        steps = int(self.num_timesteps)
        path, norm_path = checkpoint_paths(self.folder, steps)
        save_state(self.model, path, norm_path)
        saved = _rng_states() if self.restore_rng else None
        res = evaluate_cases(load(path), self.cases, self.env_id)        # load() re-seeds the global RNGs
        if saved is not None:
            _set_rng_states(saved)
        c = self.curve
        c["timesteps"].append(steps)
        c["scenarios"] = res["scenarios"]
        c["over_limit_pct"].append([mean_pct(eps) for eps in res["over_limit_pct"]])
        c.setdefault("eta", []).append([float(np.mean(eps)) for eps in res["eta"]])
        score = overall_mean_pct(res["over_limit_pct"])
        best = c["best"]
        best_score = np.inf if best is None or best["mean_over_limit_pct"] is None else best["mean_over_limit_pct"]
        superseded = set(c["timesteps"][-2:-1]) | ({best["timesteps"]} if best is not None else set())
        if best is None or score < best_score:
            c["best"] = {"timesteps": steps, "mean_over_limit_pct": score, "model": path.name, "env": self.env_id}
        for old in superseded - {c["best"]["timesteps"], steps}:    # only the best and the latest are kept
            self._remove(old)
        atomic_write_json(self.folder / "validation.json", json_safe(c))

    def _remove(self, steps: int) -> None:
        for name in (f"model_{steps}_steps.zip", f"model_vecnormalize_{steps}_steps.json",
                     f"model_vecnormalize_{steps}_steps.pkl"):
            (self.folder / name).unlink(missing_ok=True)


def _rng_states() -> tuple:
    import torch

    return random.getstate(), np.random.get_state(), torch.get_rng_state()


def _set_rng_states(states: tuple) -> None:
    import torch

    random.setstate(states[0])
    np.random.set_state(states[1])
    torch.set_rng_state(states[2])


def test_run(out: Path, suite: str = "test", limit: int | None = None) -> dict[str, Any]:
    """Score the validation-chosen checkpoint of a run (``eval/model_N_steps.zip``, loadable with
    :func:`agents.rl.loading.load`) on the first ``limit`` cases of ``suite``; writes ``RUN/test.json``."""
    from ..rl.loading import load

    out = Path(out)
    val = json.loads((out / "eval" / "validation.json").read_text())
    best = val["best"]
    model = out / "eval" / best["model"]
    chosen = get_suite(suite)
    res = evaluate_cases(load(model), list(chosen.cases)[:limit], best.get("env", chosen.env_id))
    res.update({"suite": chosen.key, "checkpoint": f"eval/{best['model']}", "timesteps": best["timesteps"]})
    atomic_write_json(out / "test.json", res)
    return res


def build_parser():
    import argparse

    p = argparse.ArgumentParser(prog="python -m agents.protocol.validation", description=main.__doc__)
    p.add_argument("agent", help="an agent name of evaluate.py or a run folder")
    p.add_argument("--out", type=Path, required=True)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.protocol.validation AGENT --out DIR``: score any agent of evaluate.py (a baseline, or a
    run folder) on the test set into ``DIR/test.json``, so that ``agents.protocol.aggregate`` can set it beside
    the learned runs (a deterministic baseline is one run)."""
    import sys

    args = build_parser().parse_args(argv)
    from brake_env.atomic_io import OutputError, check_writable

    from ..registry import make_agent

    try:
        check_writable(args.out)
    except OutputError as err:
        raise SystemExit(f"python -m agents.protocol.validation: --out: {err}") from None
    try:
        agent = make_agent(args.agent)
    except (ValueError, FileNotFoundError) as err:
        raise SystemExit(f"python -m agents.protocol.validation: {args.agent}: {err}") from None
    res = evaluate_cases(agent, get_suite("test"))
    res.update({"agent": args.agent, "suite": get_suite("test").key})
    atomic_write_json(args.out / "test.json", res)
    n = sum(len(eps) for eps in res["over_limit_pct"])
    print(f"{args.agent}: {n} test episodes, mean distance over the adhesion limit "
          f"{overall_mean_pct(res['over_limit_pct']):+.2f} %; {args.out / 'test.json'}", file=sys.stdout)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
