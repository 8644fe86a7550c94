"""The benchmark's suites: named, versioned sets of seeded episodes of ``HSBrake-v0`` (and of ``HSBrakeWSP-v0``).

A suite is a grid of *groups* (a scenario: a speed, a rail, a track, an actuator...), each of the same number
of episodes that differ in their seed (a new random track profile, a new point where a change of rail comes).
Its cases are data, and a fingerprint of them is part of the suite: a change to any case is a new version
(``tests/test_suites.py`` holds every version's fingerprint, so an edit in place fails).

- ``validation``: for choosing a run's checkpoint and a recipe; nothing else may read it.
- ``test``: in distribution (50-90 m/s, dry, wet and a sudden loss of adhesion), held out: read once per
  shipped recipe version, never while choosing.
- ``ood``: what no recipe trains on: speeds below and above the training range, the low-adhesion rail, a rail
  turning from wet back to dry and from dry to low adhesion, a wet patch, a slower brake actuator, sensor
  noise and the rigid track.
- ``wsp`` (on ``HSBrakeWSP-v0``, a train's sensors and valves): the EN 15595-style test programme, a dry
  reference, low and very low adhesion and a sudden change from dry to low, from 50, 70 and 90 m/s;
  ``wsp-validation`` chooses the learned WSP's checkpoints.

Seeds. Every suite version takes its own block of reset seeds at or above :data:`SUITE_SEED_FLOOR` (10**9),
block ``name`` x 10**7 + version x 10**5 + case index; a training stream starts from seeds below
:data:`TRAINING_SEED_LIMIT` + 2 x 10**6 (``train.py`` takes ``--seed`` in [0, 10**6); env i of a run is seeded
``seed + i`` and its periodic-evaluation env ``seed + 10**6``), and every later episode of a training env
comes from its own continued stream, never from a reseed. So no suite episode is a training episode, and the
suites never share a seed (tested). ``validation@1`` and ``test@1``, which chose and scored the recipes
trained before the suites had versions, used seeds 10 000+ and 20 000+; they are kept, retired, so those
runs' files stay traceable.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

__all__ = ["ENV_ID", "WSP_ENV_ID", "Case", "Suite", "SUITES", "LATEST", "get_suite", "suite_names", "SUITE_SEED_FLOOR",
           "TRAINING_SEED_LIMIT", "EVAL_ENV_SEED_OFFSET"]

ENV_ID = "HSBrake-v0"
SUITE_SEED_FLOOR = 10**9
TRAINING_SEED_LIMIT = 10**6           # train.py --seed must lie in [0, TRAINING_SEED_LIMIT)
EVAL_ENV_SEED_OFFSET = 10**6          # a run's periodic-evaluation env starts from seed + this
_BLOCKS = {"validation": 110, "test": 120, "ood": 130, "wsp-validation": 140, "wsp": 150}    # x 10**7
WSP_ENV_ID = "HSBrakeWSP-v0"


@dataclass(frozen=True)
class Case:
    """One episode of a suite: ``group`` (its scenario's name), ``env`` (the ``gymnasium.make`` keywords on top
    of the suite's env id) and the reset ``seed``."""

    group: str
    env: dict[str, Any]
    seed: int

    def as_dict(self) -> dict[str, Any]:
        return {"group": self.group, "env": dict(self.env), "seed": self.seed}


@dataclass(frozen=True)
class Suite:
    """A named, versioned set of cases on ``env_id``; ``retired`` versions stay readable but are not offered."""

    name: str
    version: int
    env_id: str
    cases: tuple[Case, ...]
    description: str
    retired: bool = False

    @property
    def key(self) -> str:
        """``name@version``, as files and tables name it."""
        return f"{self.name}@{self.version}"

    @property
    def groups(self) -> list[str]:
        """The group names in case order."""
        return list(dict.fromkeys(c.group for c in self.cases))

    @property
    def episodes_per_group(self) -> int:
        counts = {g: sum(c.group == g for c in self.cases) for g in self.groups}
        return min(counts.values())

    def fingerprint(self) -> str:
        """sha256 of the suite's env id and cases as canonical JSON (16 hex digits)."""
        text = json.dumps({"env_id": self.env_id, "cases": [c.as_dict() for c in self.cases]}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def __len__(self) -> int:
        return len(self.cases)


def _grid(name: str, version: int, groups: list[tuple[str, list[dict[str, Any]]]], base: int | None = None) -> tuple[Case, ...]:
    """Cases of ``groups`` (name, [env keywords of each episode]), seeded in the suite version's block."""
    start = base if base is not None else _BLOCKS[name] * 10**7 + version * 10**5
    cases = []
    for group, episodes in groups:
        for env in episodes:
            cases.append(Case(group=group, env={"irregularity": "random", **env}, seed=start + len(cases)))
    return tuple(cases)


def _speed_rail(speeds, rails, repeats: int = 1) -> list[tuple[str, list[dict[str, Any]]]]:
    return [(f"{v:g} m/s {r}", [{"initial_speed_mps": float(v), "rail": r}] * repeats) for v in speeds for r in rails]


_RAILS = ("dry", "wet", "change")
_SPREAD = [{"initial_speed_mps": 50.0, "rail": "dry"}, {"initial_speed_mps": 70.0, "rail": "wet"},
           {"initial_speed_mps": 90.0, "rail": "change"}]


def _ood_groups() -> list[tuple[str, list[dict[str, Any]]]]:
    speeds3 = (50.0, 70.0, 90.0)
    return [
        ("35 m/s (below the training range)", [{"initial_speed_mps": 35.0, "rail": r} for r in _RAILS]),
        ("110 m/s (above the training range)", [{"initial_speed_mps": 110.0, "rail": r} for r in _RAILS]),
        ("low-adhesion rail", [{"initial_speed_mps": v, "rail": "low"} for v in speeds3]),
        ("wet to dry", [{"initial_speed_mps": v, "rail": "change", "change_rails": ["wet", "dry"]} for v in speeds3]),
        ("dry to low adhesion", [{"initial_speed_mps": v, "rail": "change", "change_rails": ["dry", "low"]}
                                 for v in speeds3]),
        ("150 m wet patch", [{"initial_speed_mps": v, "rail": "change", "wet_length_m": 150.0} for v in speeds3]),
        ("slow actuator (0.3 s)", [{**e, "actuator_time_constant_s": 0.3} for e in _SPREAD]),
        ("sensor noise (x2)", [{**e, "sensor_noise": 2.0} for e in _SPREAD]),
        ("rigid track", [{**e, "track": "rigid"} for e in _SPREAD]),
        ("rough track (high irregularity)", [{**e, "irregularity_level": "high"} for e in _SPREAD]),
    ]


# the EN 15595-style programme of the WSP suites: a dry reference, low and very low adhesion, a sudden change
_WSP_RAILS = (("dry", {"rail": "dry"}), ("low", {"rail": "low"}), ("very low", {"rail": "very_low"}),
              ("dry to low", {"rail": "change", "change_rails": ["dry", "low"]}))


def _wsp_groups(speeds, repeats: int) -> list[tuple[str, list[dict[str, Any]]]]:
    return [(f"{v:g} m/s {label}", [{"initial_speed_mps": float(v), **env}] * repeats)
            for v in speeds for label, env in _WSP_RAILS]


def _legacy(name: str, speeds, base: int) -> tuple[Case, ...]:
    return _grid(name, 1, _speed_rail(speeds, _RAILS), base=base)


_ALL = [
    Suite("validation", 1, ENV_ID, _legacy("validation", (55.0, 85.0), 10_000),
          "6 episodes: 55 and 85 m/s x dry, wet, change (seeds 10 000+); chose the checkpoints of the recipes "
          "trained before the suites had versions", retired=True),
    Suite("test", 1, ENV_ID, _legacy("test", (50.0, 60.0, 70.0, 80.0, 90.0), 20_000),
          "15 episodes: 50-90 m/s x dry, wet, change (seeds 20 000+); read while those recipes were chosen",
          retired=True),
    Suite("validation", 2, ENV_ID, _grid("validation", 2, _speed_rail((55.0, 65.0, 75.0, 85.0), _RAILS)),
          "12 episodes: 55, 65, 75, 85 m/s x dry, wet, change, one random track profile each"),
    Suite("test", 2, ENV_ID, _grid("test", 2, _speed_rail((50.0, 60.0, 70.0, 80.0, 90.0), _RAILS, repeats=3)),
          "45 episodes: 50-90 m/s x dry, wet, change, three unseen random track profiles each"),
    Suite("ood", 1, ENV_ID, _grid("ood", 1, _ood_groups()),
          "30 episodes: ten scenarios no recipe trains on, three episodes each"),
    Suite("wsp-validation", 1, WSP_ENV_ID, _grid("wsp-validation", 1, _wsp_groups((60.0, 80.0), 1)),
          "8 episodes of HSBrakeWSP-v0: 60, 80 m/s x dry, low, very low adhesion, dry to low; for choosing"),
    Suite("wsp", 1, WSP_ENV_ID, _grid("wsp", 1, _wsp_groups((50.0, 70.0, 90.0), 3)),
          "36 episodes of HSBrakeWSP-v0, the EN 15595-style programme: 50, 70, 90 m/s x dry reference, low and "
          "very low adhesion, a sudden change from dry to low; three random track profiles each"),
]
SUITES: dict[str, Suite] = {s.key: s for s in _ALL}
LATEST: dict[str, str] = {}
for _s in _ALL:
    if not _s.retired:
        LATEST[_s.name] = _s.key


def suite_names() -> list[str]:
    """The names a user may give: each current suite by name, and every version as ``name@version``."""
    return [*LATEST, *SUITES]


def get_suite(name: str) -> Suite:
    """A suite by ``name`` (its current version) or ``name@version``; a ValueError lists the choices."""
    key = LATEST.get(name, name)
    if key not in SUITES:
        raise ValueError(f"suite = {name!r}: unknown; use one of {', '.join(suite_names())}")
    return SUITES[key]
