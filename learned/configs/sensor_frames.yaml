# Ablation (paper, Table "path-based vs sensor-based frames"): the three frames are the last
# three control steps instead of the starts of the last paths. Otherwise default.yaml.
base: default
env:
  frames: sensor
