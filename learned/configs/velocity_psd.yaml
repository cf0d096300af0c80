# PSD baseline (Yao et al. 2021): PPO with the pedestrian map (learned/psd.py).
# Curriculum: static4 -> static16 -> dynamic (pedestrians; static16 kept in the mix).
# navkit train psd  (learned/velocity_train.py; fields: VelocityTrainConfig)
algo: psd
total_steps: 3000000
n_envs: 4
vec_env: subproc
torch_threads: 1
env:
  families: [static4]
  time_limit: 40.0
  reward_scale: 0.01
  reward: {time: 0.0}       # no per-step penalty: the PPO run learned static4 without one
                            # (0.83 rolling success at 223k steps); with time 3 this run froze
                            # (gamma 0.99) or collided at once (gamma 0.999), see docs/NOTES.md
  pedestrian_map: true
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.85, window: 200, min_episodes: 200}
    - {name: static16, families: [static16, static4], weights: [0.8, 0.2], promote_success: 0.9, window: 200, min_episodes: 300}
    - {name: dynamic, families: [dyn4x4, ped6, static16], weights: [0.45, 0.3, 0.25]}
ppo:
  n_steps: 512
  batch_size: 512
  n_epochs: 3
  learning_rate: 0.0003
  gamma: 0.99
  log_std_init: -0.5
eval_every: 150000
eval_episodes: 20
eval_families: [static16, dyn4x4]
checkpoint_every: 50000
max_wall_s: 3600          # 60 min wall on the shared 2-core machine
