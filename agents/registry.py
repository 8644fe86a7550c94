"""Agents by name, as evaluate.py takes them."""

from __future__ import annotations

from pathlib import Path

from .base import Agent
from .rule_based import ConstantTorque, CreepOracle, OptimalConstantTorque, SlipPI, WheelSlideProtection

SHIPPED_POLICY = Path(__file__).resolve().parent / "policies" / "ppo-hsbrake"
LEARNED_RUNS = Path(__file__).resolve().parent / "policies" / "learned"


def learned_checkpoint() -> Path:
    """The shipped ``learned`` agent: of the committed seeds in agents/policies/learned, the checkpoint
    with the best validation score (the protocol's choice; the test set plays no part in it)."""
    import json

    best = None
    for val in sorted(LEARNED_RUNS.glob("seed_*/eval/validation.json")):
        b = json.loads(val.read_text())["best"]
        if best is None or b["mean_over_limit_pct"] < best[0]:
            best = (b["mean_over_limit_pct"], val.parent / b["model"])
    if best is None:
        raise FileNotFoundError(f"no learned runs in {LEARNED_RUNS}")
    return best[1]
NAMES = ("constant:TORQUE_NM", "optimal-constant", "optimal-constant-dry", "wsp", "slip-pi", "creep-oracle",
         "ppo (the shipped policy)", "learned (creep targets over the PI loop)",
         "PATH (a run folder or model .zip)")


RULE_BASED = ("optimal-constant", "optimal-constant-dry", "wsp", "slip-pi", "creep-oracle", "ppo", "shipped", "learned")


def check_agent_name(name: str) -> None:
    """Raise ValueError / FileNotFoundError for a name :func:`make_agent` would refuse, without
    building the agent (no model is loaded, so no torch state exists before worker processes fork)."""
    if name.startswith("constant:") or name in RULE_BASED:
        if name.startswith("constant:"):
            make_agent(name)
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
    if name == "learned":
        from .rl import load

        agent = load(learned_checkpoint())
        agent.name = "learned"
        return agent
    if name in ("ppo", "shipped"):
        from .rl import RLAgent

        agent = RLAgent(SHIPPED_POLICY)
        agent.name = "ppo"
        return agent
    path = Path(name)
    if path.exists() or "/" in name or name.endswith(".zip"):
        from .rl import load

        return load(path)             # a missing path raises FileNotFoundError naming it
    raise ValueError(f"agent {name!r} unknown: use one of {', '.join(NAMES)}")
