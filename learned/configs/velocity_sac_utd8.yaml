# SAC baseline without n-step returns (shipped as sac_utd8): velocity_sac.yaml with 8
# environments (one gradient step per 8 env steps instead of per 2) and PPO's stall
# termination. The 2-env SAC run was limited by gradient steps, not by data: 70 min gave 96k
# env steps, a tenth of what PPO needed to leave static4. A lower update-to-data ratio trades
# sample efficiency for the env steps this machine can afford (the velocity env runs about
# 1,000 steps/s on 8 envs). Resumable (checkpoint every 150k env steps, each one writing the
# 2.5 GB replay buffer). Gamma 0.99 as PPO (the stall termination, not a long horizon, is what
# keeps the policy from freezing: standing still ends in a stall at the collision's cost), so
# the two velocity baselines differ only in the algorithm.
#   navkit train sac --config utd8 --seed 0 --out runs/sac/utd8_s0
algo: sac
total_steps: 3000000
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
  batch_size: 128
  learning_starts: 5000
  train_freq: 1             # per env: with 8 envs, 8 env steps per gradient step
  gradient_steps: 1
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
eval_every: 100000
eval_episodes: 20
eval_families: [static4, static16]
checkpoint_every: 150000
max_wall_s: 6600          # more than relative110k's 3,446 s of training
