# PSD started from the shipped PPO baseline (shipped as psd): the same network with the three
# pedestrian-map channels added to the first convolution with zero weights, so training starts
# from PPO's policy and learns what the pedestrian map adds (learned/velocity_train.py,
# init_from_checkpoint). Trained on the PSD curriculum's dynamic stage with the PPO run's final
# reward (per-step time penalty 3, stall termination 700), so PSD differs from PPO only in the
# input and in this stage's extra training.
#   navkit train psd --config from_ppo --init-from learned/checkpoints/ppo --out runs/psd/from_ppo
algo: psd
total_steps: 6000000
n_envs: 8
update_threads: 2         # the quiet-machine best for PPO (1,105 env steps/s, docs/benchmarks.md)
vec_env: subproc
torch_threads: 1
env:
  families: [dyn4x4, ped6, static16]
  weights: [0.45, 0.3, 0.25]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 3.0, stall: 700.0}
  pedestrian_map: true
curriculum:
  stages:
    - {name: dynamic, families: [dyn4x4, ped6, static16], weights: [0.45, 0.3, 0.25]}
ppo:
  n_steps: 512
  batch_size: 512
  n_epochs: 3
  learning_rate: 0.0003
  gamma: 0.99
  log_std_init: -0.5        # unused: the PPO source's log std is loaded with its weights
eval_every: 200000
eval_episodes: 20
eval_families: [static16, dyn4x4]
checkpoint_every: 100000
max_wall_s: 4800          # 80 min on top of the source's 10,100 s (PPO's own training)
network:                  # the PPO source's network (checked tensor by tensor)
  features_dim: 128
  net_arch: [128, 128]
  channels: [16, 32, 32]   # the shipped PPO's network (the velocity default is (8, 16, 32))
