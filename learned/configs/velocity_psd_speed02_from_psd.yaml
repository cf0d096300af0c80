# Speed-robustness PSD model (paper: trained at a maximum speed of 0.2 m/s), shipped as
# psd_speed02: started from the shipped PSD (`--init-from`, same network) and trained at 0.2 m/s
# on its dynamic stage with its final reward (stall termination 700), the time penalty scaled
# with speed as in velocity_psd_speed_0.2.yaml. 25 min of training on top of the shipped PSD's.
#   navkit train psd --config speed02_from_psd --init-from learned/checkpoints/psd \
#       --out runs/psd/speed02_from_psd
algo: psd
total_steps: 3000000
n_envs: 8
vec_env: subproc
torch_threads: 1
env:
  families: [dyn4x4, ped6, static16]
  weights: [0.45, 0.3, 0.25]
  time_limit: 0.0           # the scenario's 60 s (6 m at 0.2 m/s is 30 s)
  max_speed: 0.2
  reward_scale: 0.01
  reward: {time: 1.0, stall: 700.0}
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
  log_std_init: -0.5        # unused: the source's log std is loaded with its weights
eval_every: 200000
eval_episodes: 20
eval_families: [static16, dyn4x4]
checkpoint_every: 100000
max_wall_s: 1500
network:                    # the PSD source's network (checked tensor by tensor)
  features_dim: 128
  net_arch: [128, 128]
  channels: [16, 32, 32]
