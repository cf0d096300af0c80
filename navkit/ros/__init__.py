"""ROS 2 bridge: the ``navkit ros`` node and episode recording as ROS 2 bags (MCAP).

* :mod:`navkit.ros.core` is the node's logic without ROS: it turns a laser scan, odometry
  and a goal into navkit's planner :class:`~navkit.planning.Observation`, calls any planner
  and drives path planners' paths through the simulator's own follower host, one command per
  control period. It imports nothing from ROS, so it is tested and benchmarked everywhere.
* :mod:`navkit.ros.node` wraps it in an ``rclpy`` node (extra ``navkit[ros]``).
* :mod:`navkit.ros.bag` writes an episode as an MCAP ROS 2 bag (extra ``navkit[record]``,
  pure Python, no ROS needed).

See ``docs/ros2.md`` for topics, frames, parameters and transports.
"""

from __future__ import annotations

import os

ROS_INSTALL_HINT = "pip install 'navkit[ros]' (Linux x86_64, Python 3.10-3.14)"
"""How to install what ``navkit ros`` needs."""

RECORD_INSTALL_HINT = "pip install 'navkit[record]'"
"""How to install what ``--bag`` needs."""

TRANSPORTS: dict[str, str | None] = {"shm": "SHM", "udp": "UDPv4", "default": None}
"""``--transport`` choices and the ``FASTDDS_BUILTIN_TRANSPORTS`` value each sets (``default``
leaves Fast DDS's own choice: shared memory and UDP on every interface, multicast discovery)."""


def configure_middleware(transport: str | None = None, domain_id: int | None = None) -> str:
    """Set the Fast DDS transport and the ROS domain in the environment; call it before
    ``rclpy.init()``. Returns the transport in force.

    ``transport`` None keeps a ``FASTDDS_BUILTIN_TRANSPORTS`` the user has set, and otherwise
    chooses shared memory only (``shm``: no UDP socket, nothing leaves the machine); a
    robot that talks to other machines names ``udp`` or ``default``. ``domain_id`` None keeps
    ``ROS_DOMAIN_ID`` (ROS's default is 0).
    """
    if domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    if transport is None:
        current = os.environ.get("FASTDDS_BUILTIN_TRANSPORTS")
        if current:
            return current
        transport = "shm"
    if transport not in TRANSPORTS:
        from navkit.config import NavkitError

        raise NavkitError(f"--transport: unknown {transport!r}; choose from {sorted(TRANSPORTS)}")
    value = TRANSPORTS[transport]
    if value is None:
        os.environ.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
    else:
        os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = value
    return value or "default"
