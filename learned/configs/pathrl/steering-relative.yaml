# pathrl/steering-relative: second-difference.yaml with the steering-relative action map
# (navkit.learned.bezier): each path starts at the robot's current curvature (a2 = 0) or within
# k_jump = 0.75 1/m of it, and is continued past its end along its end curvature (path_extension:
# arc), so hand-overs from one path to the next do not jump the steering. The policy sees the
# front-wheel angle in each frame (observe_steering). 110,000 env steps.
#   navkit train pathrl --config steering-relative
base: second-difference
env:
  action_map: steering_relative
  observe_steering: true
  path_extension: arc
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
  total_env_steps: 110000
