"""The Ray case runner: the same cases, sent to a Ray cluster (``pip install hsbrake[ray]``).

``--ray ADDRESS`` on any study: an address such as ``ray://head:10001`` or ``auto`` joins a running
cluster; ``local`` starts a private Ray instance on this machine and stops it afterwards.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence


def connect(address: str, prefix: str = "", runtime_env: dict[str, Any] | None = None):
    """Import Ray and join the cluster at ``address`` (``local``: a private instance on loopback).

    Returns (ray, started): started is False when Ray was already initialised here. Every failure is
    a one-line SystemExit naming the address (``prefix`` names the command)."""
    try:
        import ray
    except ImportError:
        raise SystemExit(f"{prefix}--ray needs Ray: pip install -e '.[ray]' (or pip install ray)") from None
    if ray.is_initialized():
        return ray, False
    try:
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False,
                     _node_ip_address="127.0.0.1")      # a private instance listens on loopback only
        else:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False,
                     **({"runtime_env": runtime_env} if runtime_env else {}))
    except Exception as err:        # ConnectionError, AuthenticationError, ...: one line, naming the argument
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise SystemExit(f"{prefix}--ray {address}: cannot connect to a Ray cluster there ({type(err).__name__}: "
                         f"{first})") from None
    return ray, True


def run_on_ray(fn: Callable[..., Any], cases: Sequence[dict[str, Any]], address: str) -> list[Any]:
    ray, started = connect(address)
    try:
        remote = ray.remote(lambda kwargs: fn(**kwargs))
        return ray.get([remote.remote(c) for c in cases])
    finally:
        if started:
            ray.shutdown()
