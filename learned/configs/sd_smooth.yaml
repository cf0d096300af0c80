# default.yaml plus the documented steering-change penalty (session 3): -100 per rad of applied
# front-wheel-angle change summed over each option's control steps, path hand-overs included.
# The delta-theta metric of the default policy is about 0.048 rad per step, about half of it
# at path switches; this asks the policy to chain paths whose curvature matches.
base: default
env:
  steer_change_penalty: 100.0
