# SAC baseline (Haarnoja et al. 2018) on navkit/Velocity-v0, curriculum static4 -> static16.
# Uses PathRL's SharedEncoderSAC (one critic-trained encoder; learned/sac.py).
# navkit train sac  (learned/velocity_train.py; fields: VelocityTrainConfig)
algo: sac
total_steps: 1000000
n_envs: 2                 # 2 env steps per gradient step, as PathRL
vec_env: subproc
torch_threads: 1
env:
  families: [static4]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 3.0}       # per-step penalty (3 per step at 0.6 m/s, scaled with speed)
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.85, window: 200, min_episodes: 200}
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2]}
sac:
  buffer_size: 60000        # about 2.5 GB of Dict observations (obs and next_obs)
  batch_size: 128           # 256 halved the gradient steps/s on the shared 2 cores
  learning_starts: 5000
  train_freq: 1             # per env: with 4 envs, 4 env steps per gradient step
  gradient_steps: 1
  learning_rate: 0.0003
  gamma: 0.999              # 0.99 makes standing still cheaper than a collision (docs/NOTES.md)
  tau: 0.005
  ent_coef: auto
eval_every: 50000
eval_episodes: 20
eval_families: [static4, static16]
checkpoint_every: 50000
max_wall_s: 4200          # 70 min wall on the shared 2-core machine
