# Speed-robustness PPO model (paper: trained at a maximum speed of 0.2 m/s), shipped as
# ppo_speed02: started from the shipped PPO baseline (`--init-from`, same network) and trained
# at 0.2 m/s on the baseline's last curriculum stage with its final reward (stall termination
# 700), the time penalty scaled with speed as in velocity_ppo_speed_0.2.yaml. Training from
# scratch at 0.2 m/s (velocity_ppo_speed_0.2.yaml) needs the baseline's 2.8 h again; this run
# gets 25 min.
#   navkit train ppo --config speed02_from_ppo --init-from learned/checkpoints/ppo \
#       --out runs/ppo/speed02_from_ppo
algo: ppo
total_steps: 3000000
n_envs: 8
vec_env: subproc
torch_threads: 1
env:
  families: [static16, static4]
  weights: [0.8, 0.2]
  time_limit: 0.0           # the scenario's 60 s (6 m at 0.2 m/s is 30 s)
  max_speed: 0.2
  reward_scale: 0.01
  reward: {time: 1.0, stall: 700.0}
  include_velocity: true
curriculum:
  stages:
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
ppo:
  n_steps: 512
  batch_size: 512
  n_epochs: 3
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  log_std_init: -0.5        # unused: the source's log std is loaded with its weights
eval_every: 200000
eval_episodes: 20
eval_families: [static16, dyn4x4]
checkpoint_every: 100000
max_wall_s: 1500
network:                    # the PPO source's network (checked tensor by tensor)
  features_dim: 128
  net_arch: [128, 128]
  channels: [16, 32, 32]
