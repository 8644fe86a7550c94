"""Acceptance checks of a learned agent on one evaluation (evaluate.py's JSON), named by what they check.

    python -m agents.protocol.acceptance results/evaluate/evaluation.json learned ppo sac

Two checks, each judged per scenario on the rows of the evaluation (mean over its episodes):

- ``oracle-level`` (the default for ``learned``, or any agent given as ``NAME=oracle-level``): never longer
  than ``slip-pi``; within 1 % of ``creep-oracle`` or shorter on dry and wet rail; shorter than it on the
  sudden change; a mean over the scenarios of at most +4 % over the adhesion limit; no wheel locked.
- ``beats-constant`` (the default for ``ppo`` and ``sac``, or ``NAME=beats-constant``): shorter than
  ``optimal-constant`` in every scenario, and at least 10 % shorter at 70 m/s dry; no wheel locked.

The evaluation must contain the reference agents (``slip-pi``, ``creep-oracle``, ``optimal-constant``).
Prints one line per criterion (PASS / FAIL, with the figures) and exits with 1 if any check fails.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["build_parser", "check_acceptance", "KINDS", "main"]

MEAN_LIMIT_PCT = 4.0
ORACLE_MARGIN = 0.01
CONSTANT_MARGIN = 0.10
KINDS = ("oracle-level", "beats-constant")


def _rows(evaluation: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    return {(r["agent"], r["scenario"]): r for r in evaluation["rows"]}


def _locked(row: dict[str, Any]) -> bool:
    return (not row["stopped"]) or max(row["locked_duration_s"]) > 0.0


def check_acceptance(evaluation: dict[str, Any], agent: str, kind: str) -> list[tuple[str, bool, str]]:
    """(criterion, passed, figures) for ``agent`` under the check ``kind`` (one of :data:`KINDS`)."""
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r}: must be one of {KINDS}")
    rows = _rows(evaluation)
    scenarios = [s for (a, s) in rows if a == agent]
    if not scenarios:
        raise ValueError(f"agent {agent!r} is not in the evaluation (agents: {sorted({a for a, _ in rows})})")
    refs = ("slip-pi", "creep-oracle") if kind == "oracle-level" else ("optimal-constant",)
    for ref in refs:
        missing = [s for s in scenarios if (ref, s) not in rows]
        if missing:
            raise ValueError(f"the evaluation has no {ref!r} rows for {missing}: evaluate it with {agent!r}")
    dist = lambda a, s: rows[(a, s)]["braking_distance_m"]
    out: list[tuple[str, bool, str]] = []
    locked = [s for s in scenarios if _locked(rows[(agent, s)])]
    out.append(("no wheel locked, every stop complete", not locked, ", ".join(locked) or "none locked"))
    if kind == "oracle-level":
        longer = [f"{s} {dist(agent, s):.1f} > {dist('slip-pi', s):.1f} m" for s in scenarios
                  if dist(agent, s) > dist("slip-pi", s)]
        out.append(("never longer than slip-pi", not longer, "; ".join(longer) or "shorter or equal everywhere"))
        uniform = [s for s in scenarios if not s.endswith("change")]
        worst = max(uniform, key=lambda s: dist(agent, s) / dist("creep-oracle", s))
        ratio = dist(agent, worst) / dist("creep-oracle", worst) - 1.0
        out.append(("within 1 % of creep-oracle on dry and wet rail", ratio <= ORACLE_MARGIN,
                    f"worst {worst}: {100 * ratio:+.2f} %"))
        change = [s for s in scenarios if s.endswith("change")]
        not_shorter = [f"{s} {dist(agent, s):.1f} >= {dist('creep-oracle', s):.1f} m" for s in change
                       if dist(agent, s) >= dist("creep-oracle", s)]
        out.append(("shorter than creep-oracle on the sudden change", bool(change) and not not_shorter,
                    "; ".join(not_shorter) or f"shorter in all {len(change)}"))
        mean = sum(rows[(agent, s)]["over_limit_pct"] for s in scenarios) / len(scenarios)
        out.append((f"mean over the limit at most +{MEAN_LIMIT_PCT:g} %", mean <= MEAN_LIMIT_PCT,
                    f"{mean:+.2f} % over {len(scenarios)} scenarios"))
    else:
        longer = [f"{s} {dist(agent, s):.1f} >= {dist('optimal-constant', s):.1f} m" for s in scenarios
                  if dist(agent, s) >= dist("optimal-constant", s)]
        out.append(("shorter than optimal-constant everywhere", not longer, "; ".join(longer) or "shorter everywhere"))
        key = "70 m/s dry"
        if (agent, key) in rows:
            gain = 1.0 - dist(agent, key) / dist("optimal-constant", key)
            out.append(("at least 10 % shorter than optimal-constant at 70 m/s dry", gain >= CONSTANT_MARGIN,
                        f"{dist(agent, key):.1f} m against {dist('optimal-constant', key):.1f} m ({100 * gain:+.1f} %)"))
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.protocol.acceptance", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("evaluation", type=Path, help="evaluate.py's JSON (results/evaluate/evaluation.json)")
    p.add_argument("agents", nargs="+", help="NAME (learned -> oracle-level, others -> beats-constant) or NAME=KIND")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    evaluation = json.loads(args.evaluation.read_text())
    failed = False
    for spec in args.agents:
        name, _, kind = spec.partition("=")
        kind = kind or ("oracle-level" if name == "learned" else "beats-constant")
        try:
            results = check_acceptance(evaluation, name, kind)
        except ValueError as err:
            raise SystemExit(f"agents.protocol.acceptance: {err}") from None
        print(f"{name} ({kind})")
        for criterion, ok, figures in results:
            print(f"  {'PASS' if ok else 'FAIL'}  {criterion}: {figures}")
            failed |= not ok
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
