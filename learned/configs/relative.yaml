# default.yaml with the steering-relative action map (navkit.learned.bezier): each path starts
# at the robot's current curvature (a2 = 0) or within k_jump = 0.75 1/m of it, and is continued
# past its end along its end curvature (path_extension: arc), so hand-overs from one path to the
# next do not jump the steering. The policy sees the front-wheel angle in each frame
# (observe_steering). Everything else as default.yaml. Shipped as pathrl_relative110k.
#   navkit train pathrl --config relative --seed 0 --out runs/pathrl/relative_s0 --steps 110000
base: default
env:
  action_map: steering_relative
  observe_steering: true
  path_extension: arc
