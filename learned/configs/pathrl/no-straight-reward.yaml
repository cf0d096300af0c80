# pathrl/no-straight-reward: ablation (paper, Table "rewards"): without r_straight. Otherwise
# second-difference.yaml (74,070 env steps).
#   navkit train pathrl --config no-straight-reward
base: second-difference
env:
  use_straight: false
