"""A run's saved states, written so that a kill at any moment loses at most the state being written.

A state is a model zip and, when the run normalises, its normalisation JSON beside it (:mod:`agents.rl.normalization`).
Both are written atomically (a temporary file, then a rename), the normalisation first: a model whose name exists
is complete, and a state counts only when its normalisation loads too. :func:`complete_states` lists a run's
states newest first, checking each (a truncated zip fails its checksum), which is what ``--resume`` continues from.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from stable_baselines3.common.callbacks import BaseCallback

from brake_env.atomic_io import atomic_output

from .normalization import CorruptFileError, load_normalization, normalization_beside, save_normalization

__all__ = ["SavedState", "read_model_settings", "save_state", "checkpoint_paths", "complete_states", "CheckpointEvery", "describe_state",
           "slim_model"]


@dataclass(frozen=True)
class SavedState:
    """A complete saved state of a run: the model, its normalisation (None when the run does not normalise) and
    the env steps done; ``label`` says which it is (``final model``, ``checkpoint at N steps``)."""

    model: Path
    normalization: Path | None
    steps: int
    label: str


def checkpoint_paths(folder: Path, steps: int) -> tuple[Path, Path]:
    """(model, normalisation) paths of the checkpoint at ``steps`` in ``folder``."""
    return folder / f"model_{steps}_steps.zip", folder / f"model_vecnormalize_{steps}_steps.json"


def save_state(model, model_path: Path, norm_path: Path | None) -> Path:
    """Save ``model`` (and its VecNormalize statistics to ``norm_path``, if it has any) atomically, normalisation
    first; the model's path."""
    norm = model.get_vec_normalize_env()
    if norm is not None and norm_path is not None:
        save_normalization(norm, norm_path)
    with atomic_output(model_path, suffix=".zip") as tmp:
        model.save(tmp)
    return Path(model_path)


def read_model_settings(path: Path) -> dict[str, Any]:
    """The settings JSON of an SB3 model zip, checking the archive whole (a truncated zip fails here)."""
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            if bad is not None:
                raise CorruptFileError(f"{path}: corrupt model file (member {bad} fails its checksum)")
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, EOFError, OSError) as err:
        if isinstance(err, FileNotFoundError):
            raise
        raise CorruptFileError(f"{path}: corrupt or truncated model file ({type(err).__name__})") from None
    if not isinstance(data, dict):
        raise CorruptFileError(f"{path}: corrupt model file (its settings are not a mapping)")
    return data


def _steps_of(model: Path) -> int | None:
    parts = model.stem.split("_")
    return int(parts[1]) if len(parts) == 3 and parts[0] == "model" and parts[2] == "steps" and parts[1].isdigit() else None


def _loadable(model: Path, needs_norm: bool) -> tuple[bool, Path | None, str]:
    """(complete, its normalisation file, why not) for a saved model."""
    try:
        read_model_settings(model)
    except (CorruptFileError, OSError) as err:
        return False, None, str(err)
    norm = normalization_beside(model)
    if norm is None:
        return (not needs_norm), None, "no normalisation saved beside it"
    if norm.suffix != ".json":
        return False, norm, f"its normalisation {norm.name} is a pickle (convert it: python -m agents.rl.normalization)"
    try:
        load_normalization(norm)
    except (CorruptFileError, OSError) as err:
        return False, norm, str(err)
    return True, norm, ""


def complete_states(run: Path, needs_norm: bool) -> tuple[list[SavedState], list[str]]:
    """A run's complete states, newest (most env steps) first: the final model when ``training.json`` says the run
    finished, and every checkpoint (``checkpoints/`` and the protocol's ``eval/``); and one line for each saved
    model that was skipped, saying why."""
    run = Path(run)
    states: list[SavedState] = []
    skipped: list[str] = []
    final = run / "model.zip"
    summary = run / "training.json"
    if final.exists():
        try:
            done = json.loads(summary.read_text())
            finished = bool(done.get("finished")) and isinstance(done.get("timesteps"), int)
        except (OSError, ValueError, AttributeError):
            finished = False
        if not finished:
            skipped.append(f"{final.name}: training.json does not record a finished run")
        else:
            ok, norm, why = _loadable(final, needs_norm)
            if ok:
                states.append(SavedState(final, norm, int(done["timesteps"]), "the final model"))
            else:
                skipped.append(f"{final.name}: {why}")
    ckpts = []
    for folder in ("checkpoints", "eval"):
        for model in (run / folder).glob("model_*_steps.zip"):
            steps = _steps_of(model)
            if steps is not None:
                ckpts.append((steps, folder, model))
    for steps, folder, model in sorted(ckpts, key=lambda c: (-c[0], c[1])):
        ok, norm, why = _loadable(model, needs_norm)
        if ok:
            states.append(SavedState(model, norm, steps, f"the checkpoint {folder}/{model.name}"))
        else:
            skipped.append(f"{folder}/{model.name}: {why}")
    # newest first; at equal steps the final model (a finished run continued to more steps and killed leaves its
    # old final model beside newer checkpoints)
    states.sort(key=lambda st: (-st.steps, st.label != "the final model"))
    return states, skipped


class CheckpointEvery(BaseCallback):
    """Every ``save_freq`` calls (env steps / n_envs), a checkpoint in ``folder`` through :func:`save_state`:
    SB3's ``CheckpointCallback`` with atomic writes and the normalisation in JSON."""

    def __init__(self, save_freq: int, folder: Path) -> None:
        super().__init__()
        self.save_freq = max(int(save_freq), 1)
        self.folder = Path(folder)

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            self.save(int(self.num_timesteps))
        return True

    def save(self, steps: int) -> Path:
        model, norm = checkpoint_paths(self.folder, steps)
        return save_state(self.model, model, norm)


def describe_state(state: SavedState, skipped: list[str]) -> str:
    """One line: what a resume continues from, and what it skipped."""
    line = f"resuming from {state.label} at {state.steps} steps"
    if skipped:
        line += f" (skipped: {'; '.join(skipped[:3])}{' ...' if len(skipped) > 3 else ''})"
    return line


def slim_model(source: Path, target: Path) -> Path:
    """A copy of the SB3 model zip ``source`` at ``target`` without its optimizers' moment estimates: every
    ``*optimizer.pth`` member keeps its parameter groups (learning rate, betas) with an empty state, which acting
    never reads; the policy's weights and every other member are copied byte for byte. A shipped checkpoint is
    then a third of its size (Adam keeps two moments per weight). Resuming training from it restarts Adam's
    moments, as a fresh optimizer would."""
    import io

    import torch

    with zipfile.ZipFile(source) as zin, atomic_output(target, suffix=".zip") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                raw = zin.read(info.filename)
                if info.filename.endswith("optimizer.pth"):
                    state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
                    state = {**state, "state": {}}
                    buf = io.BytesIO()
                    torch.save(state, buf)
                    raw = buf.getvalue()
                zout.writestr(info, raw)
    return Path(target)
