# relative.yaml with a smaller start-curvature jump, k_jump = 0.25 1/m (a front-wheel change of
# at most about 0.05 rad at a hand-over instead of 0.15). With 0.75 the relative run's policy
# still jumped at most hand-overs (mean 0.10 rad, 56 % of the summed steering change): it ramps
# the curvature up within a path and jumps back at the next, which the paper's curvature reward
# pays for. Curvature changes must then mostly be ramps within a path (a3). Not shipped: no
# smoother and less successful than relative.yaml (docs/NOTES.md, PathRL's action map).
#   navkit train pathrl --config relative_k025 --seed 0 --out runs/pathrl/relative_k025_s0
base: default
env:
  action_map: steering_relative
  observe_steering: true
  path_extension: arc
  k_jump: 0.25
