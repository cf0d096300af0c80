# sac/max-speed-0.2: speed robustness: a SAC run with one-step returns and batch 128 (600,000 env
# steps; otherwise sac/default's recipe), then 25 min from its weights (actor, critics, target
# critics, entropy coefficient; a fresh replay buffer) at 0.2 m/s on static4 and static16 in one
# stage, the time penalty scaled with speed (1 instead of 3), the scenario's 60 s limit.
#   navkit train sac --config max-speed-0.2
base: default
chain:
  - name: one-step-returns
    run:
      total_env_steps: 600000
      max_wall_time: 6600
      checkpoint_every: 150000
      eval_families: [static4, static16]
      curriculum:
        - {name: static4, families: [static4], promote_success: 0.85, window: 200, min_episodes: 200}
        - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
    env: {families: [static4], weights: [], time_limit: 40.0, max_speed: 0.6, reward: {time: 3.0, stall: 700.0}}
    sac: {buffer_size: 60000, batch_size: 128, learning_starts: 5000, n_steps: 1}
carry: weights
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 3000000
  max_wall_time: 1500
  checkpoint_every: 100000
  curriculum:
    - {name: static, families: [static4, static16], weights: [0.5, 0.5]}
env:
  families: [static4, static16]
  weights: [0.5, 0.5]
  time_limit: 0.0
  max_speed: 0.2
  reward: {time: 1.0, stall: 700.0}
sac:
  buffer_size: 30000        # about 1.2 GB of Dict observations (obs and next_obs)
  batch_size: 128
  learning_starts: 2000
  n_steps: 1
