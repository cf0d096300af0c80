# psd/default: the PSD baseline (Yao et al. 2021: PPO with a pedestrian map, navkit.learned.psd).
# The PPO baseline (ppo/default), then from its weights with the three pedestrian-map channels
# added to the first convolution with zero weights (training starts from PPO's exact policy),
# on the dynamic mix with PPO's final reward, so PSD differs from PPO only in the input and in
# this run's training: 800,000 env steps. Two from-scratch PSD runs of 60 min had not left the
# static4 stage.
#   navkit train psd --config default
chain:
  - config: ppo/default
carry: weights
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  seed: 0
  total_env_steps: 800000
  max_wall_time: 4800
  checkpoint_every: 100000
  eval_every: 200000
  eval_episodes: 20
  eval_families: [static16, dyn4x4]
  n_envs: 8
  vec: subproc
  torch_threads: 1
  update_threads: 2
  curriculum:
    - {name: dynamic, families: [dyn4x4, ped6, static16], weights: [0.45, 0.3, 0.25]}
env:
  families: [dyn4x4, ped6, static16]
  weights: [0.45, 0.3, 0.25]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 3.0, stall: 700.0}
  pedestrian_map: true
network:                    # the PPO source's network (checked tensor by tensor)
  features_dim: 128
  net_arch: [128, 128]
  channels: [16, 32, 32]
ppo:
  n_steps: 512
  batch_size: 512
  n_epochs: 3
  learning_rate: 0.0003
  gamma: 0.99
  log_std_init: -0.5        # unused: the source's log std comes with its weights
