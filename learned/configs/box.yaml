# The session-2 default (shipped as pathrl_box): default.yaml with the box action map,
# h = a * h_max (every path within 5 1/m, at most about 39 degrees of turn per path).
base: default
env:
  action_map: box
