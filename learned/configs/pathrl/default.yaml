# pathrl/default, the shipped PathRL policy, trained from scratch by one command in three stages,
# every stage in self-play: in a scene of several robots (agents8) the policy being trained
# drives every robot and every robot's paths feed the replay buffer.
#   1. paths (110,000 env steps): steering-relative.yaml's recipe (the steering-relative action
#      map, the paper's curriculum static4 -> static16 -> dynamic, pure pursuit's default
#      look-ahead, no steering-change penalty).
#   2. tuned (90,000 env steps): from stage 1's weights (a fresh replay buffer), under the follower
#      the policy is deployed with (pure pursuit, look-ahead 0.45 + 0.5 v, at most 1.0 m), the
#      steering-change penalty at 40 per rad, static24 in the mix (steering-relative-tuned.yaml).
#   3. this run (87,000 env steps): stage 2's checkpoint (replay buffer, optimiser, counters)
#      continued with static16 and static24 at 0.35 each of the scene mix.
# Each stage also stops at its max_wall_time [s].
#   navkit train pathrl --config default --seed 0
base: steering-relative-tuned
chain:
  - name: paths
    env:
      follower: pure_pursuit
      steer_change_penalty: 0.0
    sac:
      learning_starts: 2000
    run:
      total_env_steps: 110000
      max_wall_time: 2700
      eval_families: [static16]
      curriculum:
        - {name: static4, families: [static4], promote_success: 0.85, window: 100, min_episodes: 100}
        - {name: static16, families: [static16], promote_success: 0.95, window: 200, min_episodes: 300, max_env_steps: 60000}
        - {name: dynamic, families: [dyn4x4, ped6, agents8, static16], weights: [0.35, 0.25, 0.15, 0.25]}
  - name: tuned
    carry: weights
    run:
      total_env_steps: 90000
      max_wall_time: 2200
      eval_families: [static16, static24]
      curriculum:
        - {name: finetune, families: [static16, static24, dyn4x4, ped6, agents8], weights: [0.3, 0.15, 0.25, 0.15, 0.15]}
carry: checkpoint
run:
  peers: self_play
  total_env_steps: 87000
  max_wall_time: 2000
  eval_families: [static16, static24]
  curriculum:
    - {name: static_ft, families: [static16, static24, dyn4x4, ped6, agents8], weights: [0.35, 0.35, 0.15, 0.05, 0.10]}
