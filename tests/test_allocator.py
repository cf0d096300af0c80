"""navkit.learned.allocator: the learner's freed per-step buffers stay in the heap, so a
gradient step does not page-fault its batch back in."""

from __future__ import annotations

import subprocess
import sys

import pytest

_PROBE = """
import resource, sys
import gymnasium as gym
import numpy as np
import torch
from navkit.learned.allocator import keep_freed_memory
from navkit.learned.networks import policy_kwargs
from navkit.learned.pathrl_env import PathRLEnvConfig, observation_space
from navkit.learned.sac import SharedEncoderSAC
from stable_baselines3.common.logger import configure

if sys.argv[1] == "keep":
    assert keep_freed_memory()
torch.set_num_threads(1)

class Env(gym.Env):
    observation_space = observation_space(None, PathRLEnvConfig())
    action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}
    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}

env = Env()
env.observation_space.seed(0)
m = SharedEncoderSAC("MultiInputPolicy", env, buffer_size=200, batch_size=64,
    learning_starts=0, policy_kwargs=policy_kwargs(share_features_extractor=True),
    device="cpu", seed=0)
m.set_logger(configure(None, []))
obs = env.reset()[0]
for _ in range(200):
    nxt = env.observation_space.sample()
    m.replay_buffer.add({k: v[None] for k, v in obs.items()}, {k: v[None] for k, v in nxt.items()},
        np.zeros((1, 3), np.float32), np.zeros(1), np.zeros(1), [{}])
    obs = nxt
for _ in range(5):
    m.train(gradient_steps=1, batch_size=64)
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    m.train(gradient_steps=1, batch_size=64)
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0) / 10)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_gradient_steps_reuse_their_buffers_once_freed_memory_is_kept() -> None:
    def faults_per_step(mode: str) -> float:
        out = subprocess.run(
            [sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, check=True
        )
        return float(out.stdout.strip().splitlines()[-1])

    batch_pages = 64 * 3 * 84 * 84 * 4 // 4096  # the float32 costmap batch: 1,323 pages
    assert faults_per_step("default") > batch_pages  # glibc maps and unmaps the batches
    # the freed blocks are reused warm: a few hundred faults at most are left (torch's thread
    # pools and first-touch of new tensors vary between 0 and about 130 per step), against
    # thousands per step with glibc's defaults
    assert faults_per_step("keep") < batch_pages // 4
