"""The Ray case runner: the same cases, sent to a Ray cluster (``pip install hsbrake[ray]``).

``--ray ADDRESS`` on any study: an address such as ``ray://head:10001`` or ``auto`` joins a running
cluster; ``local`` starts a private Ray instance on this machine and stops it afterwards.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence


def run_on_ray(fn: Callable[..., Any], cases: Sequence[dict[str, Any]], address: str) -> list[Any]:
    try:
        import ray
    except ImportError:
        raise SystemExit("--ray needs Ray: pip install 'hsbrake[ray]' (or pip install ray)") from None
    started = False
    if not ray.is_initialized():
        try:
            if address == "local":
                ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False,
                         _node_ip_address="127.0.0.1")      # a private instance listens on loopback only
            else:
                ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
        except Exception as err:        # ConnectionError, AuthenticationError, ...: one line, naming the argument
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise SystemExit(f"--ray {address}: cannot connect to a Ray cluster there ({type(err).__name__}: "
                             f"{first})") from None
        started = True
    try:
        remote = ray.remote(lambda kwargs: fn(**kwargs))
        return ray.get([remote.remote(c) for c in cases])
    finally:
        if started:
            ray.shutdown()
