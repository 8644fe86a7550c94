"""The package's precomputed searches (brake_env/disk_cache.py, agents/precompute.py): used behind the user's
cache and validated like its entries, ignored with HSBRAKE_PRECOMPUTED=0, exported from a cache folder; the committed
tables cover the main job's scenarios and their entries recompute to the same values (to the last bits of a float on
another CPU: numba and numpy compile and dispatch for the host's instruction set, and the tables were written on one
machine; on that machine they recompute bit for bit)."""

from __future__ import annotations

import json

import pytest

import brake_env.disk_cache as disk_cache
from agents.precompute import NAMES, export


@pytest.fixture
def tables(tmp_path, monkeypatch):
    """A precomputed folder of our own, turned on, with a fresh user cache."""
    folder = tmp_path / "precomputed"
    folder.mkdir()
    monkeypatch.setattr(disk_cache, "PRECOMPUTED_DIR", folder)
    monkeypatch.setattr(disk_cache, "_TABLES", {})
    monkeypatch.setenv("HSBRAKE_PRECOMPUTED", "1")
    monkeypatch.setenv("HSBRAKE_CACHE", str(tmp_path / "cache"))
    return folder


def _same_to_rounding(a, b, rel: float = 1e-12) -> bool:
    """``a == b`` for nested dicts and lists of numbers, floats equal to ``rel`` (a CPU's last bits); other values exactly."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_to_rounding(a[k], b[k], rel) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_to_rounding(x, y, rel) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or abs(a - b) <= rel * max(abs(a), abs(b))
    return a == b


def test_equal_to_rounding_tells_a_last_bit_from_a_stale_value():
    assert _same_to_rounding({"d": 431.0948906903987, "v": [1.0, 2]}, {"d": 431.0948906903989, "v": [1.0, 2]})
    assert not _same_to_rounding({"d": 431.0948906903987}, {"d": 431.0949}) and not _same_to_rounding([1], [1, 2])
    assert not _same_to_rounding({"n": 2}, {"n": 3}) and not _same_to_rounding({"a": 1.0}, {"b": 1.0})


def _value(entry):
    if not isinstance(entry, dict) or not isinstance(entry.get("value"), float):
        raise ValueError("not a value")
    return entry["value"]


def test_a_precomputed_entry_is_used_behind_the_user_cache_and_checked(tables, monkeypatch):
    (tables / "demo.json").write_text(json.dumps({"format": 1, "entries": {"k1": {"value": 2.5},
                                                                            "bad": {"value": "x"}}}))
    calls = []

    def compute(v):
        return lambda: calls.append(v) or {"value": v}

    assert disk_cache.cached_json("demo", "k1", compute(9.0), _value) == 2.5 and calls == []
    assert not (tables.parent / "cache" / "demo" / "k1.json").exists()        # the user's cache is not filled
    disk_cache.store_json("demo", "k1", {"value": 4.0})                         # the user's own entry comes first
    assert disk_cache.cached_json("demo", "k1", compute(9.0), _value) == 4.0 and calls == []
    with pytest.warns(UserWarning, match="bad entry bad"):
        assert disk_cache.cached_json("demo", "bad", compute(1.5), _value) == 1.5
    assert disk_cache.cached_json("demo", "k2", None, _value) is None            # a look-up without an entry
    assert disk_cache.cached_json("demo", "k1x", compute(3.0), _value, use_cache=False) == 3.0
    monkeypatch.setenv("HSBRAKE_PRECOMPUTED", "0")
    monkeypatch.setattr(disk_cache, "_TABLES", {})
    assert disk_cache.precomputed("demo", "k1") is None
    (tables / "broken.json").write_text('{"entr')
    monkeypatch.setenv("HSBRAKE_PRECOMPUTED", "1")
    with pytest.warns(UserWarning, match="not a table of precomputed entries"):
        assert disk_cache.precomputed("broken", "k1") is None


def test_export_writes_a_cache_folders_entries_into_the_tables(tmp_path):
    cache, out = tmp_path / "cache", tmp_path / "out"
    for name in NAMES:
        (cache / name).mkdir(parents=True)
        (cache / name / "b.json").write_text(json.dumps({"value": 2.0}))
        (cache / name / "a.json").write_text(json.dumps({"value": 1.0}))
    assert export(cache, out) == {name: 2 for name in NAMES}
    table = json.loads((out / "creep_oracle.json").read_text())
    assert list(table["entries"]) == ["a", "b"] and table["entries"]["b"] == {"value": 2.0}
    (cache / "creep_oracle" / "c.json").write_text(json.dumps({"value": 3.0}))
    (cache / "creep_oracle" / "a.json").unlink()
    assert export(cache, out)["creep_oracle"] == 3                               # merged with what the table held
    assert export(cache, out, replace=True)["creep_oracle"] == 2


def _standard_episodes():
    """(env, agent-independent) of every episode of the main job (python evaluate.py), reset to its seed."""
    import gymnasium as gym

    import brake_env  # noqa: F401
    import evaluate

    seen, out = set(), []
    for case in evaluate.build_cases(evaluate.parse_args([])):
        key = (json.dumps(case["env_kwargs"], sort_keys=True), case["seed"])
        if key in seen:
            continue
        seen.add(key)
        env = gym.make(case["env_id"], **case["env_kwargs"])
        env.reset(seed=case["seed"])
        out.append(env.unwrapped)
    return out


def _committed(name):
    return json.loads((disk_cache.PRECOMPUTED_DIR / f"{name}.json").read_text())["entries"]


def test_the_committed_tables_hold_every_search_of_the_main_job():
    """Every adhesion limit, optimal constant torque (the episode's rail and the dry one) and creep-oracle target the
    main job needs is in the package's tables, and each entry passes the check its reader applies."""
    from agents.baselines.controllers import _finite_value, creep_cache_key, torque_cache_key
    from brake_env.limits import _limit_from_json, limit_cache_key
    from brake_env.params import as_rail_condition

    limits, torques, creeps = (_committed(n) for n in NAMES)
    episodes = _standard_episodes()
    assert len(episodes) == 15
    for u in episodes:
        sc = u.simulator.scenario
        assert limit_cache_key(sc) in limits
        for scenario in (sc, sc.replace(rail=as_rail_condition("dry"))):
            assert torque_cache_key(scenario, 10.0, u.max_torque_nm) in torques
        assert creep_cache_key(u) in creeps
    for entry in limits.values():
        _limit_from_json(entry)
    for entry in [*torques.values(), *creeps.values()]:
        _finite_value(entry)


def test_a_committed_adhesion_limit_is_what_the_integration_gives(tmp_path, monkeypatch):
    from brake_env import limits

    monkeypatch.setenv("HSBRAKE_CACHE", str(tmp_path / "cache"))
    limits._adhesion_limit_cached.cache_clear()
    u = _standard_episodes()[2]                                   # 50 m/s, a change of rail
    integrated = limits._limit_to_json(limits.adhesion_limit(u.simulator.scenario))
    assert (tmp_path / "cache" / "adhesion_limit").exists()       # integrated here, not read from the table
    assert _same_to_rounding(_committed("adhesion_limit")[limits.limit_cache_key(u.simulator.scenario)], integrated)


@pytest.mark.slow
def test_committed_searches_are_what_the_searches_give():
    """The optimal constant torque and the creep-oracle target of two of the main job's episodes, searched again."""
    from agents.baselines.controllers import (best_creep_targets, creep_cache_key, optimal_constant_torques,
                                              torque_cache_key)

    episodes = _standard_episodes()[:3:2]                         # 50 m/s dry; 50 m/s change
    torques, creeps = _committed("optimal_constant_torque"), _committed("creep_oracle")
    scenarios = [u.simulator.scenario for u in episodes]
    searched = optimal_constant_torques(scenarios, 10.0, episodes[0].max_torque_nm, use_cache=False)
    assert searched == [torques[torque_cache_key(sc, 10.0, episodes[0].max_torque_nm)]["value"] for sc in scenarios]
    assert best_creep_targets(episodes, use_cache=False) == [creeps[creep_cache_key(u)]["value"] for u in episodes]
