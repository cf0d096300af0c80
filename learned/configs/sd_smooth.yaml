# default.yaml plus the documented steering-change penalty: -100 per rad of applied
# front-wheel-angle change summed over each option's control steps, path hand-overs included.
# The delta-theta of the sd_final policy is about 0.048 rad per step, about half of it at path
# switches; this asks the policy to chain paths whose curvature matches. Not shipped: 6 points
# of success for a third less delta-theta (docs/NOTES.md, reward terms).
base: default
env:
  steer_change_penalty: 100.0
