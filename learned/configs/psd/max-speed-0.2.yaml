# psd/max-speed-0.2: speed robustness: psd/default, then 25 min from its weights at 0.2 m/s on
# its dynamic mix with its final reward, the time penalty scaled with speed (1 instead of 3),
# the scenario's 60 s limit.
#   navkit train psd --config max-speed-0.2
base: default
chain:
  - config: default
carry: weights
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 3000000
  max_wall_time: 1500
  update_threads: 0
env:
  time_limit: 0.0
  max_speed: 0.2
  reward: {time: 1.0, stall: 700.0}
