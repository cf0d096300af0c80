"""Shared fixtures."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture(scope="module")
def ray_cluster(request: pytest.FixtureRequest) -> Iterator[Any]:
    """A 2-CPU private Ray cluster on the loopback only (:func:`navkit.ray_local.init_local_ray`)
    in a short private temp folder (Ray's socket paths must stay under 107 characters), without
    token files in the home folder; the requesting test module's functions are shipped by
    value (tasks defined in tests)."""
    tmp = tempfile.mkdtemp(prefix="nkray", dir="/tmp")
    env = {
        "RAY_AUTH_MODE": "disabled",  # read when ray is imported
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        "TMPDIR": tmp,  # the workers materialize shipped files here
    }
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        ray = pytest.importorskip("ray")
        from navkit.ray_local import init_local_ray

        ray.cloudpickle.register_pickle_by_value(request.module)
        try:
            init_local_ray(2, _temp_dir=tmp, log_to_driver=False)
            yield ray
        finally:
            ray.shutdown()
            ray.cloudpickle.unregister_pickle_by_value(request.module)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        shutil.rmtree(tmp, ignore_errors=True)
