# pathrl/steering-relative-tuned: steering-relative.yaml's model (110,000 env steps), then 90,000
# env steps from its weights (entropy coefficient included; a fresh replay buffer, so the first
# 1,000 transitions are random actions) under the follower it is deployed with, pure pursuit
# with a longer look-ahead (0.45 + 0.5 v, at most 1.0 m: 0.75 m at 0.6 m/s, against 0.45 m),
# which alone lowered delta-theta from 0.026 to 0.022 on validation seeds; the documented
# steering-change penalty at 40 per rad (100 cost six points of success); static24 in the mix.
#   navkit train pathrl --config steering-relative-tuned
base: steering-relative
chain:
  - config: steering-relative
carry: weights
env:
  follower: "pure_pursuit:lookahead_min=0.45,lookahead_max=1.0"
  steer_change_penalty: 40.0
sac:
  learning_starts: 1000
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 90000
  max_wall_time: 3600
  eval_families: [static16, static24]
  curriculum:
    - {name: finetune, families: [static16, static24, dyn4x4, ped6, agents8], weights: [0.3, 0.15, 0.25, 0.15, 0.15]}
