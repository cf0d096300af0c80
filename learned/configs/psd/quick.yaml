# A smoke run of PSD in under a minute (tests, marked slow).
run:
  total_env_steps: 1024
  checkpoint_every: 512
  eval_every: 512
  eval_episodes: 2
  eval_families: [dyn4x4]
  log_every: 256
  n_envs: 2
  vec: dummy
  progress_bar: false
  curriculum:
    - {name: static4, families: [static4], promote_success: 0.5, window: 5, min_episodes: 5, max_env_steps: 512}
    - {name: dynamic, families: [dyn4x4, ped6]}
env: {families: [static4], time_limit: 10.0, reward_scale: 0.01, reward: {time: 3.0}, pedestrian_map: true}
network: {channels: [16, 32, 32]}   # the shipped PPO network, so --init-from ppo/default fits
ppo: {n_steps: 256, batch_size: 128, n_epochs: 1}
