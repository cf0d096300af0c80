# SAC diagnostic (not shipped): the utd8 run (velocity_sac_utd8.yaml, 600k env steps, 68 min)
# never passed its static4 promotion (rolling success 0.45-0.70 against 0.85), so it never
# trained on static16, the family its targets are on (held-out static16 0.185). This run starts
# from its weights, critics and entropy coefficient (`--init-from`; the 2.5 GB replay buffer is
# not carried) on the curriculum's second stage, the one PPO trained on (static16 and static4,
# 0.8 / 0.2), with the same algorithm settings. Its 60 min would bring SAC's training to
# 128 min, beyond PathRL's 81. Stopped after 27 min (docs/NOTES.md, the SAC baseline).
#   navkit train sac --config static16_from_sac --init-from learned/checkpoints/sac_utd8 \
#       --out runs/sac/static16_from_sac
algo: sac
total_steps: 3000000
n_envs: 8
vec_env: subproc
torch_threads: 1
env:
  families: [static16, static4]
  weights: [0.8, 0.2]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 3.0, stall: 700.0}
curriculum:
  stages:
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
sac:
  buffer_size: 60000        # about 2.5 GB of Dict observations (obs and next_obs)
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
eval_families: [static16, dyn4x4]
checkpoint_every: 1000000   # the final model is written at the end; no 2.5 GB mid-run checkpoints
max_wall_s: 3600
