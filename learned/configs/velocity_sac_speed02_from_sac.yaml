# Speed-robustness SAC model (paper: trained at a maximum speed of 0.2 m/s), shipped as
# sac_speed02: started from the SAC without n-step returns (sac_utd8; `--init-from`: actor,
# critics, target critics and entropy coefficient; same network) and trained at 0.2 m/s with its
# reward (stall termination 700), the time penalty scaled with speed as in
# velocity_sac_speed_0.2.yaml, on static4 and static16 in one stage (the source never left
# static4; a 25-min run has no time for a promotion), as the PPO and PSD 0.2 m/s models were
# made from theirs.
# Training from scratch at 0.2 m/s (velocity_sac_speed_0.2.yaml) needs the baseline's budget
# again; this run gets 25 min.
#   navkit train sac --config speed02_from_sac --init-from learned/checkpoints/sac_utd8 \
#       --out runs/sac/speed02_from_sac
algo: sac
total_steps: 3000000
n_envs: 8
vec_env: subproc
torch_threads: 1
env:
  families: [static4, static16]
  weights: [0.5, 0.5]
  time_limit: 0.0           # the scenario's 60 s (6 m at 0.2 m/s is 30 s)
  max_speed: 0.2
  reward_scale: 0.01
  reward: {time: 1.0, stall: 700.0}
curriculum:
  stages:
    - {name: static, families: [static4, static16], weights: [0.5, 0.5]}
sac:
  buffer_size: 30000        # about 1.2 GB of Dict observations (obs and next_obs)
  batch_size: 128
  learning_starts: 2000     # random actions first: no replay buffer comes with a shipped model
  train_freq: 1             # per env: with 8 envs, 8 env steps per gradient step
  gradient_steps: 1
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
eval_every: 100000
eval_episodes: 20
eval_families: [static4, static16]
checkpoint_every: 100000
max_wall_s: 1500
