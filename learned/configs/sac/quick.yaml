# A smoke run of SAC in under a minute (tests, marked slow).
run:
  total_env_steps: 600
  checkpoint_every: 300
  eval_every: 400
  eval_episodes: 2
  eval_families: [static16]
  log_every: 100
  n_envs: 2
  vec: dummy
  progress_bar: false
  curriculum:
    - {name: static4, families: [static4], promote_success: 0.5, window: 5, min_episodes: 5, max_env_steps: 300}
    - {name: static16, families: [static16]}
env: {families: [static4], time_limit: 10.0, reward_scale: 0.01, reward: {time: 3.0}}
sac: {buffer_size: 1000, batch_size: 32, learning_starts: 100}
