# PathRL with the box action map (shipped as pathrl_box and pathrl_stage1): default.yaml with
# h = a * h_max (every path within 5 1/m, at most about 39 degrees of turn per path).
base: default
env:
  action_map: box
