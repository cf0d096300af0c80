"""Learned planners (PathRL, and the PPO/SAC/PSD velocity baselines) and their environments.

Importing this package registers the gymnasium environments ``navkit/PathRL-v0`` and
``navkit/Velocity-v0`` (lazy entry points: nothing heavy is imported until ``gym.make``)::

    import gymnasium as gym
    import navkit.learned  # noqa: F401

    env = gym.make("navkit/PathRL-v0")
"""

from __future__ import annotations

import gymnasium as gym

ENVIRONMENTS = {
    "navkit/PathRL-v0": "navkit.learned.pathrl_env:PathRLEnv",
    "navkit/Velocity-v0": "navkit.learned.velocity_env:VelocityEnv",
}

for _env_id, _entry_point in ENVIRONMENTS.items():
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_entry_point)
