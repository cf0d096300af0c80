# Quick PSD run (a few minutes; tests/test_velocity_train.py, marked slow).
algo: psd
total_steps: 4096
n_envs: 2
vec_env: subproc
torch_threads: 1
env: {families: [static4], time_limit: 30.0, reward_scale: 0.01, reward: {time: 3.0}, pedestrian_map: true}
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.5, window: 10, min_episodes: 10, max_env_steps: 2048}
    - {name: dynamic, families: [dyn4x4, ped6]}
ppo: {n_steps: 512, batch_size: 256, n_epochs: 2}
eval_every: 2048
eval_episodes: 2
eval_families: [dyn4x4]
checkpoint_every: 2048
