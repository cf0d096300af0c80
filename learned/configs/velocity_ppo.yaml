# PPO baseline (Chen et al. 2020 style) on navkit/Velocity-v0, curriculum static4 -> static16.
# navkit train ppo  (learned/velocity_train.py; fields: VelocityTrainConfig)
algo: ppo
total_steps: 3000000
n_envs: 4
vec_env: subproc
torch_threads: 1
env:
  families: [static4]
  time_limit: 40.0          # [s] training episodes; evaluation uses the scenario's 60 s
  reward_scale: 0.01
  include_velocity: true
  reward:
    time: 3.0               # per-step penalty: without it the deterministic policy learned to
                            # stop (v = 0) in front of obstacles and time out (see MODEL_CARD)
    stall: 700.0            # from 1.44M steps of the shipped run on: a stall (under 0.25 m closer to the
                            # goal in 5 s) ends the episode at the collision's cost; the time
                            # penalty alone had not removed the freezing
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.85, window: 200, min_episodes: 200}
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
  log_std_init: -0.5
eval_every: 150000
eval_episodes: 20
eval_families: [static4, static16]
checkpoint_every: 50000
max_wall_s: 10100         # PathRL's training wall time (10,019 s) and a little; the first
                          # three segments of the shipped run took 5,403 s
