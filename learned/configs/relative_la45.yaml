# Fine-tune of pathrl_relative110k (110k env steps) under the follower it is deployed with,
# pure pursuit with a longer look-ahead (0.45 + 0.5 v, at most 1.0 m: 0.75 m at 0.6 m/s, against
# 0.45 m in training), which alone lowered delta-theta from 0.026 to 0.022 on validation seeds
# (docs/NOTES.md, the follower and its look-ahead). Two more changes, both aimed at the static
# and smoothness targets: the documented steering-change penalty at 40 per rad (100 cost six
# points of success in sd_smooth.yaml), and static24 in the scene mix (the family furthest below
# its target). Shipped as pathrl_la45_ft.
#   navkit train pathrl --config relative_la45 --init-from relative110k --steps 200000 \
#       --out runs/pathrl/la45_ft
base: relative
env:
  follower: "pure_pursuit:lookahead_min=0.45,lookahead_max=1.0"
  steer_change_penalty: 40.0
sac:
  learning_starts: 1000     # transitions collected before updates resume (no replay buffer
                            # comes with a shipped model)
run:
  max_wall_time: 3600
  eval_families: [static16, static24]
curriculum:
  stages:
    - {name: finetune, families: [static16, static24, dyn4x4, ped6, agents8], weights: [0.3, 0.15, 0.25, 0.15, 0.15]}
