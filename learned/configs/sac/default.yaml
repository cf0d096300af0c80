# sac/default: the SAC baseline (Haarnoja et al. 2018) on navkit/Velocity-v0 with PathRL's
# SharedEncoderSAC (navkit.learned.sac), 8 subprocess envs (one gradient step per 8 env steps),
# 5-step returns (navkit.learned.replay: at 10 decisions per second a one-step target moves a
# collision's or an arrival's value back 0.1 s per backup, 5-step returns 0.5 s), batch 64,
# gamma 0.99 and PPO's stall termination, curriculum static4 -> static16. 7,000 s.
#   navkit train sac --config default
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  seed: 0
  total_env_steps: 4000000
  max_wall_time: 7000
  checkpoint_every: 200000
  eval_every: 100000
  eval_episodes: 20
  eval_families: [static4, static16]
  n_envs: 8
  vec: subproc
  torch_threads: 1
  curriculum:
    - {name: static4, families: [static4], promote_success: 0.85, window: 200, min_episodes: 200}
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
env:
  families: [static4]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 3.0, stall: 700.0}
sac:
  buffer_size: 60000        # about 2.5 GB of Dict observations (obs and next_obs)
  batch_size: 64
  learning_starts: 5000
  train_freq: 1             # per env: with 8 envs, 8 env steps per gradient step
  gradient_steps: 1
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  n_steps: 5
