# Quick SAC run (a few minutes; tests/test_velocity_train.py, marked slow).
algo: sac
total_steps: 3000
n_envs: 2
vec_env: subproc
torch_threads: 1
env: {families: [static4], time_limit: 30.0, reward_scale: 0.01, reward: {time: 3.0}}
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.5, window: 10, min_episodes: 10, max_env_steps: 1500}
    - {name: static16, families: [static16]}
sac: {buffer_size: 5000, batch_size: 64, learning_starts: 500, train_freq: 1, gradient_steps: 1}
eval_every: 1500
eval_episodes: 2
eval_families: [static16]
checkpoint_every: 1500
