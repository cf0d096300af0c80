# PathRL default training run: the paper's reward plus a dense progress term (our documented
# addition: +100 per metre of distance to the goal gained, a potential-based shaping; see
# no_progress.yaml for the
# paper-exact reward), the paper's curriculum (static4 -> static16 -> dynamic), SAC with the
# shared lean encoder, 2 subprocess envs, one gradient step (batch 64, lr 5e-4) per two collected
# transitions, left-right mirror augmentation, 1 learner thread (the 2 cores are shared).
env:
  speed: 0.6
  frames: path
  use_straight: true
  progress_reward: 100.0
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
    # max_env_steps added at 89k env steps of the shipped run: its rolling success had
    # plateaued at 0.80-0.85, under the 0.95 rule, and stage 2 was never reached.
    - {name: static16, families: [static16], promote_success: 0.95, window: 200, min_episodes: 300, max_env_steps: 60000}
    - {name: dynamic, families: [dyn4x4, ped6, agents8, static16], weights: [0.35, 0.25, 0.15, 0.25]}
