# pathrl/second-difference: PathRL with the second-difference action map (navkit.learned.bezier:
# h1 = a1 h_max, s1 = a2 s_max, s2 = a3 s_max; every path within the robot's 5 1/m, up to 67
# degrees of turn per path). Reward: the paper's terms plus the documented dense progress term
# (+100 per metre of distance to the goal gained). The paper's curriculum static4 -> static16 ->
# dynamic; SAC with the shared lean encoder, batch 64, lr 5e-4, left-right mirror augmentation,
# 2 subprocess envs, one gradient step per two env steps, 1 learner thread. 74,070 env steps
# (paths). The recipe every other PathRL config starts from (`base: second-difference`).
#   navkit train pathrl --config second-difference
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  seed: 0
  total_env_steps: 74070
  checkpoint_every: 10000
  eval_every: 10000
  eval_episodes: 20
  eval_families: [static16]
  n_envs: 2
  vec: subproc
  torch_threads: 1
  curriculum:
    - {name: static4, families: [static4], promote_success: 0.85, window: 100, min_episodes: 100}
    # max_env_steps: with the box map the rolling success plateaued at 0.80-0.85 in this stage,
    # under the 0.95 rule (docs/NOTES.md, PathRL's action map)
    - {name: static16, families: [static16], promote_success: 0.95, window: 200, min_episodes: 300, max_env_steps: 60000}
    - {name: dynamic, families: [dyn4x4, ped6, agents8, static16], weights: [0.35, 0.25, 0.15, 0.25]}
env:
  speed: 0.6
  frames: path
  use_straight: true
  progress_reward: 100.0
  action_map: second_difference
  reward_scale: 0.01        # SAC's Q targets stay O(1); info and TensorBoard show the raw terms
network:
  features_dim: 128
  net_arch: [128, 128]
  channels: [8, 16, 32]
sac:
  learning_rate: 0.0005
  buffer_size: 60000
  batch_size: 64
  gamma: 0.99
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  mirror_augment: true
