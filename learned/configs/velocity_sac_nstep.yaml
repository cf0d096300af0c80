# SAC baseline (shipped as sac): velocity_sac_utd8.yaml (8 envs, one gradient step per 8 env
# steps, gamma 0.99, PPO's stall termination) with 5-step returns and PathRL's batch of 64.
# Why: the utd8 run never left static4 in 600k env steps, its held-out static4 success
# swinging 0.25-0.75 between evaluations, and stopped in front of obstacles. At 10 decisions
# per second a one-step target moves a collision's or an arrival's value back one control
# step (0.1 s) per backup; 5-step returns (navkit.learned.replay) move it 0.5 s, the standard
# remedy for long-horizon credit assignment in off-policy RL (Rainbow, D4PG, FastTD3). Batch
# 64 is the learner's batch in PathRL's training (50 gradient steps/s at one thread against
# 35/s at 128), so the run gets more updates and more env steps for its wall time.
# Budget: 7,000 s, more than the PathRL default's 6,725 s (at least PathRL's training time).
#   navkit train sac --config nstep --seed 0 --out runs/sac/nstep_s0 --no-progress
algo: sac
total_steps: 4000000
n_envs: 8
vec_env: subproc
torch_threads: 1
env:
  families: [static4]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 3.0, stall: 700.0}
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.85, window: 200, min_episodes: 200}
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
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
eval_every: 100000
eval_episodes: 20
eval_families: [static4, static16]
checkpoint_every: 200000
max_wall_s: 7000
