"""A private Ray cluster started by navkit listens on the loopback only (``navkit.ray_local``):
every listening socket of its processes, read with ``ss``, is bound to 127.0.0.1."""

from __future__ import annotations

import shutil
import subprocess
import tempfile

import pytest

from navkit.config import NavkitError
from navkit.ray_local import LOOPBACK, init_local_ray

RAY_PROCESSES = ("gcs_server", "raylet", "ray::", "RuntimeEnv", "dashboard")


def _ray_listeners() -> list[tuple[str, str]]:
    """(local address, process) of every listening TCP socket of a Ray process."""
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        cols = line.split()
        if len(cols) >= 6 and any(p in cols[5] for p in RAY_PROCESSES):
            rows.append((cols[3], cols[5]))
    return rows


@pytest.mark.xdist_group("ray")
def test_private_cluster_listens_on_the_loopback_only(monkeypatch):
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")  # read when ray is imported: no token file
    ray = pytest.importorskip("ray")
    if shutil.which("ss") is None:
        pytest.skip("ss (iproute2) is not installed")
    if ray.is_initialized():
        pytest.skip("this process is already connected to a Ray cluster")
    tmp = tempfile.mkdtemp(prefix="nkray", dir="/tmp")
    try:
        init_local_ray(1, _temp_dir=tmp, log_to_driver=False)
        rows = _ray_listeners()
        assert rows, "no listening socket of a Ray process found"
        for addr, proc in rows:
            host = addr.rsplit(":", 1)[0].strip("[]").removeprefix("::ffff:")
            assert host == LOOPBACK, f"{proc} listens on {addr}"
    finally:
        ray.shutdown()
        shutil.rmtree(tmp, ignore_errors=True)


def test_a_private_cluster_on_another_address_is_refused():
    pytest.importorskip("ray")
    with pytest.raises(NavkitError, match=r"127\.0\.0\.1 only"):
        init_local_ray(1, _node_ip_address="0.0.0.0")
