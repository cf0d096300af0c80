# SAC diagnostic (not shipped): velocity_sac_utd8.yaml with the per-step time penalty at 1
# instead of 3, so that a 40 s timeout (-400) costs less than a stall (-700) and stopping early
# is not the best a policy that rarely arrives can do. 30 min from scratch, compared step for
# step with the utd8 run's rolling training success (docs/NOTES.md, reward terms).
#   navkit train sac --config utd8_time1 --seed 0 --out runs/sac/utd8_time1
algo: sac
total_steps: 3000000
n_envs: 8
vec_env: subproc
torch_threads: 1
env:
  families: [static4]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 1.0, stall: 700.0}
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
checkpoint_every: 1000000
max_wall_s: 1800
