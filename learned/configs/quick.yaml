# A few minutes end to end (for the slow test and smoke runs): small buffer, short run,
# one evaluation, a checkpoint; same env and reward as default.yaml.
base: default
sac:
  buffer_size: 5000
  batch_size: 64
  learning_starts: 200
  gradient_steps: 1
run:
  total_env_steps: 1500
  n_envs: 2
  vec: dummy
  checkpoint_every: 30
  eval_every: 1000
  eval_episodes: 3
  eval_families: [static4]
  log_every: 500
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.5, window: 10, min_episodes: 10}
    - {name: static16, families: [static16]}
