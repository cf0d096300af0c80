# pathrl/sensor-frames: ablation (paper, Table "path-based vs sensor-based frames"): the three
# frames are the last three control steps instead of the starts of the last paths. Otherwise
# second-difference.yaml (74,070 env steps).
#   navkit train pathrl --config sensor-frames
base: second-difference
env:
  frames: sensor
run:
  peers: straight  # other robots of a scene follow straight lines (how this model was made)
