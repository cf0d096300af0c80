# ppo/default: the PPO baseline (Chen et al. 2020 style) on navkit/Velocity-v0, curriculum
# static4 -> static16 (80 % static16, 20 % static4), the shipped network (extractor channels
# 16, 32, 32). Four runs, each continuing the checkpoint of the one before with a changed
# reward: no per-step time penalty for 400k env steps, 1 per step for 200k, 3 per step to
# 1,437,636, then the stall termination (under 0.25 m closer to the goal in 5 s ends the
# episode at the collision's cost) to 2,602,624: without the time penalty the deterministic
# policy learned to stop in front of obstacles and time out, and the time penalty alone had not
# removed the freezing.
#   navkit train ppo --config default
chain:
  - {name: no-time-penalty, env: {reward: {time: 0.0, stall: 0.0}}, run: {total_env_steps: 400000}}
  - {name: time-penalty-1, carry: checkpoint, env: {reward: {time: 1.0, stall: 0.0}}, run: {total_env_steps: 200000}}
  - {name: time-penalty-3, carry: checkpoint, env: {reward: {time: 3.0, stall: 0.0}}, run: {total_env_steps: 837636}}
carry: checkpoint
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  seed: 0
  total_env_steps: 1164988
  max_wall_time: 4700
  checkpoint_every: 50000
  eval_every: 150000
  eval_episodes: 20
  eval_families: [static4, static16]
  n_envs: 4
  vec: subproc
  torch_threads: 1
  curriculum:
    - {name: static4, families: [static4], promote_success: 0.85, window: 200, min_episodes: 200}
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
env:
  families: [static4]
  time_limit: 40.0          # [s] training episodes; evaluation runs the scenario's 60 s
  reward_scale: 0.01        # PPO's value targets stay O(1)
  include_velocity: true
  reward: {time: 3.0, stall: 700.0}
network:
  features_dim: 128
  net_arch: [128, 128]
  channels: [16, 32, 32]
ppo:
  n_steps: 512
  batch_size: 512
  n_epochs: 3
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  log_std_init: -0.5
