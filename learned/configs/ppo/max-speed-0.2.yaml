# ppo/max-speed-0.2: speed robustness (paper: trained at a maximum speed of 0.2 m/s): the PPO
# baseline (ppo/default), then 25 min from its weights at 0.2 m/s on its last curriculum stage
# with its final reward, the time penalty scaled with speed (1 instead of 3). The speed action
# and observation are fractions of max_speed, so the 0.6 m/s policy drives the same fractions of
# 0.2 m/s.
#   navkit train ppo --config max-speed-0.2
base: default
chain:
  - config: default
carry: weights
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 3000000
  max_wall_time: 1500
  checkpoint_every: 100000
  eval_every: 200000
  eval_families: [static16, dyn4x4]
  n_envs: 8
  curriculum:
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
env:
  families: [static16, static4]
  weights: [0.8, 0.2]
  time_limit: 0.0           # the scenario's 60 s (6 m at 0.2 m/s is 30 s)
  max_speed: 0.2
  reward: {time: 1.0, stall: 700.0}
