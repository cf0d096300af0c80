# pathrl/no-straight-reward: ablation (paper, Table "rewards"): without r_straight. Otherwise
# second-difference.yaml (74,070 env steps).
#   navkit train pathrl --config no-straight-reward
base: second-difference
env:
  use_straight: false
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
