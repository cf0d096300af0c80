# PathRL's default training recipe (the sd_final and sd74k checkpoints; `sd` is an alias). The
# action is mapped to the lateral offsets through h1 = a1 h_max, s1 = a2 s_max, s2 = a3 s_max
# (the second-difference map of navkit.learned.bezier): every path is within the robot's 5 1/m,
# and one path can turn up to 67 degrees (the box map of box.yaml: 39).
# Reward: the paper's plus a documented dense progress term (+100 per metre of distance to the
# goal gained; no_progress.yaml drops it). The paper's curriculum (static4 -> static16 ->
# dynamic), SAC with the shared lean encoder, 2 subprocess envs, one gradient step (batch 64,
# lr 5e-4) per two collected transitions, left-right mirror augmentation, 1 learner thread.
env:
  speed: 0.6
  frames: path
  use_straight: true
  progress_reward: 100.0
  action_map: second_difference
sac:
  learning_rate: 0.0005
  buffer_size: 60000
  batch_size: 64
  gamma: 0.99
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  channels: [8, 16, 32]
  mirror_augment: true
run:
  total_env_steps: 400000
  n_envs: 2
  vec: subproc
  torch_threads: 1
  checkpoint_every: 300
  eval_every: 10000
  eval_episodes: 20
  eval_families: [static16]
curriculum:
  stages:
    - {name: static4, families: [static4], promote_success: 0.85, window: 100, min_episodes: 100}
    # max_env_steps: the box-map run's rolling success plateaued at 0.80-0.85 here, under the
    # 0.95 rule, and never reached stage 2 without it (docs/NOTES.md, PathRL's action map).
    - {name: static16, families: [static16], promote_success: 0.95, window: 200, min_episodes: 300, max_env_steps: 60000}
    - {name: dynamic, families: [dyn4x4, ped6, agents8, static16], weights: [0.35, 0.25, 0.15, 0.25]}
