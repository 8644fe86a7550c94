"""Agents by name, as evaluate.py takes them."""

from __future__ import annotations

from pathlib import Path

from .base import Agent
from .rule_based import ConstantTorque, CreepOracle, OptimalConstantTorque, SlipPI, WheelSlideProtection

POLICIES = Path(__file__).resolve().parent / "policies"
IMITATION_POLICY = POLICIES / "ppo-imitation"     # the behaviour clone of slip-pi (a documented option, docs/agents.md)
LEARNED_RUNS = POLICIES / "learned"
# shipped agents trained with several seeds through the protocol: name -> folder of seed_* runs
SHIPPED_RUNS = {"learned": LEARNED_RUNS, "ppo": POLICIES / "ppo", "sac": POLICIES / "sac"}


def best_checkpoint(runs: Path) -> Path:
    """Of the committed seeds in ``runs`` (seed_*/), the checkpoint with the best validation score (the
    protocol's choice; the test set plays no part in it). A checkpoint that failed a validation
    episode (no stop) scores as infinitely long."""
    import json

    best = None
    for val in sorted(Path(runs).glob("seed_*/eval/validation.json")):
        b = json.loads(val.read_text())["best"]
        score = b["mean_over_limit_pct"] if b["mean_over_limit_pct"] is not None else float("inf")
        if best is None or score < best[0]:
            best = (score, val.parent / b["model"])
    if best is None:
        raise FileNotFoundError(f"no trained seeds (seed_*/eval/validation.json) in {runs}")
    return best[1]


def learned_checkpoint() -> Path:
    """The shipped ``learned`` agent (:func:`best_checkpoint` of agents/policies/learned)."""
    return best_checkpoint(LEARNED_RUNS)
NAMES = ("constant:TORQUE_NM", "optimal-constant", "optimal-constant-dry", "wsp", "slip-pi", "creep-oracle",
         "ppo, sac (learned from the reward alone, on the torques)", "learned (creep targets over the PI loop)",
         "ppo-imitation (the behaviour clone of slip-pi)",
         "PATH (a run folder or model .zip)")


FIXED_NAMES = ("optimal-constant", "optimal-constant-dry", "wsp", "slip-pi", "creep-oracle", "ppo", "sac", "learned",
               "ppo-imitation")     # the named agents: the baselines and the shipped learned ones


def check_agent_name(name: str) -> None:
    """Raise ValueError / FileNotFoundError for a name :func:`make_agent` would refuse, without
    building the agent (no model is loaded, so no torch state exists before worker processes fork)."""
    if name in FIXED_NAMES:
        return
    if name.startswith("constant:"):
        make_agent(name)              # cheap: it only parses the torque
        return
    path = Path(name)
    if path.exists() or "/" in name or name.endswith(".zip"):
        from .rl import _resolve

        _resolve(path, "model")
        return
    raise ValueError(f"agent {name!r} unknown: use one of {', '.join(NAMES)}")


def make_agent(name: str) -> Agent:
    """constant:10000, optimal-constant, optimal-constant-dry, wsp, slip-pi, ppo, or a saved model's path."""
    if name.startswith("constant:"):
        try:
            torque = float(name.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"agent {name!r}: constant:TORQUE_NM needs a number of N m") from None
        return ConstantTorque(torque)
    if name == "optimal-constant":
        return OptimalConstantTorque()
    if name == "optimal-constant-dry":
        return OptimalConstantTorque(rail="dry")
    if name == "wsp":
        return WheelSlideProtection()
    if name == "slip-pi":
        return SlipPI()
    if name == "creep-oracle":
        return CreepOracle()
    if name in SHIPPED_RUNS or name == "ppo-imitation":
        from .rl import load

        agent = load(best_checkpoint(SHIPPED_RUNS[name]) if name in SHIPPED_RUNS else IMITATION_POLICY)
        agent.name = name
        return agent
    path = Path(name)
    if path.exists() or "/" in name or name.endswith(".zip"):
        from .rl import load

        return load(path)             # a missing path raises FileNotFoundError naming it
    raise ValueError(f"agent {name!r} unknown: use one of {', '.join(NAMES)}")
