# sd.yaml plus the documented steering-change penalty (session 3): -100 per rad of applied
# front-wheel-angle change summed over each option's control steps, path hand-overs included.
# The delta-theta metric of sd.yaml's policy is about 0.048 rad per step, more than half of it
# at path switches; this asks the policy to chain paths whose curvature matches.
env:
  speed: 0.6
  frames: path
  use_straight: true
  progress_reward: 100.0
  action_map: second_difference
  steer_change_penalty: 100.0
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
