# The paper-exact reward (r_goal, r_safe, r_curvature, r_straight; no dense progress term),
# otherwise as default.yaml.
base: default
env:
  progress_reward: 0.0
