# pathrl/max-speed-0.2: speed robustness (paper, Fig. "increasing the maximum moving speed"):
# paths driven at 0.2 m/s in training; evaluated at 0.4-0.8 m/s with the planner's speed
# options. Otherwise second-difference.yaml (74,070 env steps).
#   navkit train pathrl --config max-speed-0.2
base: second-difference
env:
  speed: 0.2
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
