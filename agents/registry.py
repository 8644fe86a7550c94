"""Agents by name, as ``evaluate.py`` takes them: the baselines, the shipped learned agents, or a run's model.

The shipped learned agents are named in one file, ``agents/policies/manifest.yml``: for each name the recipe,
its seeds (run folders under ``agents/policies/``) and the one seed the name loads, with that seed's
protocol-chosen checkpoint. Nothing is found by scanning folders at load time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from .base import Agent
from .baselines.controllers import ConstantTorque, CreepOracle, OptimalConstantTorque, SlipPI, WheelSlideProtection

__all__ = ["POLICIES", "MANIFEST", "WSP_BASELINE_NAMES", "WSP_TUNED", "ShippedAgent", "shipped_agents", "make_agent", "check_agent_name", "NAMES",
           "FIXED_NAMES", "BASELINE_NAMES", "describe_agent"]

POLICIES = Path(__file__).resolve().parent / "policies"
MANIFEST = POLICIES / "manifest.yml"

BASELINE_NAMES = ("optimal-constant", "optimal-constant-dry", "wsp", "slip-pi", "creep-oracle")
# the baselines of HSBrakeWSP-v0 (valve commands, the train's own sensing)
WSP_BASELINE_NAMES = ("wsp-classic", "wsp-tuned", "slip-pi-valves")
WSP_TUNED = POLICIES / "baselines" / "wsp-tuned" / "params.yml"


@dataclass(frozen=True, kw_only=True)
class ShippedAgent:
    """One entry of the manifest: ``name`` loads ``checkpoint`` of the seed folder ``shipped`` (both relative to
    ``agents/policies``); ``seeds`` are every seed folder of the recipe (the shipped one among them), whose
    ``test.json`` the aggregate reads; ``recipe`` names the recipe and its version."""

    name: str
    recipe: str
    seeds: tuple[str, ...]
    shipped: str
    checkpoint: str

    @property
    def model_path(self) -> Path:
        return POLICIES / self.shipped / self.checkpoint

    @property
    def seed_folders(self) -> tuple[Path, ...]:
        return tuple(POLICIES / s for s in self.seeds)


def shipped_agents(manifest: Path = MANIFEST) -> dict[str, ShippedAgent]:
    """The manifest's entries by name; a ValueError naming the file and the entry for a malformed one."""
    try:
        table = yaml.safe_load(Path(manifest).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"{manifest}: not a readable manifest ({err})") from None
    if not isinstance(table, dict):
        raise ValueError(f"{manifest}: must map agent names to entries")
    out = {}
    for name, entry in table.items():
        fields = {"recipe", "seeds", "shipped", "checkpoint"}
        if not isinstance(entry, dict) or set(entry) != fields:
            raise ValueError(f"{manifest}: entry {name!r} must have exactly the keys {sorted(fields)}")
        seeds = tuple(str(s) for s in entry["seeds"])
        if entry["shipped"] not in seeds:
            raise ValueError(f"{manifest}: entry {name!r}: shipped = {entry['shipped']!r} is not one of its seeds")
        out[str(name)] = ShippedAgent(name=str(name), recipe=str(entry["recipe"]), seeds=seeds,
                                      shipped=str(entry["shipped"]), checkpoint=str(entry["checkpoint"]))
    return out


# the shipped learned agents; wsp-learned (PPO) and wsp-sac drive HSBrakeWSP-v0's valves (creep targets over
# slip-pi-valves' loop)
LEARNED_NAMES = ("ppo", "sac", "learned", "wsp-learned", "wsp-sac")
NAMES = ("constant:TORQUE_NM", *BASELINE_NAMES, *WSP_BASELINE_NAMES, "ppo, sac (learned from the reward alone, on the torques)",
         "learned (creep targets over the PI loop)", "wsp-learned (HSBrakeWSP-v0: creep targets over slip-pi-valves' loop)",
         "wsp-sac (HSBrakeWSP-v0: SAC's creep targets over that loop, every 100 ms)",
         "PATH (a run folder or model .zip)")
FIXED_NAMES = (*BASELINE_NAMES, *WSP_BASELINE_NAMES, *LEARNED_NAMES)   # the named agents: baselines, shipped learned


def _is_path(name: str) -> bool:
    return Path(name).exists() or "/" in name or name.endswith(".zip")


def check_agent_name(name: str, trust: bool = False) -> None:
    """Raise ValueError / FileNotFoundError for a name :func:`make_agent` would refuse, without
    building the agent (no model is loaded, so no torch state exists before worker processes fork): a run's
    config, model archive and normalisation are read and checked (a corrupt one is a one-line error naming it)."""
    if name in FIXED_NAMES:
        return
    if name.startswith("constant:"):
        make_agent(name)              # cheap: it only parses the torque
        return
    if _is_path(name):
        from .rl.checkpoints import read_model_settings
        from .rl.loading import read_run_config, resolve_model
        from .rl.normalization import load_normalization

        model, run, norm = resolve_model(Path(name))
        if (run / "config.yml").exists():
            read_run_config(run / "config.yml")
        read_model_settings(model)
        if norm is not None:
            load_normalization(norm, trust=trust)
        return
    raise ValueError(f"agent {name!r} unknown: use one of {', '.join(NAMES)}")


def make_agent(name: str, trust: bool = False) -> Agent:
    """constant:10000, optimal-constant, optimal-constant-dry, wsp, slip-pi, creep-oracle, the WSP baselines, ppo,
    sac, learned, wsp-learned, wsp-sac, or a run folder (its protocol-chosen checkpoint) or a saved model's path; ``trust``:
    also load a run that holds pickles (they run code)."""
    if name.startswith("constant:"):
        try:
            torque = float(name.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"agent {name!r}: constant:TORQUE_NM needs a number of N m") from None
        return ConstantTorque(torque)
    baselines = {"optimal-constant": OptimalConstantTorque, "optimal-constant-dry": lambda: OptimalConstantTorque(rail="dry"),
                 "wsp": WheelSlideProtection, "slip-pi": SlipPI, "creep-oracle": CreepOracle}
    if name in baselines:
        return baselines[name]()
    if name in WSP_BASELINE_NAMES:
        from .baselines.wsp_valves import ClassicWSP, SlipPIValves, load_classic_params

        if name == "slip-pi-valves":
            return SlipPIValves()
        if name == "wsp-tuned":
            return ClassicWSP(load_classic_params(WSP_TUNED), name="wsp-tuned")
        return ClassicWSP()
    if name in LEARNED_NAMES:
        from .rl.loading import load

        agent = load(shipped_agents()[name].model_path)
        agent.name = name
        return agent
    if _is_path(name):
        from .rl.loading import load

        return load(Path(name), trust=trust)     # a missing path raises FileNotFoundError naming it
    raise ValueError(f"agent {name!r} unknown: use one of {', '.join(NAMES)}")


def describe_agent(name: str) -> str:
    """One line saying what ``name`` means: a baseline, a shipped agent (its seed and checkpoint), or a run
    folder's protocol-chosen checkpoint (or its final model, for a run without one)."""
    if name.startswith("constant:"):
        return f"{name}: a constant torque on every wheel"
    if name in BASELINE_NAMES:
        return f"{name}: a rule-based baseline"
    if name in WSP_BASELINE_NAMES:
        what = {"wsp-classic": "the classic valve WSP, hand-set", "slip-pi-valves": "slip-pi through the valves",
                "wsp-tuned": f"the classic valve WSP, its parameters from the search ({WSP_TUNED.relative_to(POLICIES.parent.parent)})"}
        return f"{name}: a rule-based baseline of HSBrakeWSP-v0 ({what[name]}, on the estimated speed)"
    if name in LEARNED_NAMES:
        entry = shipped_agents()[name]
        return f"{name}: {entry.recipe}, {entry.shipped}/{entry.checkpoint} (the protocol-chosen checkpoint)"
    if _is_path(name):
        from .rl.loading import chosen_checkpoint, resolve_model

        path = Path(name)
        model, _, _ = resolve_model(path)
        if path.is_dir():
            chosen = chosen_checkpoint(path)
            if chosen is not None:
                return f"{name}: a run folder, its protocol-chosen checkpoint {model.relative_to(path)}"
            return f"{name}: a run folder without a validation curve, its final model {model.relative_to(path)}"
        return f"{name}: the saved model {model}"
    raise ValueError(f"agent {name!r} unknown: use one of {', '.join(NAMES)}")
