# A smoke run of PathRL in well under a minute (tests, marked slow): second-difference.yaml's
# env and reward, a small buffer, in-process envs, one evaluation and checkpoints.
base: second-difference
run:
  total_env_steps: 300
  checkpoint_every: 100
  eval_every: 200
  eval_episodes: 2
  eval_families: [static4]
  log_every: 100
  vec: dummy
  progress_bar: false
  curriculum:
    - {name: static4, families: [static4], promote_success: 0.5, window: 5, min_episodes: 5, max_env_steps: 150}
    - {name: static16, families: [static16]}
sac:
  buffer_size: 1000
  batch_size: 32
  learning_starts: 100
