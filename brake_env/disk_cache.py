"""Results of long searches and integrations kept on disk, one JSON file per key: the optimal constant torque
and the creep oracle's target (agents.baselines), and the adhesion limit of a scenario (brake_env.limits).

``$HSBRAKE_CACHE/NAME/KEY.json`` (default ``~/.cache/hsbrake``), written atomically: concurrent writers of
different keys lose nothing and a reader never sees half an entry. A key is a hash of everything that defines
the result (:func:`scenario_key`) and of the algorithm's version, so an entry never outlives what made it.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any, Callable

__all__ = ["cache_dir", "scenario_key", "cached_json", "store_json"]


def cache_dir() -> Path:
    return Path(os.environ.get("HSBRAKE_CACHE", Path.home() / ".cache" / "hsbrake"))


def scenario_key(scenario) -> str:
    """A stable hash of everything that defines a braking scenario."""
    from .simulator import scenario_summary

    h = hashlib.sha256(json.dumps(scenario_summary(scenario), sort_keys=True, default=str).encode())
    h.update(scenario.irregularity.profile_m.tobytes())
    h.update(repr(scenario.rail.stretches).encode())
    return h.hexdigest()[:24]


def cached_json(name: str, key: str, compute: Callable[[], Any] | None, check: Callable[[Any], Any],
                use_cache: bool = True) -> Any:
    """``check(entry)`` of the entry NAME/KEY, else ``compute()`` stored there (a JSON value) and returned.

    ``check`` validates a stored value and returns what the caller gets (raising ValueError, KeyError or
    TypeError for a bad one); an entry it refuses is recomputed with a warning naming the file, and rewritten.
    A cache that cannot be written is warned about and the result used as it is. With ``compute`` None, only a
    look-up: None when there is no valid entry."""
    path = cache_dir() / name / f"{key}.json"
    if use_cache and path.exists():
        try:
            return check(json.loads(path.read_text()))
        except (OSError, ValueError, KeyError, TypeError) as err:
            warnings.warn(f"{path}: corrupt cache entry ({err}); computing it again and rewriting it", stacklevel=3)
    if compute is None:
        return None
    value = compute()
    if use_cache:
        store_json(name, key, value)
    return check(value)


def store_json(name: str, key: str, value: Any) -> None:
    """Write ``value`` (a JSON value) as the entry NAME/KEY, atomically; a cache that cannot be written is warned
    about, not an error."""
    from .atomic_io import OutputError, atomic_write_json

    try:
        atomic_write_json(cache_dir() / name / f"{key}.json", value)
    except OutputError as err:
        warnings.warn(f"{err}; the result is not cached", stacklevel=3)
