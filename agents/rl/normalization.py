"""Observation and reward normalisation statistics as data: JSON written atomically, read without running code.

SB3's ``VecNormalize.save`` pickles the wrapper, and loading a pickle runs whatever code it names. A run here keeps
the statistics in JSON instead (``vecnormalize.json`` beside ``model.zip``, ``model_vecnormalize_N_steps.json``
beside a checkpoint): the running means, variances and counts of the observations and of the discounted return,
the per-env discounted returns (so a resumed run continues exactly), and the settings (clip values, gamma,
epsilon, which parts are normalised). :func:`load_normalization` refuses a pickle unless ``trust=True``, and then
warns and refuses any object that is not a ``VecNormalize``. ``python -m agents.rl.normalization RUN... --trust``
converts the pickles of run folders made before this format.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from brake_env.atomic_io import atomic_write_json

__all__ = ["FORMAT", "NormalizationStats", "UnsafeFileError", "CorruptFileError", "stats_of", "save_normalization",
           "load_normalization", "apply_normalization", "normalization_beside", "convert_pickles", "main"]

FORMAT = "hsbrake-normalization/1"


class UnsafeFileError(ValueError):
    """A file that runs code when loaded (a pickle) was given without ``trust``."""


class CorruptFileError(ValueError):
    """A file that is truncated, malformed, or holds the wrong kind of object; the message names it."""


@dataclass(frozen=True)
class NormalizationStats:
    """What ``VecNormalize`` keeps: settings, running statistics and the per-env discounted returns."""

    norm_obs: bool
    norm_reward: bool
    clip_obs: float
    clip_reward: float
    gamma: float
    epsilon: float
    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: float
    ret_var: float
    ret_count: float
    returns: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "norm_obs": self.norm_obs, "norm_reward": self.norm_reward,
                "clip_obs": self.clip_obs, "clip_reward": self.clip_reward, "gamma": self.gamma,
                "epsilon": self.epsilon,
                "obs_rms": {"mean": self.obs_mean.tolist(), "var": self.obs_var.tolist(), "count": self.obs_count},
                "ret_rms": {"mean": self.ret_mean, "var": self.ret_var, "count": self.ret_count},
                "returns": self.returns.tolist()}

    @classmethod
    def from_json(cls, data: Any, path: Path) -> "NormalizationStats":
        def bad(what: str) -> CorruptFileError:
            return CorruptFileError(f"{path}: not a normalisation file ({what})")

        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise bad(f"format must be {FORMAT!r}")
        try:
            obs, ret = data["obs_rms"], data["ret_rms"]
            out = cls(norm_obs=data["norm_obs"], norm_reward=data["norm_reward"], clip_obs=float(data["clip_obs"]),
                      clip_reward=float(data["clip_reward"]), gamma=float(data["gamma"]),
                      epsilon=float(data["epsilon"]), obs_mean=np.asarray(obs["mean"], dtype=np.float64),
                      obs_var=np.asarray(obs["var"], dtype=np.float64), obs_count=float(obs["count"]),
                      ret_mean=float(ret["mean"]), ret_var=float(ret["var"]), ret_count=float(ret["count"]),
                      returns=np.asarray(data["returns"], dtype=np.float64))
        except (KeyError, TypeError, ValueError) as err:
            raise bad(f"missing or malformed entry: {err}") from None
        if not (isinstance(out.norm_obs, bool) and isinstance(out.norm_reward, bool)):
            raise bad("norm_obs and norm_reward must be true or false")
        if out.obs_mean.ndim != 1 or out.obs_mean.shape != out.obs_var.shape or out.returns.ndim != 1:
            raise bad("obs_rms mean and var must be vectors of one length, returns a vector")
        numbers = [out.clip_obs, out.clip_reward, out.gamma, out.epsilon, out.obs_count, out.ret_mean, out.ret_var,
                   out.ret_count]
        if not (all(math.isfinite(x) for x in numbers) and np.all(np.isfinite(out.obs_mean))
                and np.all(np.isfinite(out.obs_var)) and np.all(out.obs_var >= 0) and out.ret_var >= 0):
            raise bad("non-finite or negative statistics")
        return out


def stats_of(vn) -> NormalizationStats:
    """The statistics of a ``VecNormalize`` (read from its own attributes: an unpickled one has no env below it,
    and SB3's attribute forwarding would look there)."""
    d = vars(vn)
    obs, ret = d["obs_rms"], d["ret_rms"]
    return NormalizationStats(
        norm_obs=bool(d["norm_obs"]), norm_reward=bool(d["norm_reward"]), clip_obs=float(d["clip_obs"]),
        clip_reward=float(d["clip_reward"]), gamma=float(d["gamma"]), epsilon=float(d["epsilon"]),
        obs_mean=np.asarray(obs.mean, dtype=np.float64).ravel(), obs_var=np.asarray(obs.var, dtype=np.float64).ravel(),
        obs_count=float(obs.count), ret_mean=float(np.asarray(ret.mean)), ret_var=float(np.asarray(ret.var)),
        ret_count=float(ret.count), returns=np.asarray(d.get("returns", np.zeros(0)), dtype=np.float64).ravel())


def save_normalization(vn, path: str | Path) -> Path:
    """Write ``vn``'s statistics to ``path`` (JSON, atomically)."""
    return atomic_write_json(path, stats_of(vn).to_json(), indent=None)


def load_normalization(path: str | Path, trust: bool = False) -> NormalizationStats:
    """The statistics saved at ``path``: JSON; a pickle (``.pkl``, SB3's format) only with ``trust=True``, with a
    warning, and only if it holds a ``VecNormalize``. A truncated or malformed file is a :class:`CorruptFileError`
    naming it."""
    path = Path(path)
    if path.suffix == ".pkl":
        if not trust:
            raise UnsafeFileError(f"{path}: a pickled normalisation runs code when loaded; convert the run with "
                                  f"'python -m agents.rl.normalization RUN --trust' if you trust it, or pass trust")
        import pickle

        from stable_baselines3.common.vec_env import VecNormalize

        warnings.warn(f"{path}: unpickling a trusted normalisation file (it could run code)", stacklevel=2)
        try:
            with path.open("rb") as fh:
                obj = pickle.load(fh)
        except Exception as err:         # a pickle fails in as many ways as code can
            raise CorruptFileError(f"{path}: not a readable pickle ({type(err).__name__}: {err})") from None
        if not isinstance(obj, VecNormalize):
            raise CorruptFileError(f"{path}: holds a {type(obj).__name__}, not a VecNormalize")
        return stats_of(obj)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise CorruptFileError(f"{path}: not a normalisation file (truncated or malformed: {err})") from None
    return NormalizationStats.from_json(data, path)


def apply_normalization(stats: NormalizationStats, venv, training: bool):
    """A ``VecNormalize`` around ``venv`` with ``stats``; its per-env returns are kept where the env count
    matches (a resumed run), else restarted at 0."""
    from stable_baselines3.common.vec_env import VecNormalize

    shape = venv.observation_space.shape
    if stats.obs_mean.shape != (int(np.prod(shape)),):
        raise ValueError(f"normalisation statistics of {stats.obs_mean.shape[0]} inputs do not fit the policy's "
                         f"{shape} inputs")
    vn = VecNormalize(venv, training=training, norm_obs=stats.norm_obs, norm_reward=stats.norm_reward,
                      clip_obs=stats.clip_obs, clip_reward=stats.clip_reward, gamma=stats.gamma,
                      epsilon=stats.epsilon)
    vn.obs_rms.mean = stats.obs_mean.reshape(shape).copy()
    vn.obs_rms.var = stats.obs_var.reshape(shape).copy()
    vn.obs_rms.count = stats.obs_count
    vn.ret_rms.mean = np.float64(stats.ret_mean)
    vn.ret_rms.var = np.float64(stats.ret_var)
    vn.ret_rms.count = stats.ret_count
    if stats.returns.shape == (venv.num_envs,):
        vn.returns = stats.returns.copy()
    return vn


def normalization_beside(model: Path) -> Path | None:
    """The normalisation saved with a model file: JSON, else a legacy pickle, else None."""
    stem = model.stem
    if stem.startswith("model_") and stem.endswith("_steps"):              # a checkpoint
        base = model.parent / f"model_vecnormalize_{stem[len('model_'):]}"
    elif stem == "best_model":
        base = model.parent / "best_vecnormalize"
    else:
        base = model.parent / "vecnormalize"
    for suffix in (".json", ".pkl"):
        if base.with_suffix(suffix).exists():
            return base.with_suffix(suffix)
    return None


def convert_pickles(folder: Path) -> list[Path]:
    """Write a JSON file beside every ``*vecnormalize*.pkl`` under ``folder`` (trusted), then remove the pickle;
    the JSON files written."""
    written = []
    for pkl in sorted(Path(folder).rglob("*vecnormalize*.pkl")):
        stats = load_normalization(pkl, trust=True)
        out = pkl.with_suffix(".json")
        atomic_write_json(out, stats.to_json(), indent=None)
        pkl.unlink()
        written.append(out)
    return written


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.rl.normalization RUN [RUN ...] --trust``: convert the pickled normalisation files of
    run folders (made before the JSON format) to JSON."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m agents.rl.normalization", description=main.__doc__)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--trust", action="store_true", help="the pickles are yours or trusted: unpickle them")
    args = p.parse_args(argv)
    if not args.trust:
        raise SystemExit("python -m agents.rl.normalization: unpickling runs code; pass --trust for run folders "
                         "you made or trust")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for run in args.runs:
            for out in convert_pickles(run):
                print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
