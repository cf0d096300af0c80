# Ablation (paper, Table "rewards"): without r_straight. Otherwise default.yaml.
base: default
env:
  use_straight: false
