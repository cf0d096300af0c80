"""Ray connections: a private cluster on this machine that listens on the loopback only, and
a fast check of a cluster address.

On Linux, Ray (2.61) replaces a ``_node_ip_address`` of ``127.0.0.1`` with the machine's
routable address, and its GCS server, raylet and client server then listen on every interface,
unless it runs as a single-machine cluster (the mode Ray uses on Windows and macOS). A private
cluster started by navkit (``--executor ray --address local``, or no address for the
evaluation harness) is for one machine, so it always runs in that mode, with every node
address checked to be the loopback. A cluster started with ``ray start`` is the user's: navkit
only connects to it (``docs/ray.md`` says what ``ray start`` opens).

Written here rather than taken from Ray: Ray has no public switch for the single-machine
mode; the module constant it reads is set for the duration of ``ray.init``.
"""

from __future__ import annotations

import logging
from typing import Any

from navkit.config import NavkitError

LOOPBACK = "127.0.0.1"


def check_reachable(
    address: str, timeout_s: float = 5.0, error: type[NavkitError] = NavkitError
) -> None:
    """Raise ``error`` at once if ``HOST:PORT`` (or ``ray://HOST:PORT``) accepts no TCP
    connection within ``timeout_s`` [s]; Ray itself retries an unreachable address for
    minutes. Other addresses (``auto``) are left to Ray."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise error(
            f"--address {address}: cannot reach a Ray head there ({e}); is `ray start --head` "
            "running on that machine and the port open (see docs/ray.md)?"
        ) from None


def init_local_ray(num_cpus: int, **kwargs: Any) -> Any:
    """``ray.init`` a private cluster of ``num_cpus`` CPUs bound to :data:`LOOPBACK`; returns
    the ``ray`` module. Extra ``kwargs`` go to ``ray.init`` (a ``_node_ip_address`` other
    than the loopback is refused)."""
    import ray

    ip = kwargs.pop("_node_ip_address", LOOPBACK)
    if ip != LOOPBACK:
        raise NavkitError(
            f"a private Ray cluster listens on {LOOPBACK} only, not {ip}; start a cluster "
            "with `ray start` and pass its --address to use other interfaces"
        )
    kwargs.setdefault("include_dashboard", False)
    kwargs.setdefault("logging_level", logging.WARNING)
    consts: Any = getattr(getattr(ray, "_private", None), "ray_constants", None)
    saved = getattr(consts, "ENABLE_RAY_CLUSTER", None)
    if saved is not None:
        consts.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(num_cpus=num_cpus, _node_ip_address=LOOPBACK, **kwargs)
    finally:
        if saved is not None:
            consts.ENABLE_RAY_CLUSTER = saved
    addresses = {n["NodeManagerAddress"] for n in ray.nodes()}
    if addresses != {LOOPBACK}:
        ray.shutdown()
        raise NavkitError(
            f"the private Ray cluster came up on {sorted(addresses)}, not {LOOPBACK} only: "
            "stopped; start one with `ray start` and pass --address instead"
        )
    return ray
