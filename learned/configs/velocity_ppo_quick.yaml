# Quick PPO run (a few minutes; used by tests/test_velocity_train.py, marked slow).
algo: ppo
total_steps: 8192
n_envs: 2
vec_env: subproc
torch_threads: 1
env:
  families: [static4]
  time_limit: 30.0
  reward_scale: 0.01
  reward: {time: 3.0}
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.5, window: 10, min_episodes: 10, max_env_steps: 4096}
    - {name: static16, families: [static16]}
ppo: {n_steps: 512, batch_size: 256, n_epochs: 2}
eval_every: 4096
eval_episodes: 3
eval_families: [static16]
checkpoint_every: 4096
